"""The core: configuration, validation, registries, errors, plate geometry and SE(2)."""

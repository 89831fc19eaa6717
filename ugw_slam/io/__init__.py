"""Data in and out: datasets (format v1), result files and the hardware adapters."""

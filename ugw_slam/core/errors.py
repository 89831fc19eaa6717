"""Error types. Every error a user can cause is one of these, with a message naming the culprit.

The command line turns any `UgwError` into one line on stderr and exit code 1.
"""

from __future__ import annotations


class UgwError(Exception):
    """Base class of every error the project raises on purpose."""


class ConfigError(UgwError, ValueError):
    """A configuration value, key or file is wrong (names the key and the value)."""


class SignalError(UgwError, ValueError):
    """A received signal cannot be processed (NaN/inf, empty, constant, clipped, wrong rate)."""


class GeometryError(UgwError, ValueError):
    """A plate, line, pose or grid argument is malformed or out of bounds."""


class DatasetError(UgwError, ValueError):
    """A dataset file does not follow the ugw-dataset format (names the file and the field)."""


class HardwareError(UgwError, RuntimeError):
    """A hardware adapter failed (driver missing, device error, timeout)."""


class ResultError(UgwError, ValueError):
    """A result file cannot be read or is not the kind asked for (names the file and the key)."""

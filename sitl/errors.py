"""Errors raised by the simulator.

The tree::

    SitlError
    ├── WorldFileError (also ValueError)   unreadable or invalid ``--world`` file;
    │                                      names the file and the field
    ├── SitlUsageError (also ValueError)   bad flag value (fault spec, key, endpoint)
    └── PortInUseError (also OSError)      a vehicle port could not be bound

The command line (:mod:`sitl.cli`) maps all of them to exit code 2.
"""

from __future__ import annotations

__all__ = ["PortInUseError", "SitlError", "SitlUsageError", "WorldFileError"]


class SitlError(Exception):
    """Base of every error the simulator raises on purpose."""


class WorldFileError(SitlError, ValueError):
    """A world file that cannot be used: ``FILE: field: what is wrong``."""

    def __init__(self, source: str, field: str, message: str) -> None:
        self.source = source
        self.field = field
        self.message = message
        super().__init__(f"{source}: {field}: {message}")


class SitlUsageError(SitlError, ValueError):
    """A flag value that cannot be used."""


class PortInUseError(SitlError, OSError):
    """A vehicle's UDP port is taken by another process."""

"""Errors raised by the ground-control side.

The tree::

    GcsError
    ├── UsageError          bad flags or input files (exit 2)
    └── MissionFailedError  a run-time failure: rejected mission, timeout, energy (exit 1)

Planner errors (:mod:`planner.errors`) pass through unchanged; the CLI maps
``InvalidScenarioError`` to exit 2 and ``InfeasiblePlanError`` to exit 1.
"""

from __future__ import annotations

__all__ = ["GcsError", "MissionFailedError", "UsageError"]


class GcsError(Exception):
    """Base of every error the gcs package raises on purpose."""

    exit_code = 1


class UsageError(GcsError):
    """Bad command-line usage or an unreadable input file."""

    exit_code = 2


class MissionFailedError(GcsError):
    """The mission failed at run time."""

    exit_code = 1

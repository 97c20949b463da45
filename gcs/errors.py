"""Errors raised by the ground-control side.

The tree::

    GcsError
    ├── UsageError              bad flags or input files (exit 2)
    │   └── VehicleMismatchError  a vehicle's sysid or autopilot is not the plan's
    └── MissionFailedError      a run-time failure: rejected mission, timeout, energy (exit 1)
        ├── LinkError           a link could not be opened or was lost
        │   └── LinkTimeoutError  no answer within the protocol's timeouts and retries
        │       └── SigningError    no answer, and signing says why (no key, another key)
        ├── MissionRejectedError  a vehicle NACKed a mission transfer (result, seq)
        ├── MissionMismatchError  the mission read back differs from the plan
        └── FlightFailedError   one or more vehicles failed in flight (sysid, cause)

Planner errors (:mod:`planner.errors`) pass through unchanged; the CLI maps
``InvalidScenarioError`` to exit 2 and ``InfeasiblePlanError`` to exit 1.
"""

from __future__ import annotations

__all__ = [
    "FlightFailedError",
    "GcsError",
    "LinkError",
    "LinkTimeoutError",
    "MissionFailedError",
    "MissionMismatchError",
    "MissionRejectedError",
    "SigningError",
    "UsageError",
    "VehicleMismatchError",
]


class GcsError(Exception):
    """Base of every error the gcs package raises on purpose."""

    exit_code = 1


class UsageError(GcsError):
    """Bad command-line usage or an unreadable input file."""

    exit_code = 2


class MissionFailedError(GcsError):
    """The mission failed at run time."""

    exit_code = 1


class VehicleMismatchError(UsageError):
    """A vehicle's heartbeat sysid or autopilot does not match the plan."""


class LinkError(MissionFailedError):
    """A MAVLink link could not be opened, or a vehicle went silent."""


class LinkTimeoutError(LinkError):
    """No answer within the protocol's timeouts and retries."""


class SigningError(LinkTimeoutError):
    """A vehicle does not answer, and MAVLink 2 signing explains it: it signs
    and we have no key, it signs with another key, or it does not sign and
    we only accept signed frames."""


class MissionRejectedError(MissionFailedError):
    """A vehicle answered a mission transfer with a NACK.

    ``result`` is the MAV_MISSION_RESULT, ``seq`` the item being transferred
    (None before the first item).
    """

    def __init__(self, message: str, *, sysid: int, result: int, seq: int | None):
        super().__init__(message)
        self.sysid = sysid
        self.result = result
        self.seq = seq


class MissionMismatchError(MissionFailedError):
    """The mission read back from a vehicle is not the planned one."""


class FlightFailedError(MissionFailedError):
    """Some vehicles failed in flight; ``failures`` maps sysid to the cause."""

    def __init__(self, message: str, *, failures: dict[int, str]):
        super().__init__(message)
        self.failures = dict(failures)

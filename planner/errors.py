"""Errors raised by the planner.

The tree, so callers can choose how broadly to catch::

    PlannerError
    ├── InvalidScenarioError (also ValueError)   bad input data: CSV, parameters, files
    │     carries ``source``, ``line``, ``col`` when it comes from a file,
    │     ``field`` (a key's path) when from a JSON document
    ├── InfeasiblePlanError                      the best plan exceeds the battery e_eta,
    │     or a target is beyond the battery's reach (``unreachable``)
    └── DegenerateGeometryError (also ValueError) geometry the method cannot use
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = [
    "DegenerateGeometryError",
    "InfeasiblePlanError",
    "InvalidScenarioError",
    "PlannerError",
]


class PlannerError(Exception):
    """Base of every error the planner raises on purpose."""


class InvalidScenarioError(PlannerError, ValueError):
    """Input that cannot be planned, with the place it came from.

    ``str(err)`` is the one-line ``FILE:LINE:COL: what is wrong; what to do``
    message when a location is known, else just the message; a ``field``
    (``beacons[2].lat_deg``) comes after the location: ``FILE: FIELD: ...``.
    """

    def __init__(
        self,
        message: str,
        *,
        source: str | None = None,
        line: int | None = None,
        col: int | None = None,
        field: str | None = None,
    ) -> None:
        self.message = message
        self.source = source
        self.line = line
        self.col = col
        self.field = field
        super().__init__(self._format())

    def _format(self) -> str:
        message = (
            self.message if self.field is None else f"{self.field}: {self.message}"
        )
        if self.source is None:
            return message
        where = self.source
        if self.line is not None:
            where += f":{self.line}"
            if self.col is not None:
                where += f":{self.col}"
        return f"{where}: {message}"


@dataclass(frozen=True, slots=True)
class OverBudget:
    """One vehicle whose planned energy exceeds the battery."""

    sysid: int
    energy_j: float
    budget_j: float

    @property
    def excess_j(self) -> float:
        return self.energy_j - self.budget_j


@dataclass(frozen=True, slots=True)
class Unreachable:
    """A target no UAV can fly to and back from on one battery.

    ``distance_m`` is from home to the target's nearest possible measurement
    position (a given anchor's ``line`` when it is one of those), ``need_j``
    the round trip with one measurement (climb included), ``reach_m`` the
    farthest distance the battery allows.
    """

    target: str
    line: int | None
    distance_m: float
    need_j: float
    reach_m: float


class InfeasiblePlanError(PlannerError):
    """The plan's maximum energy exceeds the battery budget e_eta (paper C6-4).

    ``over_budget`` names the vehicles of a plan over the battery and
    ``groups_that_fit`` the smallest group count that fits (None: none);
    ``unreachable`` the targets beyond the battery's reach, found before
    planning (then ``over_budget`` is empty: no plan was made).
    """

    def __init__(
        self,
        message: str,
        *,
        over_budget: tuple[OverBudget, ...],
        groups_that_fit: int | None,
        unreachable: tuple[Unreachable, ...] = (),
    ) -> None:
        self.over_budget = over_budget
        self.groups_that_fit = groups_that_fit
        self.unreachable = unreachable
        super().__init__(message)


class DegenerateGeometryError(PlannerError, ValueError):
    """Geometry the method cannot work with (for example collinear anchors)."""

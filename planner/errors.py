"""Errors raised by the planner.

The tree, so callers can choose how broadly to catch::

    PlannerError
    ├── InvalidScenarioError (also ValueError)   bad input data: CSV, parameters, files
    │     carries ``source``, ``line``, ``col`` when it comes from a file
    ├── InfeasiblePlanError                      the best plan exceeds the battery e_eta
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
    message when a location is known, else just the message.
    """

    def __init__(
        self,
        message: str,
        *,
        source: str | None = None,
        line: int | None = None,
        col: int | None = None,
    ) -> None:
        self.message = message
        self.source = source
        self.line = line
        self.col = col
        super().__init__(self._format())

    def _format(self) -> str:
        if self.source is None:
            return self.message
        where = self.source
        if self.line is not None:
            where += f":{self.line}"
            if self.col is not None:
                where += f":{self.col}"
        return f"{where}: {self.message}"


@dataclass(frozen=True, slots=True)
class OverBudget:
    """One vehicle whose planned energy exceeds the battery."""

    sysid: int
    energy_j: float
    budget_j: float

    @property
    def excess_j(self) -> float:
        return self.energy_j - self.budget_j


class InfeasiblePlanError(PlannerError):
    """The plan's maximum energy exceeds the battery budget e_eta (paper C6-4)."""

    def __init__(
        self,
        message: str,
        *,
        over_budget: tuple[OverBudget, ...],
        groups_that_fit: int | None,
    ) -> None:
        self.over_budget = over_budget
        self.groups_that_fit = groups_that_fit
        super().__init__(message)


class DegenerateGeometryError(PlannerError, ValueError):
    """Geometry the method cannot work with (for example collinear anchors)."""

"""Subproblem 1 solvers by name, and how a ``--method`` name splits.

A method is ``<routing>`` (routes, then the two-step greedy allocation, the
paper's "-MinMax") or ``<routing>-rand`` (routes, then random allocation).
Every routing solver has the signature of :class:`RoutingSolver`: the group
cities (anchor centroids, ``(M, 2)`` metres around home), the group count,
the energy model, a seeded generator and an optional stop criterion (AGA's
generations and ACO's iterations poll it; TDCA is never cut); it returns one
tour per group (empty tours for idle groups), each a closed tour through
home.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from planner.aco import aco_routing
from planner.aga import aga_routing
from planner.stop import StopCriterion
from planner.tdca import tdca
from planner.types import EnergyModel, FloatArray, GroupTour

__all__ = ["ROUTING", "RoutingSolver", "split_method"]


class RoutingSolver(Protocol):
    """Subproblem 1 by one method: one closed tour per group."""

    def __call__(
        self,
        centroids_xy: FloatArray,
        n_groups: int,
        energy: EnergyModel,
        rng: np.random.Generator,
        stop: StopCriterion | None = None,
    ) -> tuple[GroupTour, ...]: ...


def _tdca(
    centroids_xy: FloatArray,
    n_groups: int,
    energy: EnergyModel,
    rng: np.random.Generator,
    stop: StopCriterion | None = None,
) -> tuple[GroupTour, ...]:
    del rng, stop  # TDCA is deterministic, and one run (paper Alg. 1 + 2)
    return tdca(centroids_xy, n_groups, energy)


ROUTING: dict[str, RoutingSolver] = {
    "tdca": _tdca,
    "aga": aga_routing,  # paper Sec. V-A (planner.aga)
    "aco": aco_routing,  # paper Sec. VII-A comparator (planner.aco)
}


def split_method(method: str) -> tuple[str, bool]:
    """``"tdca-rand"`` -> ``("tdca", True)``; ``"tdca"`` -> ``("tdca", False)``."""
    if method.endswith("-rand"):
        return method.removesuffix("-rand"), True
    return method, False

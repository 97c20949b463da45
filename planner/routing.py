"""Subproblem 1 solvers by name, and how a ``--method`` name splits.

A method is ``<routing>`` (routes, then the two-step greedy allocation, the
paper's "-MinMax") or ``<routing>-rand`` (routes, then random allocation).
Every routing solver has the signature of :data:`RoutingSolver`: the group
cities (anchor centroids, ``(M, 2)`` metres around home), the group count,
the energy model and a seeded generator; it returns one tour per group
(empty tours for idle groups), each a closed tour through home.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from planner.aco import aco_routing
from planner.aga import aga_routing
from planner.tdca import tdca
from planner.types import EnergyModel, FloatArray, GroupTour

__all__ = ["ROUTING", "RoutingSolver", "split_method"]

RoutingSolver = Callable[
    [FloatArray, int, EnergyModel, np.random.Generator], tuple[GroupTour, ...]
]


def _tdca(
    centroids: FloatArray, n_groups: int, energy: EnergyModel, rng: np.random.Generator
) -> tuple[GroupTour, ...]:
    del rng  # TDCA is deterministic
    return tdca(centroids, n_groups, energy)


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

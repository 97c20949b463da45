"""Subproblem 2: which UAV of a group measures at which anchor of each target.

An allocation for a group with tour ``t_1 .. t_M'`` is an ``(M', 3)`` integer
array ``a``: vehicle (slot) ``k`` measures target ``t_i`` at its anchor
``a[i, k]``; every row is a permutation of (0, 1, 2), which is the paper's
C9-1 (three distinct anchors, three distinct UAVs). A row is one of the six
choices of Fig. 5.

- :func:`greedy` is Alg. 3: the first target in slot order, then per segment
  ``t_i -> t_i+1`` the choice whose longest of the three legs is shortest.
- :func:`local_adjustment` is Alg. 4: one pass over the targets; at each, try
  the six choices with every other row fixed and keep the one with the
  smallest maximum *closed-tour* length (legs from and back to home included,
  as C9-3 demands; the paper leaves the first target out of the pass, we
  include it since its legs from home are part of the energy too). Ties keep
  the current row, so the pass never raises the maximum.
- :func:`random_allocation` is the "-Rand" baseline: a uniform permutation
  per target.
"""

from __future__ import annotations

import itertools

import numpy as np
import numpy.typing as npt

from planner.types import FloatArray

__all__ = [
    "PERMUTATIONS",
    "allocation_lengths_m",
    "greedy",
    "local_adjustment",
    "random_allocation",
]

PERMUTATIONS: npt.NDArray[np.int64] = np.array(
    list(itertools.permutations(range(3))), dtype=np.int64
)
"""The six choices of Fig. 5, row ``j`` maps slot ``k`` to anchor ``PERMUTATIONS[j, k]``."""

IntArray = npt.NDArray[np.int64]


def _positions(anchors_xy: FloatArray, alloc: IntArray) -> FloatArray:
    """``(M', 3, 2)`` anchors + allocation -> ``(3, M', 2)`` per-vehicle waypoints."""
    m = len(alloc)
    return np.asarray(anchors_xy)[np.arange(m)[:, None], alloc].transpose(1, 0, 2)


def allocation_lengths_m(anchors_xy: FloatArray, alloc: IntArray) -> FloatArray:
    """Closed horizontal tour length of each of the three vehicles, ``(3,)`` metres."""
    if len(alloc) == 0:
        return np.zeros(3)
    pos = _positions(anchors_xy, alloc)
    home = np.zeros((3, 1, 2))
    path = np.concatenate([home, pos, home], axis=1)
    lengths: FloatArray = np.linalg.norm(np.diff(path, axis=1), axis=2).sum(axis=1)
    return lengths


def greedy(anchors_xy: FloatArray) -> IntArray:
    """Alg. 3 on a group's anchors in tour order, ``(M', 3, 2)`` -> ``(M', 3)``."""
    anchors = np.asarray(anchors_xy, dtype=np.float64)
    m = len(anchors)
    alloc = np.zeros((m, 3), dtype=np.int64)
    if m == 0:
        return alloc
    alloc[0] = PERMUTATIONS[0]
    for i in range(1, m):
        prev = anchors[i - 1][alloc[i - 1]]  # (3, 2): where each slot stands
        # legs[j, k]: slot k's leg under choice j
        legs = np.linalg.norm(anchors[i][PERMUTATIONS] - prev[None, :, :], axis=2)
        alloc[i] = PERMUTATIONS[int(np.argmin(legs.max(axis=1)))]
    return alloc


def local_adjustment(anchors_xy: FloatArray, start: IntArray) -> IntArray:
    """Alg. 4: one pass of per-target re-choice minimising the max closed tour."""
    anchors = np.asarray(anchors_xy, dtype=np.float64)
    alloc = np.array(start, dtype=np.int64, copy=True)
    m = len(alloc)
    home = np.zeros(2)
    for i in range(m):
        pos = _positions(anchors, alloc)  # (3, m, 2)
        total = allocation_lengths_m(anchors, alloc)
        before = pos[:, i - 1] if i > 0 else np.tile(home, (3, 1))
        after = pos[:, i + 1] if i + 1 < m else np.tile(home, (3, 1))
        old = np.linalg.norm(pos[:, i] - before, axis=1) + np.linalg.norm(
            after - pos[:, i], axis=1
        )
        cand = anchors[i][PERMUTATIONS]  # (6, 3, 2)
        new = np.linalg.norm(cand - before[None], axis=2) + np.linalg.norm(
            after[None] - cand, axis=2
        )
        worst = (total[None, :] - old[None, :] + new).max(axis=1)  # (6,)
        current = int(np.flatnonzero((alloc[i] == PERMUTATIONS).all(axis=1))[0])
        best = int(np.argmin(worst))
        if worst[best] < worst[current]:
            alloc[i] = PERMUTATIONS[best]
    return alloc


def random_allocation(m: int, rng: np.random.Generator) -> IntArray:
    """A uniformly random choice per target (the paper's "-Rand" allocation)."""
    idx = rng.integers(0, len(PERMUTATIONS), size=m)
    return PERMUTATIONS[idx].copy()

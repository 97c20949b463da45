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
    """Alg. 3 on a group's anchors in tour order, ``(M', 3, 2)`` -> ``(M', 3)``.

    The longest leg of every (previous choice, choice) pair is computed for
    all segments at once; the walk through them is then the sequential
    Alg. 3 (the same legs, bit for bit, as one segment at a time).
    """
    anchors = np.asarray(anchors_xy, dtype=np.float64)
    m = len(anchors)
    alloc = np.zeros((m, 3), dtype=np.int64)
    if m == 0:
        return alloc
    cand = anchors[:, PERMUTATIONS]  # (m, 6, 3, 2): where each slot stands
    # worst[i - 1, p, j]: the longest leg into target i under choice j after p
    worst = np.linalg.norm(
        cand[1:, None, :, :, :] - cand[:-1, :, None, :, :], axis=4
    ).max(axis=3)
    best = worst.argmin(axis=2).tolist()  # (m - 1, 6)
    choice = [0] * m
    for i in range(1, m):
        choice[i] = best[i - 1][choice[i - 1]]
    alloc[:] = PERMUTATIONS[choice]
    return alloc


def local_adjustment(anchors_xy: FloatArray, start: IntArray) -> IntArray:
    """Alg. 4: one pass of per-target re-choice minimising the max closed tour.

    The legs of the three closed tours are kept in one ``(3, M'+1)`` array
    and only the two legs at a re-chosen target are recomputed, so the pass
    is O(M') numpy calls of O(M') work, with the same numbers as computing
    each closed tour afresh (:func:`allocation_lengths_m`: the same norms,
    the same sum).
    """
    anchors = np.asarray(anchors_xy, dtype=np.float64)
    alloc = np.array(start, dtype=np.int64, copy=True)
    m = len(alloc)
    if m == 0:
        return alloc
    home = np.zeros((3, 1, 2))
    pos = np.concatenate([home, _positions(anchors, alloc), home], axis=1)
    legs = np.linalg.norm(np.diff(pos, axis=1), axis=2)  # (3, m + 1)
    for i in range(m):
        total = legs.sum(axis=1)
        before, here, after = pos[:, i], pos[:, i + 1], pos[:, i + 2]
        old = np.linalg.norm(here - before, axis=1) + np.linalg.norm(
            after - here, axis=1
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
            pos[:, i + 1] = anchors[i][alloc[i]]
            legs[:, i : i + 2] = np.linalg.norm(
                np.diff(pos[:, i : i + 3], axis=1), axis=2
            )
    return alloc


def random_allocation(m: int, rng: np.random.Generator) -> IntArray:
    """A uniformly random choice per target (the paper's "-Rand" allocation)."""
    idx = rng.integers(0, len(PERMUTATIONS), size=m)
    return PERMUTATIONS[idx].copy()

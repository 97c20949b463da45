"""Subproblem 2 solved exactly: a dynamic programme over the six bijections.

For a group's target sequence the state after target ``i`` is the slot
bijection used there (6 choices) and the vector ``L`` of the three UAVs'
accumulated lengths. A vector dominated by another of the same bijection
(no smaller in every slot) can never end better, so each state keeps only
its Pareto front; vectors whose longest component already reaches the best
known complete allocation are dropped too (lengths only grow). The UAVs are
interchangeable, so the first target is fixed to the identity.

The fronts are capped at ``max_front`` vectors per state (the best by longest
component, then sum). If the cap never bites the result is optimal; if it
does, the result is still a valid allocation no worse than the start it was
given, and :attr:`ExactAllocation.optimal` says so.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from planner.allocate import PERMUTATIONS, allocation_lengths_m
from planner.types import FloatArray

__all__ = ["ExactAllocation", "exact_allocation"]

IntArray = npt.NDArray[np.int64]


@dataclass(frozen=True, slots=True)
class ExactAllocation:
    """Result: ``alloc`` (M', 3), its three lengths, and whether it is optimal."""

    alloc: IntArray
    lengths_m: FloatArray
    optimal: bool


def _fronts(
    cand: FloatArray, alive: npt.NDArray[np.bool_], cap: int
) -> tuple[IntArray, bool]:
    """Per state, the indices of its non-dominated live candidates (best first).

    ``cand`` is ``(6, n, 3)``, ``alive`` ``(6, n)``. Returns ``(6, cap)`` indices
    into ``n`` (``-1`` for unused) and whether any front had to be cut.
    """
    big = np.where(alive[..., None], cand, np.inf)
    key_max, key_sum = big.max(axis=2), big.sum(axis=2)
    order = np.lexsort((key_sum, key_max), axis=1)  # (6, n): best first
    v = np.take_along_axis(big, order[..., None], axis=1)
    # le[s, i, j]: v_i <= v_j in every slot (three 2-D comparisons are much
    # cheaper than one 4-D comparison reduced over its last axis)
    le = v[:, :, None, 0] <= v[:, None, :, 0]
    le &= v[:, :, None, 1] <= v[:, None, :, 1]
    le &= v[:, :, None, 2] <= v[:, None, :, 2]
    # v_i dominates v_j if v_i <= v_j and i comes first (ties: keep the first)
    earlier = np.triu(np.ones(le.shape[1:], dtype=bool), k=1)
    dominated = (le & earlier[None]).any(axis=1)
    keep = ~dominated & np.isfinite(v[..., 0])
    out = np.full((6, cap), -1, dtype=np.int64)
    capped = False
    for s in range(6):
        idx = order[s][keep[s]]
        capped |= len(idx) > cap
        idx = idx[:cap]
        out[s, : len(idx)] = idx
    return out, capped


def exact_allocation(
    anchors_xy: FloatArray, start: IntArray | None = None, *, max_front: int = 24
) -> ExactAllocation:
    """Min-max slot allocation for one group's anchors in tour order, ``(M', 3, 2)``.

    ``start`` (an allocation, e.g. Alg. 3 + 4) seeds the pruning bound; the
    result is never worse than it.
    """
    anchors = np.asarray(anchors_xy, dtype=np.float64)
    m = len(anchors)
    if m == 0:
        empty = np.zeros((0, 3), dtype=np.int64)
        return ExactAllocation(empty, np.zeros(3), True)
    best_alloc = (
        np.array(start, dtype=np.int64)
        if start is not None
        else np.tile(PERMUTATIONS[0], (m, 1))
    )
    best_lengths = allocation_lengths_m(anchors, best_alloc)
    bound = float(best_lengths.max())
    perms = PERMUTATIONS
    # Lengths still to come after target i, valid for every slot: the shortest
    # leg of each remaining segment, and the shortest way home (for the max);
    # three times the transport distance of each segment (for the sum).
    seg = np.linalg.norm(anchors[:-1, :, None, :] - anchors[1:, None, :, :], axis=-1)
    home_min = float(np.linalg.norm(anchors[-1], axis=1).min())
    seg_min = seg.reshape(m - 1, 9).min(axis=1)
    rest_max = np.append(np.cumsum(seg_min[::-1])[::-1], 0.0) + home_min
    seg_sum = np.array(
        [seg[i][np.arange(3), PERMUTATIONS].sum(axis=1).min() for i in range(m - 1)]
    )
    home_sum = float(np.linalg.norm(anchors[-1], axis=1).sum())
    rest_sum = np.append(np.cumsum(seg_sum[::-1])[::-1], 0.0) + home_sum
    # Per target i: for each bijection j, the positions of the three slots (3, 2).
    pos = anchors[:, perms, :]  # (m, 6, 3, 2)
    # layers[i][j] = (vectors (n, 3), parent index into the previous layer's flat list)
    first = np.linalg.norm(pos[0, 0], axis=1)[None, :]  # identity only
    fronts: list[list[FloatArray]] = [[first] + [np.zeros((0, 3))] * 5]
    back: list[list[IntArray]] = [
        [np.full(1, -1, dtype=np.int64)] + [np.zeros(0, dtype=np.int64)] * 5
    ]
    optimal = True
    for i in range(1, m):
        prev_vecs = np.concatenate(fronts[-1], axis=0)
        prev_state = np.concatenate(
            [np.full(len(f), j, dtype=np.int64) for j, f in enumerate(fronts[-1])]
        )
        prev_flat = np.arange(len(prev_vecs), dtype=np.int64)
        # leg[j_prev, j_new, k]
        leg = np.linalg.norm(pos[i - 1][:, None, :, :] - pos[i][None, :, :, :], axis=-1)
        cand = prev_vecs[None, :, :] + leg[prev_state].transpose(1, 0, 2)  # (6, n, 3)
        alive = (cand.max(axis=2) + rest_max[i] < bound - 1e-9) & (
            (cand.sum(axis=2) + rest_sum[i]) / 3.0 < bound - 1e-9
        )
        picked, capped = _fronts(cand, alive, max_front)
        optimal &= not capped
        layer_v: list[FloatArray] = []
        layer_b: list[IntArray] = []
        for j in range(6):
            idx = picked[j][picked[j] >= 0]
            layer_v.append(cand[j, idx])
            layer_b.append(prev_flat[idx])
        fronts.append(layer_v)
        back.append(layer_b)
        if all(len(v) == 0 for v in layer_v):
            # Nothing beats the start: it is the answer (optimal if never capped).
            return ExactAllocation(best_alloc, best_lengths, optimal)
    last = fronts[-1]
    home = np.linalg.norm(pos[m - 1], axis=-1)  # (6, 3)
    best_val, best_state, best_idx = bound, -1, -1
    for j, v in enumerate(last):
        if len(v) == 0:
            continue
        total = (v + home[j]).max(axis=1)
        k = int(np.argmin(total))
        if total[k] < best_val - 1e-9:
            best_val, best_state, best_idx = float(total[k]), j, k
    if best_state < 0:
        return ExactAllocation(best_alloc, best_lengths, optimal)
    # Walk the parents back to the first target.
    states = np.zeros(m, dtype=np.int64)
    states[m - 1] = best_state
    idx = best_idx
    for i in range(m - 1, 0, -1):
        flat_parent = int(back[i][states[i]][idx])
        sizes = np.cumsum([len(f) for f in fronts[i - 1]])
        j = int(np.searchsorted(sizes, flat_parent, side="right"))
        states[i - 1] = j
        idx = flat_parent - (int(sizes[j - 1]) if j > 0 else 0)
    alloc = perms[states].copy()
    return ExactAllocation(alloc, allocation_lengths_m(anchors, alloc), optimal)

"""Distances between anchor triples: what a group's three UAVs really fly.

A target is a triple ``A = (a_0, a_1, a_2)`` of anchors (horizontal metres
around home). When a group moves from target ``A`` to target ``B`` each UAV
flies from its anchor of ``A`` to its anchor of ``B`` under one of the six
slot bijections ``s`` (Fig. 5). Two distances of triples follow:

- ``bottleneck(A, B) = min_s max_k |a_k - b_s(k)|``, the longest single leg
  under the best bijection (the discrete W-infinity distance, a metric). Per
  segment, Alg. 3 picks exactly this bijection, so along a tour every UAV's
  length is at most the sum of the bottlenecks plus the longest home legs:
  routing on it minimises an *upper* bound of the longest UAV route.
- ``transport(A, B) = min_s sum_k |a_k - b_s(k)| / 3``, the mean leg under the
  best bijection (the W-1 distance of the uniform 3-point measures, a metric).
  Along a tour, the three routes' mean length is at least the sum of these, so
  it gives *lower* bounds.

Home is the triple ``(0, 0, 0)``: its bottleneck to ``A`` is ``max_k |a_k|``
and its transport distance ``mean_k |a_k|``.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from planner.allocate import PERMUTATIONS
from planner.types import FloatArray

__all__ = [
    "TripleDistances",
    "bottleneck",
    "home_bottleneck",
    "home_transport",
    "transport",
]


def _legs(a: FloatArray, b: FloatArray) -> FloatArray:
    """``(3, 2)`` vs ``(n, 3, 2)`` -> ``(n, 6, 3)`` leg lengths per bijection."""
    moved = b[:, PERMUTATIONS, :]  # (n, 6, 3, 2): b_s(k)
    legs: FloatArray = np.linalg.norm(moved - a[None, None, :, :], axis=-1)
    return legs


def bottleneck(a: FloatArray, b: FloatArray) -> FloatArray:
    """Bottleneck distance from triple ``a`` (3, 2) to each of ``b`` (n, 3, 2)."""
    out: FloatArray = _legs(a, b).max(axis=2).min(axis=1)
    return out


def transport(a: FloatArray, b: FloatArray) -> FloatArray:
    """Mean-leg transport distance from ``a`` (3, 2) to each of ``b`` (n, 3, 2)."""
    out: FloatArray = _legs(a, b).sum(axis=2).min(axis=1) / 3.0
    return out


def home_bottleneck(b: FloatArray) -> FloatArray:
    """``max_k |b_k|`` for each triple of ``b`` (n, 3, 2)."""
    out: FloatArray = np.linalg.norm(b, axis=-1).max(axis=1)
    return out


def home_transport(b: FloatArray) -> FloatArray:
    """``mean_k |b_k|`` for each triple of ``b`` (n, 3, 2)."""
    out: FloatArray = np.linalg.norm(b, axis=-1).mean(axis=1)
    return out


_FLAT = tuple(tuple(3 * k + int(p[k]) for k in range(3)) for p in PERMUTATIONS)
PAIR_BLOCK = 1 << 16
"""Pairs :meth:`TripleDistances.pairs` computes at once (about 5 MB per
temporary)."""
"""Per bijection, the flat indices ``3 k + p(k)`` of its three legs."""


class TripleDistances:
    """The ``(M+1, M+1)`` triple distances (home at index ``M``), computed on demand.

    Indexed like the dense matrix (``d[i, j]`` with integers, index arrays
    that broadcast, or slices), it stores only the triples: O(M) memory at
    any size, about 0.2 us per distance. ``metric`` is ``"transport"`` or
    ``"bottleneck"``; ``home_extra_m`` (M,) is added to each target's
    distance from home. A pair is always evaluated in one orientation (the
    lower index first), so the distances are exactly symmetric; the diagonal
    is 0.
    """

    def __init__(
        self, triples: FloatArray, home_extra_m: FloatArray, *, metric: str
    ) -> None:
        if metric not in ("transport", "bottleneck"):
            raise ValueError(f"metric {metric!r}: 'transport' or 'bottleneck'")
        self.triples = np.asarray(triples, dtype=np.float64)
        self.metric = metric
        from_home = home_transport if metric == "transport" else home_bottleneck
        self.home_m = from_home(self.triples) + np.asarray(home_extra_m, dtype=float)
        self.shape = (len(self.triples) + 1, len(self.triples) + 1)
        self._x = np.ascontiguousarray(self.triples[:, :, 0])
        self._y = np.ascontiguousarray(self.triples[:, :, 1])

    def __len__(self) -> int:
        return self.shape[0]

    def __getitem__(self, key: object) -> FloatArray:
        """``d[i, j]`` as for the dense matrix; slices are taken as outer axes."""
        i_key, j_key = key if isinstance(key, tuple) else (key, slice(None))
        every = np.arange(self.shape[0], dtype=np.int64)
        i = every[i_key] if isinstance(i_key, slice) else np.asarray(i_key, np.int64)
        j = every[j_key] if isinstance(j_key, slice) else np.asarray(j_key, np.int64)
        if isinstance(i_key, slice) and isinstance(j_key, slice):
            i, j = i[:, None], j[None, :]
        elif isinstance(j_key, slice):
            i = i[..., None]
        elif isinstance(i_key, slice):
            i = i.reshape(i.shape + (1,) * j.ndim)
        i, j = np.broadcast_arrays(i, j)
        lo, hi = np.minimum(i, j).ravel(), np.maximum(i, j).ravel()
        m = len(self.triples)
        out = np.zeros(lo.shape)
        home = (hi == m) & (lo < m)
        out[home] = self.home_m[lo[home]]
        pair = (hi < m) & (lo != hi)
        if pair.any():
            out[pair] = self.pairs(lo[pair], hi[pair])
        result: FloatArray = out.reshape(i.shape)
        return result

    def pairs(self, a: npt.NDArray[np.int64], b: npt.NDArray[np.int64]) -> FloatArray:
        """Distances of the target pairs ``(a[n], b[n])`` (no home index), in
        blocks of :data:`PAIR_BLOCK` pairs: the nine legs of a pair take 72
        bytes per temporary, so a long route's whole sub-matrix (a million
        pairs) would otherwise hold several hundred MB at once."""
        a, b = np.asarray(a, dtype=np.int64), np.asarray(b, dtype=np.int64)
        if len(a) <= PAIR_BLOCK:
            return self._pairs(a, b)
        out = np.empty(len(a))
        for lo in range(0, len(a), PAIR_BLOCK):
            out[lo : lo + PAIR_BLOCK] = self._pairs(
                a[lo : lo + PAIR_BLOCK], b[lo : lo + PAIR_BLOCK]
            )
        return out

    def _pairs(self, a: npt.NDArray[np.int64], b: npt.NDArray[np.int64]) -> FloatArray:
        dx = self._x[a][:, :, None] - self._x[b][:, None, :]
        dy = self._y[a][:, :, None] - self._y[b][:, None, :]
        leg = np.sqrt(dx * dx + dy * dy).reshape(-1, 9)  # leg[:, 3k + l] = |a_k - b_l|
        if self.metric == "transport":
            best = np.minimum.reduce(
                [leg[:, i] + leg[:, j] + leg[:, k] for i, j, k in _FLAT]
            )
            out: FloatArray = best / 3.0
            return out
        worst: FloatArray = np.minimum.reduce(
            [
                np.maximum(np.maximum(leg[:, i], leg[:, j]), leg[:, k])
                for i, j, k in _FLAT
            ]
        )
        return worst

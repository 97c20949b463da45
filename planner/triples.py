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
    "RouteBlocks",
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
_ROWWISE_FROM = 256
"""From this many pairs at once :meth:`TripleDistances.pairs` computes the
nine legs one by one (1.6 times faster at 1 250 pairs; slower at 100)."""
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
        # (3, M): a target's k-th anchor coordinates in row k
        self._xt = np.ascontiguousarray(self.triples[:, :, 0].T)
        self._yt = np.ascontiguousarray(self.triples[:, :, 1].T)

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
        xa, xb = self._xt[:, a], self._xt[:, b]
        ya, yb = self._yt[:, a], self._yt[:, b]
        n = len(a)
        if n >= _ROWWISE_FROM:  # leg by leg: contiguous rows, fewer temporaries
            leg = np.empty((9, n))
            for k in range(3):
                for m in range(3):
                    dx, dy = xa[k] - xb[m], ya[k] - yb[m]
                    np.sqrt(dx * dx + dy * dy, out=leg[3 * k + m])
        else:  # all nine at once: fewer calls
            dx = xa[:, None, :] - xb[None, :, :]
            dy = ya[:, None, :] - yb[None, :, :]
            leg = np.sqrt(dx * dx + dy * dy).reshape(9, n)
        # leg[3 k + m] = |a_k - b_m|; per bijection its three legs
        best: FloatArray | None = None
        for i, j, k in _FLAT:
            if self.metric == "transport":
                s = leg[i] + leg[j]
                s += leg[k]
            else:
                s = np.maximum(leg[i], leg[j])
                np.maximum(s, leg[k], out=s)
            best = s if best is None else np.minimum(best, s, out=best)
        assert best is not None
        if self.metric == "transport":
            out: FloatArray = best / 3.0
            return out
        return best


class RouteBlocks:
    """The distance blocks of routes that change a few targets at a time.

    :meth:`block` returns the ``(n+1, n+1)`` distances among a route's
    targets and home (home last), as ``d[nodes][:, nodes]`` does, reading
    again only what it has not kept: each target's distances from the last
    block it was in. A move between routes changes a few targets of each,
    so a route's new block is mostly copied from the old blocks its targets
    come from (those holding at least :attr:`keep_from` of them), the rest
    computed in one read per block pair and one for the others' rows. The
    values are ``d``'s own (each pair evaluated in one orientation), so the
    block is the one ``d`` gives. Routes longer than :attr:`max_targets` are
    not kept (their block alone is large).
    """

    keep_from = 8
    max_targets = 500

    def __init__(self, d: TripleDistances) -> None:
        self.d = d
        m = len(d.triples)
        self._where = np.full(m, -1, dtype=np.int64)  # block id of each target
        self._at = np.zeros(m, dtype=np.int64)  # its index in that block
        self._blocks: dict[int, FloatArray] = {}
        self._refs: dict[int, int] = {}
        self._next = 0

    def block(self, nodes: npt.NDArray[np.int64]) -> FloatArray:
        """The block of ``nodes`` (targets, then home)."""
        t = np.asarray(nodes, dtype=np.int64)[:-1]
        n = len(t)
        if n > self.max_targets:
            out: FloatArray = self.d[nodes[:, None], nodes[None, :]]
            return out
        out = np.empty((n + 1, n + 1))
        out[n, :n] = out[:n, n] = self.d.home_m[t]
        out[n, n] = 0.0
        src = self._where[t]
        ids, counts = np.unique(src, return_counts=True)
        kept = [
            int(b)
            for b, c in zip(ids, counts, strict=True)
            if b >= 0 and c >= self.keep_from
        ]
        parts = [np.flatnonzero(src == b) for b in kept]
        for b, i in zip(kept, parts, strict=True):
            j = self._at[t[i]]
            out[np.ix_(i, i)] = self._blocks[b][np.ix_(j, j)]
        for x in range(len(parts)):
            for y in range(x + 1, len(parts)):
                i, j = parts[x], parts[y]
                cross = self.d[t[i][:, None], t[j][None, :]]
                out[np.ix_(i, j)] = cross
                out[np.ix_(j, i)] = cross.T
        rest = np.flatnonzero(~np.isin(src, kept)) if kept else np.arange(n)
        if len(rest):
            rows = self.d[t[rest][:, None], t[None, :]]
            out[rest, :n] = rows
            out[:n, rest] = rows.T
        self._keep(t, out)
        return out

    def _keep(self, t: npt.NDArray[np.int64], block: FloatArray) -> None:
        """Remember ``block`` as where ``t``'s distances are; drop the blocks
        no target reads from any more (and keep none for no target)."""
        if not len(t):
            return
        bid = self._next
        self._next += 1
        old = self._where[t]
        ids, counts = np.unique(old[old >= 0], return_counts=True)
        for b, c in zip(ids, counts, strict=True):
            self._refs[int(b)] -= int(c)
            if self._refs[int(b)] == 0:
                del self._refs[int(b)], self._blocks[int(b)]
        self._where[t] = bid
        self._at[t] = np.arange(len(t))
        self._blocks[bid] = block
        self._refs[bid] = len(t)

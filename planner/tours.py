"""A fast closed tour through home: nearest neighbour, then 2-opt and Or-opt.

``fair`` needs a start tour per TDCA subtree (paper Alg. 2 uses Christofides,
whose odd-vertex matching grows as O(n^3) and takes seconds on subtrees of a
few hundred targets). :func:`quick_tour` builds one in O(n^2) time instead:

1. nearest neighbour from home;
2. local search to a local optimum of two moves, both restricted to each
   city's ``k`` nearest cities (neighbour lists, as in Johnson & McGeoch's
   TSP local search): 2-opt (a city is joined to one of its neighbours and
   the path between is reversed) and Or-opt (a string of 1-3 consecutive
   cities moves, either way round, next to a neighbour of one of its ends).
   Every step evaluates all candidate moves at once and applies the best.

On uniform random points this lands a few per cent above the optimal tour,
typically below Christofides. It is a start only: ``fair`` re-optimises the
routes on its own distance. ``--method tdca`` keeps Christofides (Alg. 2).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
import numpy.typing as npt

from planner.types import FloatArray

__all__ = ["improve_cycle", "quick_tour"]

IntArray = npt.NDArray[np.int64]

_EPS = 1e-9
_NEIGHBOURS = 10
_MAX_STRING = 3


def quick_tour(
    points_xy: FloatArray, members: Sequence[int], *, neighbours: int = _NEIGHBOURS
) -> tuple[int, ...]:
    """Closed tour home (the origin) -> ``members`` -> home; the members in order."""
    n = len(members)
    if n <= 3:  # every order of up to three cities is one cycle or its reverse
        return tuple(int(v) for v in members)
    xy = np.vstack([np.asarray(points_xy, dtype=np.float64)[list(members)], [0, 0]])
    d = np.linalg.norm(xy[:, None, :] - xy[None, :, :], axis=-1)
    k = min(neighbours, n)  # n + 1 nodes: n others per node
    near = np.argsort(d + np.diag(np.full(n + 1, np.inf)), axis=1, kind="stable")
    t = _improve(d, _nearest_neighbour(d), near[:, :k])
    home = int(np.flatnonzero(t == n)[0])
    t = np.roll(t, -home)[1:]
    return tuple(int(members[v]) for v in t)


def improve_cycle(
    d: FloatArray,
    cycle: IntArray,
    *,
    neighbours: int = _NEIGHBOURS,
    focus: Sequence[int] | None = None,
    nodes: IntArray | None = None,
) -> IntArray:
    """``cycle`` (a permutation of ``0 .. len(d) - 1``) after 2-opt + Or-opt.

    ``d`` is any dense symmetric distance matrix; the moves are those of
    :func:`quick_tour` (neighbour lists of ``neighbours`` nodes), applied to a
    local optimum. With ``focus`` (nodes) the descent starts from those nodes
    only, with don't-look bits (for a cycle that was a local optimum before
    they changed). The result never is longer. With ``nodes`` the cities are
    ``nodes`` of a larger matrix ``d`` (city ``i`` is its node ``nodes[i]``):
    the same as on the block ``d[nodes][:, nodes]``, without building it.
    """
    if nodes is not None:
        lab = np.asarray(nodes, dtype=np.int64)
        if focus is None or len(lab) <= 3:
            block = np.asarray(d, dtype=np.float64)[lab][:, lab]
            return improve_cycle(block, cycle, neighbours=neighbours, focus=focus)
        return _improve_nodes(
            np.asarray(d, dtype=np.float64), lab, cycle, focus, neighbours
        )
    n = len(d)
    t = np.array(cycle, dtype=np.int64, copy=True)
    if n <= 3:
        return t
    k = min(neighbours, n - 1)
    dd = np.asarray(d, dtype=np.float64)
    if focus is None:
        return _improve(dd, t, _near_rows(dd, np.arange(n), k))
    # with a focus the descent reads few cities' lists: build them on demand
    active = np.zeros(n, dtype=bool)
    active[np.asarray(list(focus), dtype=np.int64)] = True
    near = np.zeros((n, k), dtype=np.int64)
    have = np.zeros(n, dtype=bool)

    def fill(cities: IntArray) -> None:
        missing = np.unique(cities[~have[cities]])
        if len(missing):
            near[missing] = _near_rows(dd, missing, k)
            have[missing] = True

    return _improve(dd, t, near, active, fill)


def _improve_nodes(
    d: FloatArray,
    lab: IntArray,
    cycle: IntArray,
    focus: Sequence[int],
    neighbours: int,
) -> IntArray:
    """:func:`improve_cycle` with ``nodes`` and a focus, on ``d``'s labels."""
    n = len(lab)
    k = min(neighbours, n - 1)
    local = np.full(len(d), -1, dtype=np.int64)
    local[lab] = np.arange(n)
    active = np.zeros(len(d), dtype=bool)
    active[lab[np.asarray(list(focus), dtype=np.int64)]] = True
    near = np.zeros((len(d), k), dtype=np.int64)
    have = np.zeros(len(d), dtype=bool)

    def fill(cities: IntArray) -> None:
        missing = np.unique(cities[~have[cities]])
        if len(missing):
            rows = d[missing][:, lab]  # the block's rows, in the block's order
            near[missing] = lab[_near_rows(rows, local[missing], k, square=False)]
            have[missing] = True

    t = _improve(d, lab[np.asarray(cycle, dtype=np.int64)], near, active, fill)
    out: IntArray = local[t]
    return out


def _near_rows(
    d: FloatArray, nodes: IntArray, k: int, *, square: bool = True
) -> IntArray:
    """The ``k`` nearest other cities of each of ``nodes``, nearest first.

    Row by row the same as over all cities: O(n) per row (a partition, then
    a sort of the ``k``), not O(n log n). Not ``square``: ``d`` holds just
    those rows (a copy, changed here).
    """
    n = d.shape[1]
    off = d[nodes] if square else d  # a copy: fancy indexing
    off[np.arange(len(nodes)), nodes] += np.inf
    if k >= n - 1:
        out: IntArray = np.argsort(off, axis=1, kind="stable")[:, :k]
        return out
    part = np.argpartition(off, k, axis=1)[:, :k]
    order = np.argsort(np.take_along_axis(off, part, axis=1), axis=1, kind="stable")
    near: IntArray = np.take_along_axis(part, order, axis=1)
    return near


def _nearest_neighbour(d: FloatArray) -> IntArray:
    """Cycle from the last node (home) always on to the nearest unvisited node."""
    n = len(d)
    seen = np.zeros(n, dtype=bool)
    order = np.empty(n, dtype=np.int64)
    here = n - 1
    for k in range(n):
        order[k] = here
        seen[here] = True
        if k + 1 < n:
            here = int(np.argmin(np.where(seen, np.inf, d[here])))
    return order


def _improve(
    d: FloatArray,
    t: IntArray,
    near: IntArray,
    active: npt.NDArray[np.bool_] | None = None,
    fill: Callable[[IntArray], None] | None = None,
) -> IntArray:
    """2-opt + Or-opt with neighbour lists to a local optimum (best move first).

    With ``active`` (per city), only moves starting at an active city are
    scored; a city whose moves gain nothing goes inactive, and the cities a
    move touches become active (don't-look bits, Bentley): the descent then
    costs what the changed part of the tour needs, not the whole tour.
    ``fill`` (with ``active``), if given, is called with the cities whose
    rows of ``near`` a step reads, before it reads them.
    """
    n = len(t)
    cap = 50 * n  # a guard only: every applied move shortens the tour
    for _ in range(cap):
        pos = np.empty(len(d), dtype=np.int64)  # d may hold more cities than t
        pos[t] = np.arange(n)
        rows = None if active is None else np.flatnonzero(active[t])
        if rows is not None and len(rows) == 0:
            break
        if fill is not None and rows is not None:  # every string's cities
            fill(t[(rows[:, None] + np.arange(_MAX_STRING)) % n].ravel())
        gain2, move2, row2 = _best_two_opt(d, t, pos, near, rows)
        gain3, move3, row3 = _best_or_opt(d, t, pos, near, rows)
        if active is not None and rows is not None:
            active[t[rows[np.maximum(row2, row3) <= _EPS]]] = False
        if max(gain2, gain3) <= _EPS:
            break
        if gain2 >= gain3:
            lo, hi = move2
            if active is not None:
                active[t[[lo, (lo + 1) % n, hi, (hi + 1) % n]]] = True
            t[lo + 1 : hi + 1] = t[lo + 1 : hi + 1][::-1].copy()
        else:
            if active is not None:
                i, length, after, _ = move3
                touched = t[(i + np.arange(-1, length + 1)) % n]
                j = int(pos[after])
                active[touched] = True
                active[t[[j, (j + 1) % n]]] = True
            t = _apply_or_opt(t, *move3)
    return t


def _best_two_opt(
    d: FloatArray,
    t: IntArray,
    pos: IntArray,
    near: IntArray,
    rows: IntArray | None = None,
) -> tuple[float, tuple[int, int], FloatArray]:
    """Best move removing edges (t_i, t_i+1), (t_j, t_j+1), t_j a neighbour of t_i.

    Only positions ``rows`` (default all) are tried as ``i``; also returns
    each row's best gain.
    """
    n = len(t)
    i = np.arange(n) if rows is None else rows
    a, b = t[i], t[(i + 1) % n]
    c = near[a]  # (n, k)
    j = pos[c]
    e = t[(j + 1) % n]
    gain = d[a, b][:, None] + d[c, e] - d[a[:, None], c] - d[b[:, None], e]
    flat = int(np.argmax(gain))
    row, col = divmod(flat, gain.shape[1])
    lo, hi = sorted((int(i[row]), int(j[row, col])))
    per_row: FloatArray = gain.max(axis=1)
    return float(gain[row, col]), (lo, hi), per_row


def _best_or_opt(
    d: FloatArray,
    t: IntArray,
    pos: IntArray,
    near: IntArray,
    rows: IntArray | None = None,
) -> tuple[float, tuple[int, int, int, bool], FloatArray]:
    """Best move of a string t_i .. t_i+L-1 (L <= 3) next to a neighbour of an end.

    Returns the gain and ``(i, L, c, reversed)``: the string goes right after
    city ``c``, in tour order or reversed. All string lengths, ends and sides
    are scored in one array (the first best in that order wins ties). Only
    strings starting at positions ``rows`` (default all) are moved; also
    returns each row's best gain.
    """
    n = len(t)
    idx = np.arange(n) if rows is None else rows
    longest = min(_MAX_STRING, n - 3)
    if longest < 1:
        return 0.0, (0, 1, 0, False), np.zeros(len(idx))
    # axes: (string length, which end touches c, after or before c, row, k);
    # in this order the first best wins (length, then s0 first, then after)
    lengths = np.arange(1, longest + 1)[:, None]
    s0 = t[idx][None, :]  # the string's two ends, (lengths, rows)
    s1 = t[(idx[None, :] + lengths - 1) % n]
    p, q = t[(idx - 1) % n][None, :], t[(idx[None, :] + lengths) % n]
    rem = d[p, s0] + d[s1, q] - d[p, q]
    s0 = np.broadcast_to(s0, s1.shape)
    end = np.stack([s0, s1], axis=1)  # (lengths, 2, rows)
    other = np.stack([s1, s0], axis=1)
    c = near[end][:, :, None]  # (lengths, 2, 1, rows, k): `end` goes next to c
    jc = pos[c]
    # insert between (c, succ c) if after, else (pred c, c); the string is
    # laid so that `end` touches c
    jo = (jc + np.array([1, -1])[:, None, None]) % n  # (lengths, 2, 2, rows, k)
    o = t[jo]
    end5, other5 = end[:, :, None, :, None], other[:, :, None, :, None]
    add = d[c, end5] + d[other5, o] - d[c, o]
    # both ends of the insertion edge must lie outside the string
    at = idx[:, None]
    size = lengths[:, :, None, None, None]
    ok = ((jc - at) % n >= size) & ((jo - at) % n >= size)
    gain = np.where(ok, rem[:, None, None, :, None] - add, -np.inf)
    per_row: FloatArray = gain.max(axis=(0, 1, 2, 4))
    flat = int(np.argmax(gain))
    g = float(gain.flat[flat])
    if not g > 0.0:
        return 0.0, (0, 1, 0, False), per_row
    li, si, ai, row, col = np.unravel_index(flat, gain.shape)
    length, starts_with_s0, after = int(li) + 1, si == 0, ai == 0
    # In tour order the string runs s0 .. s1. After c it must start with
    # `end`; before c it must end with `end`.
    rev = bool(starts_with_s0 != after)
    anchor = int(c[li, si, 0, row, col]) if after else int(o[li, si, ai, row, col])
    return g, (int(idx[row]), length, anchor, rev), per_row


def _apply_or_opt(t: IntArray, i: int, length: int, after: int, rev: bool) -> IntArray:
    """Move t_i .. t_i+length-1 right after city ``after``, reversed if ``rev``."""
    n = len(t)
    take = (i + np.arange(length)) % n
    string = t[take]
    if rev:
        string = string[::-1]
    rest = np.delete(t, take)
    k = int(np.flatnonzero(rest == after)[0])
    out: IntArray = np.concatenate([rest[: k + 1], string, rest[k + 1 :]])
    return out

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

from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from planner.types import FloatArray

__all__ = ["quick_tour"]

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


def _improve(d: FloatArray, t: IntArray, near: IntArray) -> IntArray:
    """2-opt + Or-opt with neighbour lists to a local optimum (best move first)."""
    n = len(t)
    cap = 50 * n  # a guard only: every applied move shortens the tour
    for _ in range(cap):
        pos = np.empty(n, dtype=np.int64)
        pos[t] = np.arange(n)
        gain2, move2 = _best_two_opt(d, t, pos, near)
        gain3, move3 = _best_or_opt(d, t, pos, near)
        if max(gain2, gain3) <= _EPS:
            break
        if gain2 >= gain3:
            lo, hi = move2
            t[lo + 1 : hi + 1] = t[lo + 1 : hi + 1][::-1].copy()
        else:
            t = _apply_or_opt(t, *move3)
    return t


def _best_two_opt(
    d: FloatArray, t: IntArray, pos: IntArray, near: IntArray
) -> tuple[float, tuple[int, int]]:
    """Best move removing edges (t_i, t_i+1), (t_j, t_j+1), t_j a neighbour of t_i."""
    n = len(t)
    i = np.arange(n)
    a, b = t, t[(i + 1) % n]
    c = near[a]  # (n, k)
    j = pos[c]
    e = t[(j + 1) % n]
    gain = d[a, b][:, None] + d[c, e] - d[a[:, None], c] - d[b[:, None], e]
    flat = int(np.argmax(gain))
    row, col = divmod(flat, gain.shape[1])
    lo, hi = sorted((int(i[row]), int(j[row, col])))
    return float(gain[row, col]), (lo, hi)


def _best_or_opt(
    d: FloatArray, t: IntArray, pos: IntArray, near: IntArray
) -> tuple[float, tuple[int, int, int, bool]]:
    """Best move of a string t_i .. t_i+L-1 (L <= 3) next to a neighbour of an end.

    Returns the gain and ``(i, L, c, reversed)``: the string goes right after
    city ``c``, in tour order or reversed.
    """
    n = len(t)
    best: tuple[float, tuple[int, int, int, bool]] = (0.0, (0, 1, 0, False))
    idx = np.arange(n)
    for length in range(1, min(_MAX_STRING, n - 3) + 1):
        s0, s1 = t, t[(idx + length - 1) % n]  # the string's two ends
        p, q = t[(idx - 1) % n], t[(idx + length) % n]
        removal = d[p, s0] + d[s1, q] - d[p, q]  # (n,)
        for end, other in ((s0, s1), (s1, s0)):
            c = near[end]  # (n, k): c's neighbour `end` goes next to c
            jc = pos[c]
            for after in (True, False):
                # insert between (c, succ c) if after, else (pred c, c); the
                # string is laid so that `end` touches c
                jo = (jc + 1) % n if after else (jc - 1) % n
                o = t[jo]
                add = d[c, end[:, None]] + d[other[:, None], o] - d[c, o]
                # both ends of the insertion edge must lie outside the string
                rel_c = (jc - idx[:, None]) % n
                rel_o = (jo - idx[:, None]) % n
                ok = (rel_c >= length) & (rel_o >= length)
                gain = np.where(ok, removal[:, None] - add, -np.inf)
                flat = int(np.argmax(gain))
                row, col = divmod(flat, gain.shape[1])
                g = float(gain[row, col])
                if g > best[0]:
                    # In tour order the string runs s0 .. s1. After c it must
                    # start with `end`; before c it must end with `end`.
                    starts_with_s0 = end is s0
                    rev = starts_with_s0 != after
                    anchor = int(c[row, col]) if after else int(o[row, col])
                    best = (g, (row, length, anchor, rev))
    return best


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

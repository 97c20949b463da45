"""The granular search's faster kernels against slow references.

Or-opt scored in one broadcast array, neighbour lists built on demand under a
focus, the changed-neighbour test in numpy, every granular move scored in one
array, and the don't-look bits of :meth:`planner.fair._Granular.best_move`:
each must give what the plain version gives.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner import fair
from planner.fair import _EPS, _changed, _Granular, fair_routes, neighbour_lists
from planner.tours import _MAX_STRING, _best_or_opt, _improve, improve_cycle
from planner.types import EnergyModel

E = EnergyModel()
IntArray = np.ndarray


def _or_opt_reference(
    d: np.ndarray, t: IntArray, pos: IntArray, near: IntArray, rows: IntArray | None
) -> tuple[float, tuple[int, int, int, bool], np.ndarray]:
    """The configuration-by-configuration Or-opt scoring it replaced."""
    n = len(t)
    idx = np.arange(n) if rows is None else rows
    configs, removal, ends, others, cs, jcs, jos = [], [], [], [], [], [], []
    for length in range(1, min(_MAX_STRING, n - 3) + 1):
        s0, s1 = t[idx], t[(idx + length - 1) % n]
        p, q = t[(idx - 1) % n], t[(idx + length) % n]
        rem = d[p, s0] + d[s1, q] - d[p, q]
        for starts_with_s0 in (True, False):
            end, other = (s0, s1) if starts_with_s0 else (s1, s0)
            c = near[end]
            jc = pos[c]
            for after in (True, False):
                configs.append((length, starts_with_s0, after))
                removal.append(rem)
                ends.append(end)
                others.append(other)
                cs.append(c)
                jcs.append(jc)
                jos.append((jc + 1) % n if after else (jc - 1) % n)
    if not configs:
        return 0.0, (0, 1, 0, False), np.zeros(len(idx))
    lengths = np.array([cfg[0] for cfg in configs])[:, None, None]
    end_a, other_a = np.array(ends)[:, :, None], np.array(others)[:, :, None]
    c_a, jc_a, jo_a = np.array(cs), np.array(jcs), np.array(jos)
    o_a = t[jo_a]
    add = d[c_a, end_a] + d[other_a, o_a] - d[c_a, o_a]
    ok = ((jc_a - idx[None, :, None]) % n >= lengths) & (
        (jo_a - idx[None, :, None]) % n >= lengths
    )
    gain = np.where(ok, np.array(removal)[:, :, None] - add, -np.inf)
    per_row = gain.max(axis=(0, 2))
    flat = int(np.argmax(gain))
    g = float(gain.flat[flat])
    if not g > 0.0:
        return 0.0, (0, 1, 0, False), per_row
    cfg, rest = divmod(flat, len(idx) * gain.shape[2])
    row, col = divmod(rest, gain.shape[2])
    length, starts_with_s0, after = configs[cfg]
    rev = starts_with_s0 != after
    anchor = int(c_a[cfg, row, col]) if after else int(o_a[cfg, row, col])
    return g, (int(idx[row]), length, anchor, rev), per_row


def _tour_problem(n: int, seed: int, ties: bool) -> np.ndarray:
    xy = np.random.default_rng(seed).random((n, 2)) * 100
    if ties:  # a coarse grid: many equal distances, so the tie order counts
        xy = np.round(xy / 25) * 25
    d: np.ndarray = np.linalg.norm(xy[:, None] - xy[None], axis=-1)
    return d


@settings(max_examples=300, deadline=None)
@given(st.integers(4, 40), st.integers(0, 10**6), st.booleans(), st.integers(1, 10))
def test_or_opt_in_one_array_equals_the_loop_over_configurations(
    n: int, seed: int, ties: bool, k: int
) -> None:
    d = _tour_problem(n, seed, ties)
    rng = np.random.default_rng(seed + 1)
    t = rng.permutation(n)
    pos = np.empty(n, dtype=np.int64)
    pos[t] = np.arange(n)
    k = min(k, n - 1)
    near = np.argsort(d + np.diag(np.full(n, np.inf)), axis=1, kind="stable")[:, :k]
    rows = None
    if seed % 2:
        rows = np.sort(rng.choice(n, size=int(rng.integers(1, n + 1)), replace=False))
    got = _best_or_opt(d, t, pos, near, rows)
    want = _or_opt_reference(d, t, pos, near, rows)
    assert got[0] == want[0]
    assert got[1] == want[1]
    assert np.array_equal(got[2], want[2])


@settings(max_examples=150, deadline=None)
@given(st.integers(4, 60), st.integers(0, 10**6), st.booleans())
def test_neighbour_lists_on_demand_give_the_same_descent(
    n: int, seed: int, ties: bool
) -> None:
    """``improve_cycle`` with a focus builds only the lists it reads."""
    d = _tour_problem(n, seed, ties)
    rng = np.random.default_rng(seed + 2)
    t = rng.permutation(n).astype(np.int64)
    focus = sorted(rng.choice(n, size=int(rng.integers(1, n + 1)), replace=False))
    k = min(10, n - 1)
    off = d + np.diag(np.full(n, np.inf))
    if k < n - 1:  # the lists as they were built before: all of them at once
        part = np.argpartition(off, k, axis=1)[:, :k]
        order = np.argsort(np.take_along_axis(off, part, axis=1), axis=1, kind="stable")
        near = np.take_along_axis(part, order, axis=1)
    else:
        near = np.argsort(off, axis=1, kind="stable")[:, :k]
    active = np.zeros(n, dtype=bool)
    active[focus] = True
    want = _improve(d, t.copy(), near, active)
    assert np.array_equal(improve_cycle(d, t, focus=focus), want)


@settings(max_examples=150, deadline=None)
@given(st.integers(4, 60), st.integers(0, 10**6), st.booleans(), st.booleans())
def test_a_cycle_read_in_a_larger_matrix_equals_its_block(
    n: int, seed: int, ties: bool, whole: bool
) -> None:
    """``improve_cycle(..., nodes=)`` reads the cities' distances in place."""
    d = _tour_problem(n + 25, seed, ties)
    rng = np.random.default_rng(seed + 3)
    nodes = rng.choice(n + 25, size=n, replace=False)
    cycle = rng.permutation(n)
    focus = None
    if not whole:
        focus = sorted(rng.choice(n, size=int(rng.integers(1, n + 1)), replace=False))
    want = improve_cycle(d[nodes][:, nodes], cycle, focus=focus)
    assert np.array_equal(improve_cycle(d, cycle, focus=focus, nodes=nodes), want)


def _changed_reference(old: list[int], new: list[int], home: int) -> list[int]:
    def adjacent(r: list[int]) -> dict[int, frozenset[int]]:
        path = [home, *r, home]
        out = {v: frozenset((path[i - 1], path[i + 1])) for i, v in enumerate(r, 1)}
        if r:
            out[home] = frozenset((r[0], r[-1]))
        return out

    before, after = adjacent(old), adjacent(new)
    moved = [i for i, v in enumerate(new) if before.get(v) != after[v]]
    if before.get(home) != after.get(home):
        moved.append(len(new))
    return moved


@given(st.integers(1, 12), st.data())
def test_changed_in_numpy_equals_the_neighbour_sets(
    home: int, data: st.DataObject
) -> None:
    targets = st.permutations(list(range(home)))
    old = data.draw(targets)[: data.draw(st.integers(0, home))]
    new = data.draw(targets)[: data.draw(st.integers(0, home))]
    if data.draw(st.booleans()) and old:  # a small edit of the old route
        new = list(old)
        i, j = (
            data.draw(st.integers(0, len(new) - 1)),
            data.draw(st.integers(0, len(new) - 1)),
        )
        new[i], new[j] = new[j], new[i]
    assert _changed(old, new, home) == _changed_reference(old, new, home)


def _search(m: int, groups: int, seed: int) -> _Granular:
    rng = np.random.default_rng(seed)
    triples = rng.random((m, 3, 2)) * 5000
    d = fair.triple_matrix(triples, np.zeros(m))
    order = rng.permutation(m).tolist()
    s = _Granular(
        d, E, [order[g::groups] for g in range(groups)], neighbour_lists(d, 6)
    )
    s.index()
    return s


def _moved(s: _Granular, a: int, kind: str, i: int, y: int, v: int) -> list[list[int]]:
    """The routes after one granular move, built from its definition."""
    routes = [list(r) for r in s.routes]
    b = int(s.route_of[y])
    ra, rb = routes[a], routes[b]
    x, k = ra[i], rb.index(y)
    if kind == "relocate":
        ra.pop(i)
        rb.insert(k + v, x)
    elif kind == "swap":
        ra[i], rb[k] = y, x
    elif v == 0:
        routes[a], routes[b] = ra[: i + 1] + rb[k:], rb[:k] + ra[i + 1 :]
    else:
        routes[a], routes[b] = rb[: k + 1] + ra[i:], ra[:i] + rb[k + 1 :]
    return routes


@pytest.mark.parametrize("seed", range(6))
def test_best_move_is_the_best_move_by_brute_force(seed: int) -> None:
    """Every granular move applied and costed from scratch: the best under
    (max, sum) is what :meth:`_Granular.best_move` scores it."""
    s = _search(36, 4, seed)
    old_max, old_sum = max(s.costs), sum(s.costs)
    for a in range(4):
        best = np.inf
        for i, x in enumerate(s.routes[a]):
            for y in s.near[x]:
                if s.route_of[y] == a:
                    continue
                for kind, v in (
                    ("2opt*", 0),
                    ("2opt*", 1),
                    ("relocate", 0),
                    ("relocate", 1),
                    ("swap", 0),
                ):
                    costs = [s.cost(r) for r in _moved(s, a, kind, i, int(y), v)]
                    new_max, new_sum = max(costs), sum(costs)
                    if new_max < old_max - _EPS:
                        best = min(best, new_max - old_max)
                    elif abs(new_max - old_max) <= _EPS and new_sum < old_sum - _EPS:
                        best = min(best, -1e-12 * (old_sum - new_sum))
        s.seen = {}  # a full evaluation
        move = s.best_move(a)
        if best == np.inf:
            assert move is None
            continue
        assert move is not None
        assert move[0] == pytest.approx(best, rel=1e-6, abs=1e-15)
        _, kind, i, j, v = move
        costs = [
            s.cost(r) for r in _moved(s, a, kind, i, int(s.near[s.routes[a][i], j]), v)
        ]
        assert max(costs) == pytest.approx(old_max + min(0.0, move[0]), abs=1e-6)


def test_dont_look_bits_leave_the_search_unchanged(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Routes scored only where something near them changed: the same rounds
    as scoring every target of every route each time."""
    rng = np.random.default_rng(4)
    m = 320
    d = fair.triple_matrix(rng.random((m, 3, 2)) * 5000, np.zeros(m))
    order = rng.permutation(m).tolist()
    start = [order[g::5] for g in range(5)]
    got = fair_routes(d, E, start, np.random.default_rng(1), max_rounds=8)
    monkeypatch.setattr(_Granular, "_looking", lambda self, a, xs: None)
    want = fair_routes(d, E, start, np.random.default_rng(1), max_rounds=8)
    assert got == want


def _triple_matrix_reference(trip: np.ndarray, metric: str) -> np.ndarray:
    """The target block of :func:`planner.fair.triple_matrix` as it was built
    before: every leg from one ``(m, 3, m, 3, 2)`` difference array."""
    from planner.allocate import PERMUTATIONS

    m = len(trip)
    diff = trip[:, :, None, None, :] - trip[None, None, :, :, :]
    legs = np.sqrt((diff * diff).sum(axis=-1))
    best = np.full((m, m), np.inf)
    for p in PERMUTATIONS:
        l0, l1, l2 = legs[:, 0, :, p[0]], legs[:, 1, :, p[1]], legs[:, 2, :, p[2]]
        if metric == "transport":
            best = np.minimum(best, l0 + l1 + l2)
        else:
            best = np.minimum(best, np.maximum(np.maximum(l0, l1), l2))
    out = best / 3.0 if metric == "transport" else best
    return np.minimum(out, out.T)


@settings(max_examples=60, deadline=None)
@given(
    st.integers(1, 60),
    st.integers(0, 10**6),
    st.sampled_from(["transport", "bottleneck"]),
    st.booleans(),
)
def test_triple_matrix_by_coordinate_equals_the_difference_array(
    m: int, seed: int, metric: str, grid: bool
) -> None:
    trip = np.random.default_rng(seed).random((m, 3, 2)) * 5000 - 2500
    if grid:  # equal legs
        trip = np.round(trip / 500) * 500
    d = fair.triple_matrix(trip, np.zeros(m), metric=metric)
    assert np.array_equal(d[:m, :m], _triple_matrix_reference(trip, metric))

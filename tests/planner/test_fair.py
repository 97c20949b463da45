"""The ``fair`` search's pieces: the triple matrix, the search, its time budget."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import planner.fair as fair_module
import planner.triples as triples_module
from planner.fair import (
    Distances,
    _changed,
    _Granular,
    fair_routes,
    neighbour_lists,
    triple_matrix,
)
from planner.scenario_gen import paper_scenario
from planner.solve import plan
from planner.triples import (
    TripleDistances,
    bottleneck,
    home_bottleneck,
    home_transport,
    transport,
)
from planner.types import EnergyModel, PlanParams
from tests.planner.invariants import check_plan

E = EnergyModel()


@given(st.integers(1, 30), st.integers(0, 10_000))
def test_triple_matrix_matches_the_pairwise_definition(m: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    triples = rng.random((m, 3, 2)) * 5000
    extra = rng.random(m) * 50
    for metric, between, from_home in (
        ("transport", transport, home_transport),
        ("bottleneck", bottleneck, home_bottleneck),
    ):
        d = triple_matrix(triples, extra, metric=metric)
        ref = np.array([between(triples[i], triples) for i in range(m)])
        assert np.allclose(d[:m, :m], np.minimum(ref, ref.T), rtol=0, atol=1e-9)
        assert np.array_equal(d[:m, :m], d[:m, :m].T)
        assert np.allclose(d[m, :m], from_home(triples) + extra)
        assert np.array_equal(d[:, m], d[m, :])


def test_triple_matrix_in_blocks_equals_one_block(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    triples = np.random.default_rng(0).random((23, 3, 2)) * 5000
    whole = triple_matrix(triples, np.zeros(23))
    monkeypatch.setattr("planner.fair._BLOCK_LEGS", 9 * 23 * 4)  # 4 rows a block
    blocks = triple_matrix(triples, np.zeros(23))
    assert isinstance(whole, np.ndarray)
    assert isinstance(blocks, np.ndarray)
    assert np.array_equal(blocks, whole)


def _problem(m: int, groups: int, seed: int) -> tuple[np.ndarray, list[list[int]]]:
    rng = np.random.default_rng(seed)
    triples = rng.random((m, 3, 2)) * 5000
    d = triple_matrix(triples, np.zeros(m))
    assert isinstance(d, np.ndarray)  # dense at this size
    order = rng.permutation(m).tolist()
    return d, [order[g::groups] for g in range(groups)]


def _max_cost(
    d: Distances, routes: list[list[int]] | tuple[tuple[int, ...], ...]
) -> float:
    home = len(d) - 1
    costs = [
        E.move_j_per_m * float(d[[home, *r], [*r, home]].sum()) + E.measure_j * len(r)
        for r in routes
        if r
    ]
    return max(costs, default=0.0)


@pytest.mark.parametrize(("m", "groups"), [(1, 3), (2, 2), (9, 3), (40, 4)])
def test_fair_routes_partition_the_targets_and_improve_the_start(
    m: int, groups: int
) -> None:
    d, start = _problem(m, groups, seed=m)
    found = fair_routes(d, E, start, np.random.default_rng(0), max_rounds=10)
    assert len(found.routes) == groups
    assert sorted(v for r in found.routes for v in r) == list(range(m))
    assert _max_cost(d, found.routes) <= _max_cost(d, start) + 1e-6


def test_fair_routes_are_reproducible_under_the_round_budget() -> None:
    d, start = _problem(40, 4, seed=1)
    a = fair_routes(d, E, start, np.random.default_rng(5), max_rounds=20)
    b = fair_routes(d, E, start, np.random.default_rng(5), max_rounds=20)
    assert a == b
    assert (a.rounds, a.stopped_by) == (20, "iterations")


def test_fair_routes_show_every_local_optimum_and_the_best_is_one_of_them() -> None:
    d, start = _problem(40, 4, seed=3)
    seen: list[tuple[tuple[int, ...], ...]] = []
    found = fair_routes(
        d, E, start, np.random.default_rng(5), max_rounds=20,
        on_local_optimum=lambda routes: seen.append(tuple(map(tuple, routes))),
    )  # fmt: skip
    assert len(seen) == found.rounds + 1  # the first descent, then every round
    assert found.routes in seen
    # watching changes nothing
    assert found == fair_routes(d, E, start, np.random.default_rng(5), max_rounds=20)


def test_fair_routes_stop_at_once_when_told() -> None:
    d, start = _problem(40, 4, seed=2)
    found = fair_routes(
        d, E, start, np.random.default_rng(0), max_rounds=50, stop=lambda r: True
    )
    assert (found.rounds, found.stopped_by) == (0, "stop")
    assert sorted(v for r in found.routes for v in r) == list(range(40))


def test_a_stop_during_the_allocation_keeps_a_valid_plan() -> None:
    """The search runs all its rounds; the stop fires only in the final allocation.

    The exact allocation is then skipped for the remaining groups (Alg. 3 + 4
    slots stay), the plan says it was cut, and it is still never worse than
    its TDCA start.
    """
    sc = paper_scenario(30, seed=4)
    params = PlanParams(n_uavs=9, iterations=3)
    cut = plan(sc, params, seed=4, stop=lambda rounds: rounds >= 3)
    full = plan(sc, params, seed=4)
    check_plan(cut)
    assert cut.search is not None
    assert full.search is not None
    assert cut.search.stopped_by == "stop"
    assert full.search.stopped_by == "iterations"
    assert not cut.search.allocation_optimal
    # the same three rounds (the full plan's finishing phase may move targets)
    assert cut.search.rounds == full.search.rounds == 3
    assert full.max_energy_j <= cut.max_energy_j + 1e-6
    assert cut.max_energy_j <= cut.search.start_max_energy_j + 1e-6
    assert cut.lower_bounds == full.lower_bounds


def test_large_subtrees_start_from_the_quick_tour_and_stay_valid() -> None:
    # 90 targets, one group: the subtree exceeds the Christofides limit
    sc = paper_scenario(90, seed=0)
    p = plan(sc, PlanParams(n_uavs=3, iterations=2), seed=0)
    check_plan(p)
    assert p.search is not None
    assert p.max_energy_j <= p.search.start_max_energy_j + 1e-6


# -- scale: distances on demand, neighbour lists, the granular search ----------


@given(st.integers(1, 25), st.integers(0, 10_000))
def test_distances_on_demand_equal_the_dense_matrix(m: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    triples = rng.random((m, 3, 2)) * 5000
    extra = rng.random(m) * 50
    for metric in ("transport", "bottleneck"):
        dense = triple_matrix(triples, extra, metric=metric)
        lazy = triple_matrix(triples, extra, metric=metric, dense_limit=0)
        assert isinstance(dense, np.ndarray)
        assert isinstance(lazy, TripleDistances)
        assert len(lazy) == m + 1
        assert np.allclose(lazy[:, :], dense, rtol=0, atol=1e-9)
        assert np.array_equal(lazy[:, :], lazy[:, :].T)  # exactly symmetric
        i = rng.integers(0, m + 1, size=(4, 3))
        j = rng.integers(0, m + 1, size=3)
        assert np.allclose(lazy[i, j], dense[i, j], rtol=0, atol=1e-9)
        k = int(rng.integers(0, m + 1))
        assert np.allclose(lazy[k], dense[k], rtol=0, atol=1e-9)
        assert np.allclose(lazy[:, k], dense[:, k], rtol=0, atol=1e-9)
        assert np.allclose(lazy[k, :m], dense[k, :m], rtol=0, atol=1e-9)


@given(st.integers(2, 30), st.integers(1, 50), st.integers(0, 10_000))
def test_distances_on_demand_in_blocks_equal_one_block(
    m: int, block: int, seed: int
) -> None:
    """A long route's sub-matrix is computed a block of pairs at a time (so
    its temporaries stay small): the same floats, bit for bit."""
    rng = np.random.default_rng(seed)
    lazy = TripleDistances(
        rng.random((m, 3, 2)) * 5000, np.zeros(m), metric="transport"
    )
    a = rng.integers(0, m, size=200)
    b = rng.integers(0, m, size=200)
    whole = lazy.pairs(a, b)
    saved = triples_module.PAIR_BLOCK
    try:
        triples_module.PAIR_BLOCK = block
        assert np.array_equal(lazy.pairs(a, b), whole)
    finally:
        triples_module.PAIR_BLOCK = saved


@given(st.integers(2, 40), st.integers(0, 10_000))
def test_both_kernels_of_the_distances_on_demand_give_the_same_floats(
    m: int, seed: int
) -> None:
    """Leg by leg (many pairs) or all nine legs at once (few): bit for bit
    the same distances, in both metrics."""
    rng = np.random.default_rng(seed)
    trip = rng.random((m, 3, 2)) * 5000
    a = rng.integers(0, m, size=300)
    b = rng.integers(0, m, size=300)
    saved = triples_module._ROWWISE_FROM
    for metric in ("transport", "bottleneck"):
        lazy = TripleDistances(trip, np.zeros(m), metric=metric)
        try:
            triples_module._ROWWISE_FROM = 0
            rowwise = lazy.pairs(a, b)
            triples_module._ROWWISE_FROM = 10**9
            at_once = lazy.pairs(a, b)
        finally:
            triples_module._ROWWISE_FROM = saved
        assert np.array_equal(rowwise, at_once)


@settings(max_examples=40)
@given(st.integers(12, 60), st.integers(1, 5), st.integers(0, 10_000))
def test_route_blocks_are_the_distances_among_the_routes_nodes(
    m: int, groups: int, seed: int
) -> None:
    """A search's routes change a few targets at a time (moves between
    routes, whole new routes): each block, assembled from the blocks kept
    before, is ``d``'s block of those nodes, bit for bit."""
    rng = np.random.default_rng(seed)
    d = TripleDistances(rng.random((m, 3, 2)) * 5000, rng.random(m), metric="transport")
    blocks = triples_module.RouteBlocks(d)
    blocks.keep_from = 2  # small routes: keep from small blocks too
    routes = [list(r) for r in np.array_split(rng.permutation(m), groups)]
    for _ in range(12):
        for r in routes:
            nodes = np.array([*r, m], dtype=np.int64)
            assert np.array_equal(
                blocks.block(nodes), d[nodes[:, None], nodes[None, :]]
            )
        a, b = rng.integers(0, groups, size=2)
        if routes[a] and rng.random() < 0.7:  # a move: a few targets change route
            for _ in range(int(rng.integers(1, 4))):
                if routes[a]:
                    x = routes[a].pop(int(rng.integers(0, len(routes[a]))))
                    routes[b].insert(int(rng.integers(0, len(routes[b]) + 1)), x)
        else:  # a ruin: the routes dealt again
            routes = [list(r) for r in np.array_split(rng.permutation(m), groups)]
    # every target reads the last sweep's block of its route: the others are gone
    assert len(blocks._blocks) <= groups


def test_distances_on_demand_refuse_an_unknown_metric() -> None:
    with pytest.raises(ValueError, match="metric"):
        TripleDistances(np.zeros((2, 3, 2)), np.zeros(2), metric="manhattan")


@pytest.mark.parametrize("lazy", [False, True])
def test_neighbour_lists_are_the_nearest_other_targets(lazy: bool) -> None:
    rng = np.random.default_rng(4)  # anchors within ~100 m of their target
    triples = rng.random((60, 1, 2)) * 5000 + rng.normal(0, 50, size=(60, 3, 2))
    dense = triple_matrix(triples, np.zeros(60))
    d = triple_matrix(triples, np.zeros(60), dense_limit=0 if lazy else None)
    near = neighbour_lists(d, 6)
    assert near.shape == (60, 6)
    block = np.array(dense[:60, :60])
    np.fill_diagonal(block, np.inf)
    for i in range(60):
        assert i not in near[i]
        assert len(set(near[i].tolist())) == 6
        got = block[i, near[i]]
        assert np.all(np.diff(got) >= -1e-9)  # nearest first
        # exact here; the KD-tree takes 3k candidates by centroid first,
        # which holds the nearest when anchors lie close to their target
        assert np.allclose(np.sort(got), np.sort(block[i])[:6])


def _granular_problem(
    m: int, groups: int, seed: int, lazy: bool
) -> tuple[Distances, list[list[int]]]:
    rng = np.random.default_rng(seed)
    triples = rng.random((m, 3, 2)) * 5000
    d = triple_matrix(triples, np.zeros(m), dense_limit=0 if lazy else None)
    order = rng.permutation(m).tolist()
    return d, [order[g::groups] for g in range(groups)]


@pytest.mark.parametrize("lazy", [False, True])
def test_the_granular_search_partitions_improves_and_reproduces(
    monkeypatch: pytest.MonkeyPatch, lazy: bool
) -> None:
    monkeypatch.setattr("planner.fair.GRANULAR_FROM", 10)
    d, start = _granular_problem(70, 5, seed=2, lazy=lazy)
    found = fair_routes(d, E, start, np.random.default_rng(3), max_rounds=6)
    assert sorted(v for r in found.routes for v in r) == list(range(70))
    assert _max_cost(d, found.routes) < _max_cost(d, start)
    assert (found.rounds, found.stopped_by) == (6, "iterations")
    again = fair_routes(d, E, start, np.random.default_rng(3), max_rounds=6)
    assert again == found


def test_the_granular_search_gives_the_same_routes_on_both_distances(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setattr("planner.fair.GRANULAR_FROM", 10)
    dense, start = _granular_problem(50, 4, seed=5, lazy=False)
    lazy, _ = _granular_problem(50, 4, seed=5, lazy=True)
    a = fair_routes(dense, E, start, np.random.default_rng(1), max_rounds=4)
    b = fair_routes(lazy, E, start, np.random.default_rng(1), max_rounds=4)
    assert _max_cost(dense, a.routes) == pytest.approx(_max_cost(dense, b.routes))


def test_granular_moves_keep_the_cached_route_data_exact(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """After a descent every cached position, neighbour and prefix is the truth."""
    d, start = _granular_problem(80, 6, seed=7, lazy=False)
    s = _Granular(d, E, start, neighbour_lists(d))
    s.local_search()
    fresh = _Granular(d, E, s.routes, s.near)
    fresh.index()
    for name in ("route_of", "pos", "prev", "next"):
        assert np.array_equal(getattr(s, name), getattr(fresh, name)), name
    assert np.allclose(s.pref, fresh.pref)
    assert np.allclose(s.total, fresh.total)
    assert s.costs == pytest.approx([s.cost(r) for r in s.routes])
    # a local optimum: no granular move is left
    assert all(s.best_move(a) is None for a in range(6))


def test_a_plan_above_the_dense_limit_is_valid(monkeypatch: pytest.MonkeyPatch) -> None:
    """The whole plan with on-demand distances and the granular search."""
    monkeypatch.setattr("planner.fair.DENSE_LIMIT", 20)
    monkeypatch.setattr("planner.fair.GRANULAR_FROM", 20)
    sc = paper_scenario(90, seed=1)
    p = plan(sc, PlanParams(n_uavs=12, iterations=3), seed=1)
    check_plan(p)
    assert p.search is not None
    assert p.max_energy_j <= p.search.start_max_energy_j + 1e-6


def test_changed_names_the_targets_whose_route_neighbours_moved() -> None:
    home = 99
    assert _changed([1, 2, 3, 4], [1, 2, 3, 4], home) == []
    # 3 and 4 swapped: 2, 3, 4 and home see new neighbours
    assert _changed([1, 2, 3, 4], [1, 2, 4, 3], home) == [1, 2, 3, 4]
    # 5 inserted after 1: 1, 5 and 2 change, the rest keep theirs
    assert _changed([1, 2, 3], [1, 5, 2, 3], home) == [0, 1, 2]
    # reversal keeps every neighbour set
    assert _changed([1, 2, 3], [3, 2, 1], home) == []


@pytest.mark.parametrize(
    ("limit_s", "iterations", "budget"),
    [(1.0, None, 200), (0.5, None, 200), (1.2, None, 300), (30.0, None, 6000),
     (30.0, 7, 7), (0.5, 0, 0)],
)  # fmt: skip
def test_the_default_round_budget_grows_with_the_time_limit(
    limit_s: float, iterations: int | None, budget: int
) -> None:
    params = PlanParams(time_limit_s=limit_s, iterations=iterations)
    assert params.round_budget == budget


def test_a_plan_given_a_longer_limit_runs_its_longer_budget() -> None:
    sc = paper_scenario(15, seed=0)
    p = plan(sc, PlanParams(n_uavs=6, time_limit_s=1.5), seed=0)
    assert p.search is not None
    assert (p.search.rounds, p.search.stopped_by) == (300, "iterations")
    check_plan(p)


def _both_directions_reference(triples: np.ndarray, metric: str) -> np.ndarray:
    """Every ordered pair on its own in plain floats, the smaller direction kept."""
    from planner.allocate import PERMUTATIONS

    m = len(triples)
    d = np.zeros((m, m))
    for i in range(m):
        for j in range(m):
            a, b = triples[i], triples[j]
            best = math.inf
            for p in PERMUTATIONS:
                dx = [float(a[k, 0] - b[p[k], 0]) for k in range(3)]
                dy = [float(a[k, 1] - b[p[k], 1]) for k in range(3)]
                ls = [math.sqrt(dx[k] * dx[k] + dy[k] * dy[k]) for k in range(3)]
                value = ls[0] + ls[1] + ls[2] if metric == "transport" else max(ls)
                best = min(best, value)
            d[i, j] = best / 3.0 if metric == "transport" else best
    return np.minimum(d, d.T)


@given(
    st.integers(1, 12),
    st.integers(0, 10_000),
    st.sampled_from([1.0, 7.0, 5000.0]),
    st.integers(1, 5),
)
def test_triple_matrix_is_the_smaller_direction_bit_for_bit(
    m: int, seed: int, scale: float, rows: int
) -> None:
    """Each pair is computed once, in both summation orders: the same floats
    as computing (i, j) and (j, i) apart and keeping the smaller, whatever
    the block of rows (small integer grids make exact ties)."""
    rng = np.random.default_rng(seed)
    triples = np.round(rng.random((m, 3, 2)) * scale)
    if scale == 5000.0:
        triples = rng.random((m, 3, 2)) * scale
    for metric in ("transport", "bottleneck"):
        ref = _both_directions_reference(triples, metric)
        saved = fair_module._BLOCK_LEGS
        try:
            fair_module._BLOCK_LEGS = 9 * m * rows
            d = triple_matrix(triples, np.zeros(m), metric=metric)
        finally:
            fair_module._BLOCK_LEGS = saved
        assert isinstance(d, np.ndarray)
        assert np.array_equal(d[:m, :m], ref)

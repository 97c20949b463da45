"""The ``fair`` search's pieces: the triple matrix, the search, its time budget."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from planner.fair import fair_routes, triple_matrix
from planner.scenario_gen import paper_scenario
from planner.solve import plan
from planner.triples import bottleneck, home_bottleneck, home_transport, transport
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
    assert np.array_equal(triple_matrix(triples, np.zeros(23)), whole)


def _problem(m: int, groups: int, seed: int) -> tuple[np.ndarray, list[list[int]]]:
    rng = np.random.default_rng(seed)
    triples = rng.random((m, 3, 2)) * 5000
    d = triple_matrix(triples, np.zeros(m))
    order = rng.permutation(m).tolist()
    return d, [order[g::groups] for g in range(groups)]


def _max_cost(
    d: np.ndarray, routes: list[list[int]] | tuple[tuple[int, ...], ...]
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
    assert [t.target_order for t in cut.tours] == [t.target_order for t in full.tours]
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

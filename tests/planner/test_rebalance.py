"""``fair``'s finishing phase (planner.rebalance) and its place in ``plan()``."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import planner.solve as solve
from planner.allocate import PERMUTATIONS, allocation_lengths_m
from planner.planfile import dump_plan
from planner.rebalance import Rebalanced, rebalance
from planner.scenario_gen import paper_scenario
from planner.solve import plan
from planner.types import EnergyModel, Plan, PlanParams, Scenario
from tests.planner.invariants import check_plan

E = EnergyModel()

Case = tuple[np.ndarray, list[list[int]], list[np.ndarray]]


def _cost(lengths: np.ndarray, n: int) -> float:
    return E.move_j_per_m * float(lengths.max()) + E.measure_j * n if n else 0.0


def _objective(
    by_group: np.ndarray, orders: list[list[int]], allocs: list[np.ndarray]
) -> tuple[float, float]:
    costs = [
        _cost(allocation_lengths_m(by_group[g][o], a), len(o))
        for g, (o, a) in enumerate(zip(orders, allocs, strict=True))
    ]
    return max(costs), sum(costs)


def _random_case(seed: int) -> Case:
    """Random groups, orders and slot allocations; each group sees its own anchors."""
    rng = np.random.default_rng(seed)
    m, groups = int(rng.integers(0, 15)), int(rng.integers(1, 5))
    centres = rng.uniform(-4000, 4000, (m, 2))
    base = centres[:, None, :] + rng.uniform(-100, 100, (m, 3, 2))
    by_group = base[None] + rng.uniform(-30, 30, (groups, 1, 3, 2))
    owner = rng.integers(0, groups, m)
    orders = [
        rng.permutation(np.flatnonzero(owner == g)).tolist() for g in range(groups)
    ]
    allocs = [PERMUTATIONS[rng.integers(0, 6, len(o))] for o in orders]
    return by_group, orders, allocs


cases = st.integers(0, 2**32 - 1).map(_random_case)


def _check_valid(found: Rebalanced, by_group: np.ndarray, m: int) -> None:
    assert sorted(i for o in found.orders for i in o) == list(range(m))
    for g, (order, alloc, lengths) in enumerate(
        zip(found.orders, found.allocs, found.lengths_m, strict=True)
    ):
        assert alloc.shape == (len(order), 3)
        assert all(sorted(row) == [0, 1, 2] for row in alloc.tolist())
        assert np.allclose(
            lengths, allocation_lengths_m(by_group[g][list(order)], alloc), atol=1e-6
        )


@settings(max_examples=60, deadline=None)
@given(cases)
def test_rebalance_is_valid_and_never_worse_than_its_input(case: Case) -> None:
    by_group, orders, allocs = case
    found = rebalance(by_group, orders, allocs, E, max_evaluations=200)
    _check_valid(found, by_group, sum(len(o) for o in orders))
    before = _objective(by_group, orders, allocs)
    after = _objective(by_group, [list(o) for o in found.orders], list(found.allocs))
    assert after[0] <= before[0] + 1e-6
    assert after[0] < before[0] - 1e-6 or after[1] <= before[1] + 1e-6
    if found.moves == 0:
        assert found.orders == tuple(tuple(o) for o in orders)


@pytest.mark.parametrize("seed", range(20))
def test_rebalance_ends_at_a_local_optimum(seed: int) -> None:
    """Small cases converge well inside the budget, and a second run moves nothing."""
    by_group, orders, allocs = _random_case(seed)
    found = rebalance(by_group, orders, allocs, E, max_evaluations=200)
    assert found.evaluations < 200
    again = rebalance(
        by_group,
        [list(o) for o in found.orders],
        list(found.allocs),
        E,
        max_evaluations=200,
    )
    assert again.moves == 0
    assert again.orders == found.orders


@settings(max_examples=20, deadline=None)
@given(cases)
def test_rebalance_is_deterministic_without_stop(case: Case) -> None:
    by_group, orders, allocs = case
    a = rebalance(by_group, orders, allocs, E, max_evaluations=200)
    b = rebalance(by_group, orders, allocs, E, max_evaluations=200)
    assert a.orders == b.orders
    assert all(np.array_equal(x, y) for x, y in zip(a.allocs, b.allocs, strict=True))
    assert (a.evaluations, a.moves, a.stopped) == (b.evaluations, b.moves, False)


def _bad_two_groups() -> Case:
    """Two targets on opposite sides of home in one group, the other group idle."""
    tri = np.array([[0.0, 0.0], [0.0, 50.0], [40.0, 25.0]])
    anchors = np.stack([tri + np.array([1000.0, 0.0]), tri - np.array([1000.0, 0.0])])
    by_group = np.stack([anchors, anchors])
    return by_group, [[0, 1], []], [PERMUTATIONS[[0, 0]], PERMUTATIONS[[]]]


def test_a_stop_that_fires_at_once_returns_the_input() -> None:
    by_group, orders, allocs = _bad_two_groups()
    calls: list[int] = []

    def stop() -> bool:
        calls.append(1)
        return True

    found = rebalance(by_group, orders, allocs, E, max_evaluations=200, stop=stop)
    assert (found.evaluations, found.moves, found.stopped) == (0, 0, True)
    assert found.orders == ((0, 1), ())
    assert np.array_equal(found.allocs[0], allocs[0])
    assert calls == [1]
    untouched = rebalance(by_group, orders, allocs, E, max_evaluations=0)
    assert (untouched.moves, untouched.stopped, untouched.orders) == (
        0,
        False,
        ((0, 1), ()),
    )


def test_stop_is_polled_before_every_neighbourhood() -> None:
    by_group, orders, allocs = _bad_two_groups()
    calls: list[int] = []

    def stop() -> bool:
        calls.append(1)
        return len(calls) >= 2

    found = rebalance(by_group, orders, allocs, E, max_evaluations=200, stop=stop)
    assert found.stopped
    assert found.evaluations == 1
    _check_valid(found, by_group, 2)


def test_relocating_a_target_halves_a_two_way_route() -> None:
    """home -> 1 km east -> 1 km west -> home is about 4 km; split, each is 2 km."""
    by_group, orders, allocs = _bad_two_groups()
    before = _objective(by_group, orders, allocs)
    found = rebalance(by_group, orders, allocs, E, max_evaluations=200)
    assert sorted(found.orders) == [(0,), (1,)]
    after = _objective(by_group, [list(o) for o in found.orders], list(found.allocs))
    assert after[0] < before[0] - E.move_j_per_m * 1900.0
    # each target alone: the farthest anchor there and back, one measurement
    far = max(np.linalg.norm(by_group[0][i], axis=1).max() for i in range(2))
    assert after[0] == pytest.approx(2.0 * E.move_j_per_m * far + E.measure_j)


def test_a_crossed_allocation_is_repaired_to_the_optimum() -> None:
    """Two targets in one group: the worst slot allocation becomes the best one.

    The UAVs are interchangeable, so re-choosing the last target's bijection
    (one row move) reaches every allocation class; the phase must find the
    brute-force optimum over all 36 of them.
    """
    rng = np.random.default_rng(7)
    anchors = np.array([[1000.0, 0.0], [2500.0, 800.0]])[:, None] + rng.uniform(
        -100, 100, (2, 3, 2)
    )
    every = [PERMUTATIONS[list(p)] for p in itertools.product(range(6), repeat=2)]
    value = [float(allocation_lengths_m(anchors, a).max()) for a in every]
    worst, best = every[int(np.argmax(value))], min(value)
    assert max(value) > best + 10.0  # the instance is not degenerate
    found = rebalance(anchors[None], [[0, 1]], [worst], E, max_evaluations=200)
    assert found.moves >= 1
    assert float(found.lengths_m[0].max()) == pytest.approx(best, abs=1e-6)


# -- in plan() ---------------------------------------------------------------


def _without_phase(
    monkeypatch: pytest.MonkeyPatch, sc: Scenario, params: PlanParams, seed: int
) -> Plan:
    with monkeypatch.context() as patch:
        patch.setattr(solve, "_REBALANCE_EVALUATIONS", 0)
        return plan(sc, params, seed=seed)


@pytest.mark.parametrize("given_anchors", [True, False])
def test_plan_fair_gains_from_the_phase_and_stays_valid(
    monkeypatch: pytest.MonkeyPatch, given_anchors: bool
) -> None:
    # seed 1: the phase lowers the maximum by about 0.3 kJ (given anchors)
    # and 0.2 kJ (circle anchors, which keep their group's orientation)
    sc = paper_scenario(40, seed=1, with_anchors=given_anchors)
    params = PlanParams(n_uavs=9, iterations=10)
    with_phase = plan(sc, params, seed=1)
    without = _without_phase(monkeypatch, sc, params, 1)
    check_plan(with_phase)
    assert with_phase.max_energy_j < without.max_energy_j - 100.0
    assert with_phase.search is not None
    assert with_phase.search.stopped_by == "iterations"
    assert dump_plan(plan(sc, params, seed=1)) == dump_plan(with_phase)


def test_a_stop_inside_the_phase_keeps_a_valid_plan_no_worse(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The stop fires on the phase's third poll (after the 3 groups' exact runs)."""
    sc = paper_scenario(40, seed=1)
    params = PlanParams(n_uavs=9, iterations=3)
    polls: list[int] = []

    def stop(rounds: int) -> bool:
        if rounds < 3:
            return False
        polls.append(rounds)
        return len(polls) > 3 + 2

    cut = plan(sc, params, seed=1, stop=stop)
    full = plan(sc, params, seed=1)
    without = _without_phase(monkeypatch, sc, params, 1)
    check_plan(cut)
    assert cut.search is not None
    assert cut.search.stopped_by == "stop"
    assert len(polls) == 6
    assert full.max_energy_j <= cut.max_energy_j + 1e-6
    assert cut.max_energy_j <= without.max_energy_j + 1e-6

"""``fair``'s penalised search (a cap below the best maximum) and its annealing cycles."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner import fair
from planner.fair import (
    _OVER_WEIGHT,
    FairResult,
    _Search,
    fair_routes,
    triple_matrix,
)
from planner.types import EnergyModel

E = EnergyModel()


def _problem(m: int, groups: int, seed: int) -> tuple[np.ndarray, list[list[int]]]:
    rng = np.random.default_rng(seed)
    triples = rng.random((m, 3, 2)) * 5000
    d = triple_matrix(triples, rng.random(m) * 30)
    assert isinstance(d, np.ndarray)  # dense at this size
    order = rng.permutation(m).tolist()
    return d, [order[g::groups] for g in range(groups)]


def _true_costs(d: np.ndarray, routes: list[list[int]]) -> list[float]:
    home = len(d) - 1
    return [
        E.move_j_per_m * float(d[[home, *r], [*r, home]].sum()) + E.measure_j * len(r)
        if r
        else 0.0
        for r in routes
    ]


def _penalised(costs: list[float], cap: float) -> float:
    return sum(c + _OVER_WEIGHT * max(0.0, c - cap) for c in costs)


@settings(max_examples=25, deadline=None)
@given(
    st.integers(2, 40),
    st.integers(2, 5),
    st.integers(0, 10_000),
    st.floats(0.7, 1.05),
)
def test_the_penalised_descent_keeps_a_partition_and_exact_costs_and_never_rises(
    m: int, groups: int, seed: int, cap_share: float
) -> None:
    d, start = _problem(m, groups, seed)
    s = _Search(d, E, start)
    s.local_search()
    s.cap = max(s.costs) * cap_share
    s.ruin_recreate(np.random.default_rng(seed), max(2, m // 3))
    assert sorted(v for r in s.routes for v in r) == list(range(m))
    assert s.costs == pytest.approx(_true_costs(d, s.routes))
    after_ruin = s.penalised()
    assert s.local_search()
    assert sorted(v for r in s.routes for v in r) == list(range(m))
    assert s.costs == pytest.approx(_true_costs(d, s.routes))
    assert s.penalised() == pytest.approx(_penalised(s.costs, s.cap))
    assert s.penalised() <= after_ruin + 1e-6  # every applied move lowers it


@settings(max_examples=15, deadline=None)
@given(st.integers(2, 40), st.integers(2, 5), st.integers(0, 10_000))
def test_the_search_is_never_worse_than_its_start_and_partitions(
    m: int, groups: int, seed: int
) -> None:
    d, start = _problem(m, groups, seed)
    found = fair_routes(d, E, start, np.random.default_rng(seed), max_rounds=5)
    routes = [list(r) for r in found.routes]
    assert sorted(v for r in routes for v in r) == list(range(m))
    assert max(_true_costs(d, routes)) <= max(_true_costs(d, start)) + 1e-6


def test_without_a_cap_the_objective_is_the_plain_sum() -> None:
    d, start = _problem(30, 3, seed=4)
    s = _Search(d, E, start)
    assert s.cap is None
    assert s.penalised() == pytest.approx(sum(s.costs))
    s.cap = 0.5 * max(s.costs)
    over = sum(max(0.0, c - s.cap) for c in s.costs)
    assert s.penalised() == pytest.approx(sum(s.costs) + _OVER_WEIGHT * over)


def test_until_stop_runs_past_the_round_budget_in_cycles_and_reproduces() -> None:
    d, start = _problem(40, 4, seed=1)

    def run(until_stop: bool) -> FairResult:
        return fair_routes(
            d,
            E,
            start,
            np.random.default_rng(5),
            max_rounds=10,
            stop=lambda rounds: rounds >= 25,
            until_stop=until_stop,
        )

    budget, longer = run(False), run(True)
    assert (budget.rounds, budget.stopped_by) == (10, "iterations")
    assert (longer.rounds, longer.stopped_by) == (25, "stop")
    assert longer == run(True)  # the stop criterion decides, nothing else
    # the first cycle is the budgeted search; more cycles start from its best
    assert (
        max(_true_costs(d, [list(r) for r in longer.routes]))
        <= max(_true_costs(d, [list(r) for r in budget.routes])) + 1e-6
    )


def test_a_budget_longer_than_a_cycle_runs_cycles_from_the_best(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """With cycles of 10 rounds, a 30-round budget starts as the 10-round
    search (the same local optima), then each cycle anneals again from the
    best: never worse than one cycle, and not one 30-round schedule."""
    d, start = _problem(40, 4, seed=3)

    def run(rounds: int) -> tuple[FairResult, list[list[list[int]]]]:
        seen: list[list[list[int]]] = []
        found = fair_routes(
            d,
            E,
            start,
            np.random.default_rng(2),
            max_rounds=rounds,
            on_local_optimum=lambda routes: seen.append([list(r) for r in routes]),
        )
        return found, seen

    monkeypatch.setattr(fair, "CYCLE_ROUNDS", 1000)
    _, one_seen = run(30)
    monkeypatch.setattr(fair, "CYCLE_ROUNDS", 10)
    first, first_seen = run(10)
    cycles, cycles_seen = run(30)
    assert (cycles.rounds, cycles.stopped_by) == (30, "iterations")
    assert cycles_seen[: len(first_seen)] == first_seen
    assert cycles_seen != one_seen  # the schedule restarts
    assert cycles == run(30)[0]
    best = max(_true_costs(d, [list(r) for r in cycles.routes]))
    assert best <= max(_true_costs(d, [list(r) for r in first.routes])) + 1e-6


def test_until_stop_without_a_stop_criterion_keeps_the_round_budget() -> None:
    d, start = _problem(40, 4, seed=2)
    found = fair_routes(
        d, E, start, np.random.default_rng(0), max_rounds=7, until_stop=True
    )
    assert (found.rounds, found.stopped_by) == (7, "iterations")


@settings(max_examples=10, deadline=None)
@given(st.integers(2, 40), st.integers(2, 5), st.integers(0, 10_000))
def test_the_penalised_rounds_partition_improve_and_reproduce(
    m: int, groups: int, seed: int
) -> None:
    d, start = _problem(m, groups, seed)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr("planner.fair.PENALISED_FROM", 2)
        found = fair_routes(d, E, start, np.random.default_rng(seed), max_rounds=6)
        again = fair_routes(d, E, start, np.random.default_rng(seed), max_rounds=6)
    routes = [list(r) for r in found.routes]
    assert sorted(v for r in routes for v in r) == list(range(m))
    assert max(_true_costs(d, routes)) <= max(_true_costs(d, start)) + 1e-6
    assert again == found
    assert (found.rounds, found.stopped_by) == (6, "iterations")

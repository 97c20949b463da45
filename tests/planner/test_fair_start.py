"""``fair``'s start: from ``planner.solve._SWEEP_FROM`` targets the better of
TDCA and the sweep on the search's objective; the objective itself."""

from __future__ import annotations

import itertools
from typing import Any

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import planner.solve as solve
from planner.fair import route_objective, triple_matrix
from planner.scenario_gen import paper_scenario
from planner.solve import plan
from planner.stop import time_limit_stop
from planner.types import EnergyModel, PlanParams
from tests.planner.invariants import check_plan

E = EnergyModel()


@given(st.integers(1, 20), st.integers(1, 4), st.integers(0, 10_000))
def test_route_objective_is_the_max_and_sum_of_lemma_1_costs(
    m: int, groups: int, seed: int
) -> None:
    rng = np.random.default_rng(seed)
    triples = rng.random((m, 3, 2)) * 5000
    extra = rng.random(m) * 50
    order = rng.permutation(m).tolist()
    cuts = sorted(rng.integers(0, m + 1, size=groups - 1).tolist())
    routes = [order[a:b] for a, b in zip([0, *cuts], [*cuts, m], strict=True)]
    dense = triple_matrix(triples, extra)
    costs = []
    for r in routes:
        path = [m, *r, m]
        length = sum(dense[a, b] for a, b in itertools.pairwise(path))
        costs.append(E.move_j_per_m * length + E.measure_j * len(r) if r else 0.0)
    want = (max(costs), sum(costs))
    lazy = triple_matrix(triples, extra, dense_limit=0)
    for d in (dense, lazy):
        got = route_objective(d, E, routes)
        assert got == pytest.approx(want, rel=1e-12, abs=1e-9)


def _kinds(monkeypatch: pytest.MonkeyPatch) -> list[tuple[str, tuple[float, float]]]:
    """Record each start kind the comparison saw, with its objective."""
    seen: list[tuple[str, tuple[float, float]]] = []
    real_sweep, real_objective = solve._sweep_tours, route_objective

    def sweep(*args: Any) -> Any:
        tours = real_sweep(*args)
        seen.append(("sweep", (0.0, 0.0)))
        return tours

    def objective(d: Any, energy: Any, routes: Any) -> tuple[float, float]:
        value = real_objective(d, energy, routes)
        seen.append(("objective", value))
        return value

    monkeypatch.setattr(solve, "_sweep_tours", sweep)
    monkeypatch.setattr(solve, "route_objective", objective)
    return seen


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_from_the_threshold_the_search_starts_from_the_better_start(
    monkeypatch: pytest.MonkeyPatch, seed: int
) -> None:
    """The sweep is planned and compared; the start the search takes is the
    one of lower (max, sum); the plan is valid and never worse than it."""
    monkeypatch.setattr(solve, "_SWEEP_FROM", 10)
    seen = _kinds(monkeypatch)
    sc = paper_scenario(60, seed=seed)
    p = plan(sc, PlanParams(n_uavs=12, iterations=5), seed=seed)
    assert [k for k, _ in seen] == ["sweep", "objective", "objective"]
    sweep_obj, tdca_obj = seen[1][1], seen[2][1]
    assert p.search is not None
    assert p.search.start == ("sweep" if sweep_obj < tdca_obj else "tdca")
    assert p.max_energy_j <= p.search.start_max_energy_j + 1e-6
    check_plan(p)


def test_below_the_threshold_the_start_is_tdca(monkeypatch: pytest.MonkeyPatch) -> None:
    seen = _kinds(monkeypatch)
    p = plan(paper_scenario(60, seed=0), PlanParams(n_uavs=12, iterations=5), seed=0)
    assert seen == []
    assert p.search is not None
    assert p.search.start == "tdca"
    tdca = plan(paper_scenario(60, seed=0), PlanParams(n_uavs=12, method="tdca"))
    assert p.search.start_max_energy_j == pytest.approx(tdca.max_energy_j)


def test_at_scale_the_sweep_start_is_taken_where_it_is_better() -> None:
    """1 000 targets / 10 groups, seed 0: the sweep's objective is lower
    than TDCA's (as on every seed measured), so the search starts there."""
    p = plan(paper_scenario(1000, seed=0), PlanParams(n_uavs=30, iterations=0), seed=0)
    assert p.search is not None
    assert p.search.start == "sweep"
    check_plan(p)


@pytest.mark.parametrize(("limit_s", "tdca_tried"), [(0.2, False), (10.0, True)])
def test_short_of_time_at_scale_the_sweep_starts_alone(
    monkeypatch: pytest.MonkeyPatch, limit_s: float, tdca_tried: bool
) -> None:
    """From the threshold, TDCA is tried only when the time left covers
    ``_TDCA_START_S_PER_TARGET`` per target (0.3 s for 60 targets here)."""
    monkeypatch.setattr(solve, "_SWEEP_FROM", 10)
    tried: list[int] = []
    real_start = solve._fair_start

    def start(*args: Any) -> Any:
        tried.append(1)
        return real_start(*args)

    monkeypatch.setattr(solve, "_fair_start", start)
    params = PlanParams(n_uavs=12, time_limit_s=limit_s, iterations=5)
    frozen = 0.0  # a clock that never moves: the time left stays the limit's
    p = plan(
        paper_scenario(60, seed=1),
        params,
        seed=1,
        stop=time_limit_stop(params, lambda: frozen),
    )
    assert bool(tried) is tdca_tried
    assert p.search is not None
    if not tdca_tried:
        assert p.search.start == "sweep"
    check_plan(p)

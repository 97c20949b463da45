"""The paper's baselines (AGA, ACO; -MinMax and -Rand) produce valid, seeded plans."""

from __future__ import annotations

import functools
import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.aco import ACOParams, aco
from planner.aga import AGAParams, aga, group_costs_j, tours_from_chromosome
from planner.errors import InvalidScenarioError
from planner.planfile import dump_plan
from planner.routing import ROUTING
from planner.scenario_gen import paper_scenario
from planner.solve import plan
from planner.types import (
    METHODS,
    EnergyModel,
    GeoPoint,
    Plan,
    PlanParams,
)
from tests.planner.invariants import check_plan, scenario_from_xy

BASELINES = ("aga", "aga-rand", "aco", "aco-rand")
HOME = GeoPoint(lat_deg=47.397742, lon_deg=8.545594, alt_m=488.0)
E = EnergyModel()


@functools.cache
def _paper_plan(method: str, n_targets: int, n_uavs: int, seed: int) -> Plan:
    sc = paper_scenario(n_targets, seed=n_targets)
    return plan(sc, PlanParams(n_uavs=n_uavs, method=method), seed=seed)  # type: ignore[arg-type]


def test_baselines_are_registered_methods() -> None:
    for method in BASELINES:
        assert method in METHODS
    assert {"aga", "aco"} <= set(ROUTING)


@pytest.mark.parametrize("method", BASELINES)
@pytest.mark.parametrize(("n_targets", "n_uavs"), [(20, 12), (9, 6), (2, 12), (1, 3)])
def test_baseline_plans_are_valid(method: str, n_targets: int, n_uavs: int) -> None:
    check_plan(_paper_plan(method, n_targets, n_uavs, 3))


@pytest.mark.parametrize("method", BASELINES)
def test_baseline_plans_with_planner_placed_and_degenerate_anchors(method: str) -> None:
    xy = np.array(
        [[1000.0, 0.0], [1000.0, 0.0], [2000.0, 0.0], [3000.0, 0.0], [500.0, 500.0]]
    )
    mode = "random" if method.endswith("-rand") else "circle"
    params = PlanParams(n_uavs=6, method=method, anchor_mode=mode)  # type: ignore[arg-type]
    check_plan(plan(scenario_from_xy(xy), params, seed=1))


@pytest.mark.parametrize("method", BASELINES)
def test_same_seed_same_plan(method: str) -> None:
    sc = paper_scenario(20, seed=20)
    params = PlanParams(n_uavs=12, method=method)  # type: ignore[arg-type]
    assert dump_plan(plan(sc, params, seed=3)) == dump_plan(
        _paper_plan(method, 20, 12, 3)
    )


def test_minmax_and_rand_share_the_routes() -> None:
    for routing in ("aga", "aco"):
        a = _paper_plan(routing, 20, 12, 3)
        b = _paper_plan(f"{routing}-rand", 20, 12, 3)
        assert a.tours == b.tours


@settings(max_examples=25, deadline=None)
@given(
    st.integers(0, 30),
    st.integers(1, 6),
    st.integers(0, 2**16),
)
def test_aga_fitness_is_the_max_group_cost_of_its_tours(
    m: int, groups: int, seed: int
) -> None:
    xy = np.random.default_rng(seed).random((m, 2)) * 5000
    prm = AGAParams(population_size=16, max_generations=30, min_generations=0)
    found = aga(xy, groups, E, np.random.default_rng(seed), prm)
    assert sorted(found.route.tolist()) == list(range(m))
    tours = tours_from_chromosome(found.route, found.breaks, groups)
    assert len(tours) == groups
    assert sorted(i for t in tours for i in t.target_order) == list(range(m))
    costs = []
    for t in tours:
        pts = [(0.0, 0.0), *(tuple(xy[i]) for i in t.target_order), (0.0, 0.0)]
        length = (
            sum(math.dist(u, v) for u, v in itertools.pairwise(pts))
            if t.target_order
            else 0.0
        )
        costs.append(E.move_j_per_m * length + E.measure_j * len(t.target_order))
    assert found.fitness_j == pytest.approx(max(costs), rel=1e-9, abs=1e-6)
    if m:
        d = np.linalg.norm(xy[:, None] - xy[None], axis=-1)
        direct = group_costs_j(
            found.route[None], found.breaks[None], d, np.linalg.norm(xy, axis=1), E
        )
        assert float(direct.max()) == pytest.approx(found.fitness_j)


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 30), st.integers(1, 6), st.integers(0, 2**16))
def test_aco_routes_partition_the_cities(m: int, groups: int, seed: int) -> None:
    xy = np.random.default_rng(seed).random((m, 2)) * 5000
    found = aco(
        xy, groups, E, np.random.default_rng(seed), ACOParams(n_ants=4, n_iterations=5)
    )
    assert len(found.routes) == groups
    assert sorted(i for r in found.routes for i in r) == list(range(m))


def test_searches_improve_on_their_start_and_are_seeded() -> None:
    xy = np.random.default_rng(0).random((40, 2)) * 5000
    short = aga(xy, 4, E, np.random.default_rng(1), AGAParams(max_generations=0))
    long = aga(xy, 4, E, np.random.default_rng(1), AGAParams(max_generations=500))
    assert long.fitness_j <= short.fitness_j
    assert long.history_j == tuple(sorted(long.history_j, reverse=True))
    again = aga(xy, 4, E, np.random.default_rng(1), AGAParams(max_generations=500))
    assert np.array_equal(again.route, long.route)
    assert again.fitness_j == long.fitness_j
    a1 = aco(xy, 4, E, np.random.default_rng(2), ACOParams(n_iterations=20))
    a2 = aco(xy, 4, E, np.random.default_rng(2), ACOParams(n_iterations=20))
    assert a1 == a2


def test_aga_stops_on_the_spread_threshold() -> None:
    xy = np.random.default_rng(0).random((12, 2)) * 5000
    loose = AGAParams(spread_threshold_m=1e9, min_generations=5, max_generations=1000)
    found = aga(xy, 3, E, np.random.default_rng(0), loose)
    assert found.stopped_by == "spread"
    assert found.generations == 5


@pytest.mark.parametrize(
    "bad",
    [
        {"population_size": 12},
        {"max_generations": -1},
        {"spread_threshold_m": float("nan")},
    ],
)
def test_aga_params_validate(bad: dict[str, float]) -> None:
    with pytest.raises(InvalidScenarioError):
        AGAParams(**bad)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    "bad", [{"n_ants": 0}, {"evaporation": 0.0}, {"tau_ratio": 1.0}, {"beta": -1.0}]
)
def test_aco_params_validate(bad: dict[str, float]) -> None:
    with pytest.raises(InvalidScenarioError):
        ACOParams(**bad)  # type: ignore[arg-type]

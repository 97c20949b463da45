"""Properties of every plan (Hypothesis over random scenarios) and plan() details."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.errors import InfeasiblePlanError, InvalidScenarioError
from planner.geo import LocalFrame
from planner.planfile import dump_plan
from planner.scenario_gen import paper_scenario
from planner.solve import (
    check_geometry,
    check_reachable,
    over_budget,
    plan,
    smallest_feasible_groups,
)
from planner.types import EnergyModel, GeoPoint, PlanParams, Scenario
from tests.planner.invariants import check_plan, scenario_from_xy


@st.composite
def scenarios(draw: st.DrawFn) -> tuple[Scenario, PlanParams, int]:
    m = draw(st.integers(1, 24))
    layout = draw(st.sampled_from(["uniform", "collinear", "duplicates", "far"]))
    seed = draw(st.integers(0, 2**16))
    rng = np.random.default_rng(seed)
    if layout == "collinear":
        t = rng.random(m) * 6000
        xy = np.column_stack([t, 0.5 * t - 1000])
    elif layout == "duplicates":
        base = rng.random((max(1, m // 3), 2)) * 4000 - 2000
        xy = base[rng.integers(0, len(base), size=m)]
    elif layout == "far":
        xy = rng.random((m, 2)) * 2000 + 6000
    else:
        xy = rng.random((m, 2)) * 8000 - 4000
    mode = draw(st.sampled_from(["circle", "random", "given"]))
    anchors = None
    if mode == "given":
        r = 100 * np.sqrt(rng.random((m, 3)))
        a = rng.random((m, 3)) * 2 * np.pi
        anchors = xy[:, None, :] + np.stack([r * np.cos(a), r * np.sin(a)], axis=-1)
    params = PlanParams(
        n_uavs=3 * draw(st.integers(1, 6)),
        method=draw(st.sampled_from(["fair", "tdca", "tdca-rand"])),
        iterations=draw(st.integers(0, 4)),
        anchor_mode="random" if mode == "random" else "circle",
        anchor_radius_m=draw(st.sampled_from([50.0, 100.0])),
    )
    return scenario_from_xy(xy, anchors), params, seed


@given(scenarios())
def test_every_plan_satisfies_the_invariants(
    case: tuple[Scenario, PlanParams, int],
) -> None:
    scenario, params, seed = case
    check_plan(plan(scenario, params, seed=seed))


# Each example plans twice: 20 random scenarios are plenty for these two.
@settings(max_examples=20)
@given(scenarios())
def test_same_seed_same_plan_json(case: tuple[Scenario, PlanParams, int]) -> None:
    scenario, params, seed = case
    assert dump_plan(plan(scenario, params, seed=seed)) == dump_plan(
        plan(scenario, params, seed=seed)
    )


def test_area_plan_passes_the_invariants(area: Scenario) -> None:
    check_plan(plan(area, PlanParams(n_uavs=12), seed=0))


@settings(max_examples=20)
@given(scenarios())
def test_fair_is_never_worse_than_its_tdca_start(
    case: tuple[Scenario, PlanParams, int],
) -> None:
    scenario, params, seed = case
    fair = plan(scenario, dataclasses.replace(params, method="fair"), seed=seed)
    tdca = plan(scenario, dataclasses.replace(params, method="tdca"), seed=seed)
    assert fair.search is not None
    assert fair.max_energy_j <= tdca.max_energy_j + 1e-6
    assert fair.search.start_max_energy_j == pytest.approx(tdca.max_energy_j)


def test_fair_stop_criterion_is_honoured_and_recorded(area: Scenario) -> None:
    calls: list[int] = []

    def stop(rounds: int) -> bool:
        calls.append(rounds)
        return rounds >= 3

    p = plan(area, PlanParams(n_uavs=12, iterations=50), seed=0, stop=stop)
    assert p.search is not None
    assert p.search.rounds == 3
    assert p.search.stopped_by == "stop"
    # asked between rounds and during local search, with the rounds done so far
    assert sorted(set(calls)) == [0, 1, 2, 3]
    full = plan(area, PlanParams(n_uavs=12, iterations=5), seed=0)
    assert full.search is not None
    assert (full.search.rounds, full.search.stopped_by) == (5, "iterations")


def test_fair_beats_tdca_clearly_on_paper_scenarios() -> None:
    """Regression guard for the fair method on 3 fixed paper-style scenarios."""
    for seed in range(3):
        sc = paper_scenario(60, seed=seed)
        fair = plan(sc, PlanParams(n_uavs=12, iterations=10), seed=seed)
        tdca = plan(sc, PlanParams(n_uavs=12, method="tdca"), seed=seed)
        assert fair.max_energy_j < 0.9 * tdca.max_energy_j


def test_fewer_targets_than_groups_leave_groups_idle() -> None:
    sc = scenario_from_xy(np.array([[1000.0, 0.0], [0.0, 1500.0]]))
    p = plan(sc, PlanParams(n_uavs=12), seed=0)
    check_plan(p)
    idle = [g for g in p.tours if not g.target_order]
    assert len(idle) == 2
    for r in p.routes:
        if r.group in {g.group for g in idle}:
            assert r.visits == ()
            assert r.energy_j == 0.0


def test_random_anchor_mode_depends_on_seed_and_stays_in_disk() -> None:
    sc = scenario_from_xy(np.array([[1000.0, 0.0], [0.0, 1500.0], [800.0, 900.0]]))
    params = PlanParams(n_uavs=3, anchor_mode="random", anchor_radius_m=100.0)
    a, b = plan(sc, params, seed=1), plan(sc, params, seed=2)
    assert not np.allclose(a.anchors_enu, b.anchors_enu)
    d = np.linalg.norm(a.anchors_enu[:, :, :2] - a.targets_enu[:, None, :2], axis=2)
    assert (d <= 100.0 + 1e-6).all()


def test_circle_anchors_are_equilateral_at_the_radius(small: Scenario) -> None:
    p = plan(small, PlanParams(n_uavs=6, anchor_radius_m=80.0), seed=0)
    d = np.linalg.norm(p.anchors_enu[:, :, :2] - p.targets_enu[:, None, :2], axis=2)
    assert np.allclose(d, 80.0)
    sides = np.linalg.norm(
        p.anchors_enu[:, [0, 1, 2], :2] - p.anchors_enu[:, [1, 2, 0], :2], axis=2
    )
    assert np.allclose(sides, 80.0 * np.sqrt(3.0))


def test_given_anchors_are_used_as_given(with_anchors: Scenario) -> None:
    p = plan(with_anchors, PlanParams(n_uavs=12), seed=0)
    frame = LocalFrame(with_anchors.home)
    for i, t in enumerate(with_anchors.targets):
        for k, a in enumerate(t.anchors):
            enu = frame.point_to_enu(
                GeoPoint(
                    lat_deg=a.lat_deg, lon_deg=a.lon_deg, alt_m=with_anchors.home.alt_m
                )
            )
            assert np.allclose(p.anchors_enu[i, k, :2], enu[:2], atol=1e-6)


def test_minmax_beats_random_allocation_on_average() -> None:
    """The acceptance comparison, on 10 fixed paper-style scenarios."""
    ratios = []
    for seed in range(10):
        sc = paper_scenario(60, seed=seed)
        mm = plan(sc, PlanParams(n_uavs=12, method="tdca"), seed=seed)
        rnd = plan(sc, PlanParams(n_uavs=12, method="tdca-rand"), seed=seed)
        assert [g.target_order for g in mm.tours] == [g.target_order for g in rnd.tours]
        ratios.append(mm.max_energy_j / rnd.max_energy_j)
    assert float(np.mean(ratios)) < 1.0


def test_infeasible_plan_reports_vehicles_and_a_group_count_that_fits() -> None:
    sc = paper_scenario(40, seed=3)
    tight = PlanParams(n_uavs=3, energy=EnergyModel(budget_j=200_000.0))
    p = plan(sc, tight, seed=0)
    over = over_budget(p)
    assert over
    assert all(o.energy_j > 200_000.0 for o in over)
    fits = smallest_feasible_groups(sc, tight, seed=0)
    assert fits is not None
    assert fits > 1
    bigger = plan(sc, dataclasses.replace(tight, n_uavs=3 * fits), seed=0)
    assert not over_budget(bigger)
    smaller = plan(sc, dataclasses.replace(tight, n_uavs=3 * (fits - 1)), seed=0)
    assert over_budget(smaller)


def test_unreachable_target_is_an_infeasible_mission_with_what_fits() -> None:
    """Issue 16 point 15: not bad input but the infeasible case (exit 1)."""
    sc = scenario_from_xy(np.array([[1000.0, 0.0], [0.0, 20_000.0]]))
    with pytest.raises(InfeasiblePlanError) as info:
        check_reachable(sc, PlanParams(n_uavs=3), source="f.csv")
    err = info.value
    assert (err.over_budget, err.groups_that_fit) == ((), None)
    assert [u.target for u in err.unreachable] == ["T1"]
    reach = (300_000.0 - 308.71) / (2 * 13.19)
    assert err.unreachable[0].reach_m == pytest.approx(reach)
    assert err.unreachable[0].distance_m == pytest.approx(19_900.0, abs=1.0)
    text = str(err)
    assert text.startswith("f.csv: target T1 is 19.9 km from home: ")
    assert "target T1 is 19.9 km from home" in text
    assert f"enough for {reach / 1000:.1f} km" in text
    assert "1 of 2 targets is within reach" in text
    assert "--allow-infeasible" in text


def test_every_unreachable_target_is_named() -> None:
    sc = scenario_from_xy(np.array([[1000.0, 0.0], [0.0, 20_000.0], [15_000.0, 0]]))
    with pytest.raises(InfeasiblePlanError, match="2 targets are beyond") as info:
        check_reachable(sc, PlanParams(n_uavs=3))
    assert [u.target for u in info.value.unreachable] == ["T1", "T2"]


# -- geometry checks before planning (issue 16 point 14) ------------------------

TARGET_XY = np.array([[600.0, 400.0]])


def _given(offsets_xy: list[list[float]], *, at: np.ndarray = TARGET_XY) -> Scenario:
    """One target at ``at`` (ENU m) with anchors at these offsets from it."""
    return scenario_from_xy(at, anchors=(at + np.array(offsets_xy))[None])


@pytest.mark.parametrize(
    ("offsets", "what"),
    [
        ([[0, 0], [0, 0], [0, 0]], "are all at one point on the target itself"),
        ([[50, 50], [50, 50], [50, 50]], "are all at one point:"),
        ([[-80, 0], [0, 0], [80, 0]], "are on one line"),
        ([[-80, 10], [80, -10], [160, -20]], "are on one line"),
        ([[0, 60], [0, 60], [-50, -30]], "include two at one point"),
    ],
)
def test_degenerate_anchors_are_bad_input(
    offsets: list[list[float]], what: str
) -> None:
    with pytest.raises(InvalidScenarioError, match="degenerate-geometry") as info:
        check_geometry(_given(offsets), PlanParams(n_uavs=3))
    assert what in str(info.value)
    assert "target T0" in str(info.value)


def test_spread_anchors_and_one_above_the_target_pass() -> None:
    params = PlanParams(n_uavs=3)
    check_geometry(_given([[0, 80], [70, -40], [-70, -40]]), params)
    check_geometry(_given([[0, 0], [70, -40], [-70, -40]]), params)  # one right above


def test_a_target_far_outside_a_tiny_triangle_is_unresolved() -> None:
    tiny = [[4000.0, 0.0], [4002.0, 0.0], [4000.0, 2.0]]  # 2 m, 4 km away
    with pytest.raises(InvalidScenarioError, match="direction unresolved"):
        check_geometry(_given(tiny), PlanParams(n_uavs=3), max_range_m=5000.0)


def test_an_anchor_beyond_the_radio_range_is_bad_input() -> None:
    far = _given([[0, 80], [70, -40], [-4900, 0]])
    with pytest.raises(InvalidScenarioError, match="--max-anchor-range 1000 m") as info:
        check_geometry(far, PlanParams(n_uavs=3))
    assert "anchor of target T0 is 4901 m from it" in str(info.value)
    check_geometry(far, PlanParams(n_uavs=3), max_range_m=5000.0)
    # 3-D from the flight altitude: 990 m away is 995 m at 100 m up, 1005 m at 150 m
    edge = _given([[0, 80], [70, -40], [-990, 0]])
    check_geometry(edge, PlanParams(n_uavs=3, altitude_m=100.0))
    with pytest.raises(InvalidScenarioError, match="1001 m from it"):
        check_geometry(edge, PlanParams(n_uavs=3, altitude_m=150.0))


def test_placed_anchors_beyond_the_radio_range_name_the_flags() -> None:
    sc = scenario_from_xy(TARGET_XY)
    check_geometry(sc, PlanParams(n_uavs=3, anchor_radius_m=990.0))
    with pytest.raises(InvalidScenarioError, match="--anchor-radius 1200 m"):
        check_geometry(sc, PlanParams(n_uavs=3, anchor_radius_m=1200.0))
    with pytest.raises(InvalidScenarioError, match="--max-anchor-range must be"):
        check_geometry(sc, PlanParams(n_uavs=3), max_range_m=float("nan"))


def test_negative_seed_is_refused(small: Scenario) -> None:
    with pytest.raises(InvalidScenarioError):
        plan(small, PlanParams(n_uavs=6), seed=-1)


def test_plan_from_tours_reproduces_plan_for_the_same_tours(small: Scenario) -> None:
    from planner.solve import plan_from_tours

    for method in ("tdca", "tdca-rand"):
        params = PlanParams(n_uavs=6, method=method)
        p = plan(small, params, seed=4)
        q = plan_from_tours(small, params, p.tours, seed=4)
        assert dump_plan(q) == dump_plan(p)


def test_fair_distances_are_the_triples_fair_routes_on(
    small: Scenario, with_anchors: Scenario
) -> None:
    from planner.solve import fair_distances
    from planner.triples import home_transport, transport

    # given anchors: the transport distance between the triples, home last
    p = plan(with_anchors, PlanParams(n_uavs=12, method="tdca"), seed=0)
    triples = np.asarray(p.anchors_enu[:, :, :2])
    d = fair_distances(with_anchors, PlanParams(n_uavs=12), seed=0)
    assert isinstance(d, np.ndarray)
    m = len(triples)
    assert d.shape == (m + 1, m + 1)
    for i in (0, 7, m - 1):
        assert np.allclose(d[i, :m], transport(triples[i], triples), atol=1e-9)
    assert np.allclose(d[m, :m], home_transport(triples))
    # circle targets: their centres, plus half the radius on the home legs
    params = PlanParams(n_uavs=6, anchor_radius_m=80.0)
    q = plan(small, params, seed=0)
    centres = np.asarray(q.targets_enu[:, :2])
    dc = fair_distances(small, params, seed=0)
    assert isinstance(dc, np.ndarray)
    n = len(centres)
    gaps = np.linalg.norm(centres[:, None, :] - centres[None, :, :], axis=-1)
    assert np.allclose(dc[:n, :n], gaps)
    assert np.allclose(dc[n, :n], np.linalg.norm(centres, axis=1) + 40.0)
    with pytest.raises(InvalidScenarioError, match="seed"):
        fair_distances(small, params, seed=-1)


def test_plan_from_tours_finishes_fair_tours_as_plan_does(
    with_anchors: Scenario, monkeypatch: pytest.MonkeyPatch
) -> None:
    import planner.solve as solve
    from planner.fair import FairResult

    searched: list[tuple[tuple[int, ...], ...]] = []

    def no_search(d: object, energy: object, orders: list[tuple[int, ...]],
                  *args: object, **kwargs: object) -> FairResult:  # fmt: skip
        searched.append(tuple(orders))  # the search returns its start
        return FairResult(routes=tuple(orders), rounds=0, stopped_by="converged")

    params = PlanParams(n_uavs=12, method="fair")
    monkeypatch.setattr(solve, "fair_routes", no_search)
    p = plan(with_anchors, params, seed=3)
    monkeypatch.undo()
    tours = tuple(
        solve.GroupTour(group=g, target_order=o) for g, o in enumerate(searched[0])
    )
    q = solve.plan_from_tours(with_anchors, params, tours, seed=3)
    assert [r.visits for r in q.routes] == [r.visits for r in p.routes]
    assert [r.energy_j for r in q.routes] == [r.energy_j for r in p.routes]
    assert q.tours == p.tours
    # fair's allocation on the same tours is never above the two-step greedy's
    greedy = solve.plan_from_tours(
        with_anchors, dataclasses.replace(params, method="tdca"), tours, seed=3
    )
    assert q.max_energy_j <= greedy.max_energy_j + 1e-9
    check_plan(q)

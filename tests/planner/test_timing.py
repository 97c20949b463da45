"""planner.timing: ETAs, the per-target spread δ_t, and --sync hover padding."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.errors import InvalidScenarioError
from planner.io import read_scenario
from planner.mission import build_missions
from planner.solve import plan as solve
from planner.timing import default_hover_power_w, plan_timing, synchronise
from planner.types import (
    GeoPoint,
    GroupTour,
    LowerBound,
    Plan,
    PlanParams,
    Scenario,
    Target,
    VehicleRoute,
)

ROOT = Path(__file__).resolve().parents[2]
HOME = GeoPoint(lat_deg=47.397742, lon_deg=8.545594, alt_m=488.0)


def make_plan(
    waypoints: list[list[tuple[float, float]]],
    visits: list[list[tuple[int, int]]],
    n_targets: int,
    *,
    hover_s: float = 2.0,
    speed_m_s: float = 10.0,
    climb_m_s: float = 10.0,
) -> Plan:
    """A plan straight from per-vehicle ENU waypoints (altitude 100 m; climbs
    at ``climb_m_s``, 10 m/s so the hand-made numbers stay round)."""
    routes = []
    for k, (wp, vs) in enumerate(zip(waypoints, visits, strict=True)):
        xy = np.array([(0.0, 0.0), *wp, (0.0, 0.0)])
        length = float(np.hypot(*np.diff(xy, axis=0).T).sum())
        routes.append(
            VehicleRoute(
                sysid=k + 1,
                group=k // 3,
                slot=k % 3,
                visits=tuple(vs),
                waypoints_enu=np.array([(x, y, 100.0) for x, y in wp]).reshape(-1, 3),
                tour_length_m=length,
                energy_j=13.19 * length + 308.71 * len(vs),
            )
        )
    targets = tuple(
        Target(name=f"T{i}", beacon=i + 1, position=HOME) for i in range(n_targets)
    )
    n_groups = math.ceil(len(routes) / 3)
    return Plan(
        scenario=Scenario(home=HOME, targets=targets),
        params=PlanParams(
            n_uavs=3 * n_groups,
            hover_s=hover_s,
            speed_m_s=speed_m_s,
            climb_m_s=climb_m_s,
        ),
        seed=0,
        targets_enu=np.zeros((n_targets, 3)),
        anchors_enu=np.zeros((n_targets, 3, 3)),
        tours=tuple(
            GroupTour(group=g, target_order=tuple(range(n_targets)))
            for g in range(n_groups)
        ),
        routes=tuple(routes),
        lower_bounds=(LowerBound(name="x", energy_j=1.0, why="test"),),
    )


def three_vehicles() -> Plan:
    """One group, two targets; vehicle k flies to (100 k + 100, 0) then (.., 500)."""
    wps = [[(100.0 * (k + 1), 0.0), (100.0 * (k + 1), 500.0)] for k in range(3)]
    visits = [[(0, k), (1, k)] for k in range(3)]
    return make_plan(wps, visits, 2)


def test_etas_by_hand() -> None:
    t = plan_timing(three_vehicles())
    # climb 100 m at 10 m/s = 10 s; then 100 (k+1) m; hold 2 s; 500 m; hold 2 s.
    for k, v in enumerate(t.vehicles):
        first, second = v.visits
        assert first.arrive_s == pytest.approx(10 + 10 * (k + 1))
        assert first.depart_s == pytest.approx(12 + 10 * (k + 1))
        assert second.arrive_s == pytest.approx(62 + 10 * (k + 1))
        assert second.depart_s == pytest.approx(64 + 10 * (k + 1))
        back = math.hypot(100.0 * (k + 1), 500.0) / 10
        assert v.end_s == pytest.approx(64 + 10 * (k + 1) + back)
        assert v.padding_s == 0.0
        assert v.extra_hover_j == 0.0
    # δ_t = last - first completion = 20 s for both targets
    assert t.spread_s == pytest.approx((20.0, 20.0))
    assert t.worst_spread_s == pytest.approx(20.0)
    assert t.worst_target == 0
    assert t.max_spread_s is None


def test_the_vertical_speeds_come_from_the_plans_parameters() -> None:
    # --climb-speed 4: the 100 m climb takes 25 s; the descent is recorded too.
    wps = [[(100.0, 0.0)]]
    t = plan_timing(make_plan(wps, [[(0, 0)]], 1, climb_m_s=4.0))
    assert t.climb_m_s == 4.0
    assert t.descent_m_s == PlanParams().descent_m_s
    assert t.vehicles[0].visits[0].arrive_s == pytest.approx(25 + 10)
    with pytest.raises(InvalidScenarioError, match="--descent-speed"):
        plan_timing(make_plan(wps, [[(0, 0)]], 1), descent_m_s=0.0)


def test_speed_hover_and_climb_overrides() -> None:
    t = plan_timing(three_vehicles(), speed_m_s=5.0, hover_s=10.0, climb_m_s=2.0)
    first = t.vehicles[0].visits[0]
    assert first.arrive_s == pytest.approx(50 + 20)
    assert first.hold_s == 10.0
    assert t.spread_s[0] == pytest.approx(40.0)  # 200 m more at 5 m/s
    with pytest.raises(InvalidScenarioError):
        plan_timing(three_vehicles(), speed_m_s=0.0)
    with pytest.raises(InvalidScenarioError):
        plan_timing(three_vehicles(), hover_s=-1.0)


def test_sync_pads_the_early_vehicles() -> None:
    p = three_vehicles()
    t = synchronise(p, max_spread_s=4.0)
    assert t.max_spread_s == 4.0
    assert t.worst_spread_s <= 4.0 + 1e-9
    v1, v2, v3 = t.vehicles
    # target 0 completes at 32 s by UAV 3; UAV 1 (12 s) waits 16 s, UAV 2 (22 s) 6 s.
    assert v1.visits[0].hold_s == pytest.approx(2 + 16)
    assert v2.visits[0].hold_s == pytest.approx(2 + 6)
    assert v3.visits[0].hold_s == 2.0
    # once aligned at target 0, target 1 is already aligned: no more padding.
    assert [v.visits[1].hold_s for v in t.vehicles] == pytest.approx([2.0, 2.0, 2.0])
    assert v1.padding_s == pytest.approx(16.0)
    power = 308.71 / 2.0
    assert default_hover_power_w(p) == pytest.approx(power)
    assert t.extra_hover_j == pytest.approx({1: 16 * power, 2: 6 * power, 3: 0.0})
    assert t.holds_s[1] == pytest.approx((18.0, 2.0))


def test_sync_holds_go_into_the_missions() -> None:
    p = three_vehicles()
    t = synchronise(p, max_spread_s=0.0)
    missions = build_missions(p, holds_s=t.holds_s)
    for m in missions:
        assert [i.param1 for i in m.items[2:-1]] == pytest.approx(t.holds_s[m.sysid])


def test_sync_with_a_loose_goal_changes_nothing() -> None:
    p = three_vehicles()
    loose = synchronise(p, max_spread_s=1000.0)
    plain = plan_timing(p)
    assert loose.vehicles == plain.vehicles
    assert loose.spread_s == plain.spread_s


def test_sync_explicit_hover_power() -> None:
    t = synchronise(three_vehicles(), max_spread_s=0.0, hover_power_w=100.0)
    assert t.extra_hover_j[1] == pytest.approx(100.0 * 20.0)


def test_crossed_visit_orders_cannot_be_synchronised() -> None:
    # UAV 1 measures T0 then T1 far away; UAV 2 the other way round.
    wps = [[(0.0, 100.0), (0.0, 2000.0)], [(0.0, 2000.0), (0.0, 100.0)]]
    p = make_plan(wps, [[(0, 0), (1, 0)], [(1, 1), (0, 1)]], 2)
    with pytest.raises(InvalidScenarioError, match="cross"):
        synchronise(p, max_spread_s=10.0)


def test_negative_goal_is_refused() -> None:
    with pytest.raises(InvalidScenarioError):
        synchronise(three_vehicles(), max_spread_s=-1.0)


@st.composite
def same_order_groups(draw: st.DrawFn) -> Plan:
    """1-2 groups; each vehicle visits its group's targets in the tour order."""
    n_groups = draw(st.integers(1, 2))
    coords = st.floats(-3000, 3000, allow_nan=False)
    wps, visits, n_targets = [], [], 0
    for _ in range(n_groups):
        m = draw(st.integers(1, 5))
        for slot in range(3):
            wps.append([(draw(coords), draw(coords)) for _ in range(m)])
            visits.append([(n_targets + i, slot) for i in range(m)])
        n_targets += m
    return make_plan(wps, visits, n_targets, hover_s=draw(st.floats(0.5, 30)))


@settings(max_examples=60, deadline=None)
@given(plan=same_order_groups(), goal=st.floats(0, 60))
def test_sync_meets_any_goal_with_least_padding(plan: Plan, goal: float) -> None:
    plain = plan_timing(plan)
    t = synchronise(plan, max_spread_s=goal)
    assert t.worst_spread_s <= goal + 1e-6
    for v, v0 in zip(t.vehicles, plain.vehicles, strict=True):
        assert all(x.hold_s >= plan.params.hover_s - 1e-12 for x in v.visits)
        assert v.padding_s >= 0
        assert v.extra_hover_j == pytest.approx(
            v.padding_s * plan.params.energy.measure_j / plan.params.hover_s
        )
        assert v.end_s >= v0.end_s - 1e-9
    # least padding: at every target, some vehicle (the last to finish) did not wait
    for target in range(len(plan.scenario.targets)):
        holds = [x.hold_s for v in t.vehicles for x in v.visits if x.target == target]
        assert min(holds) == pytest.approx(plan.params.hover_s)


def test_real_plan_sync_to_zero() -> None:
    path = ROOT / "missions" / "small.csv"
    p = solve(read_scenario(path.read_bytes(), source=str(path)), PlanParams(n_uavs=6))
    plain = plan_timing(p)
    assert plain.worst_spread_s > 1.0  # the plan alone does not synchronise
    t = synchronise(p, max_spread_s=0.0)
    assert t.worst_spread_s == pytest.approx(0.0, abs=1e-6)
    assert sum(t.extra_hover_j.values()) > 0
    assert len(t.spread_s) == len(p.scenario.targets)

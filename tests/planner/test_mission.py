"""planner.mission: one MISSION_ITEM_INT-shaped mission per vehicle."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.errors import InvalidScenarioError
from planner.geo import LocalFrame
from planner.io import read_scenario
from planner.mission import (
    PX4_ACCEPTANCE_M,
    MavCmd,
    MavFrame,
    build_missions,
    deg_to_e7,
    first_visit_seq,
    route_geodetic,
    waypoint_map,
)
from planner.planfile import plan_to_dict
from planner.solve import plan as solve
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


def tiny_plan(*, hover_s: float = 2.0, altitude_m: float = 100.0) -> Plan:
    """Two targets, one group: UAV k measures anchor k of each target, in order."""
    frame = LocalFrame(HOME)
    centres = np.array([[300.0, 400.0], [600.0, 0.0]])
    angles = np.radians([90.0, 210.0, 330.0])
    anchors = np.array(
        [
            [[x + 50 * np.cos(a), y + 50 * np.sin(a), altitude_m] for a in angles]
            for x, y in centres
        ]
    )
    targets = []
    for i, (x, y) in enumerate(centres):
        lat, lon, _ = frame.to_geodetic([x, y, 0.0])
        targets.append(
            Target(
                name=f"T{i + 1}",
                beacon=i + 1,
                position=GeoPoint(lat_deg=float(lat), lon_deg=float(lon)),
            )
        )
    routes = []
    for k in range(3):
        wp = anchors[:, k, :]
        xy = np.vstack([[0.0, 0.0], wp[:, :2], [0.0, 0.0]])
        length = float(np.hypot(*np.diff(xy, axis=0).T).sum())
        routes.append(
            VehicleRoute(
                sysid=k + 1,
                group=0,
                slot=k,
                visits=((0, k), (1, k)),
                waypoints_enu=wp,
                tour_length_m=length,
                energy_j=13.19 * length + 2 * 308.71,
            )
        )
    return Plan(
        scenario=Scenario(home=HOME, targets=tuple(targets)),
        params=PlanParams(n_uavs=3, hover_s=hover_s, altitude_m=altitude_m),
        seed=0,
        targets_enu=np.column_stack([centres, np.zeros(2)]),
        anchors_enu=anchors,
        tours=(GroupTour(group=0, target_order=(0, 1)),),
        routes=tuple(routes),
        lower_bounds=(LowerBound(name="test", energy_j=1000.0, why="by hand"),),
    )


@pytest.fixture(scope="module")
def small_plan() -> Plan:
    path = ROOT / "missions" / "small.csv"
    scenario = read_scenario(path.read_bytes(), source=str(path))
    return solve(scenario, PlanParams(n_uavs=6), seed=0)


def test_ardupilot_mission_shape() -> None:
    p = tiny_plan()
    missions = build_missions(p, firmware="ardupilot")
    assert [m.sysid for m in missions] == [1, 2, 3]
    for m in missions:
        home, takeoff, *visits, rtl = m.items
        assert [i.seq for i in m.items] == list(range(len(m.items)))
        assert (home.frame, home.command, home.current) == (0, 16, 1)
        assert (home.x_e7, home.y_e7, home.z_m) == (473977420, 85455940, 488.0)
        assert (takeoff.frame, takeoff.command, takeoff.z_m) == (3, 22, 100.0)
        assert (takeoff.x_e7, takeoff.y_e7) == (home.x_e7, home.y_e7)
        assert len(visits) == 2
        for v in visits:
            assert (v.frame, v.command, v.param1, v.z_m) == (3, 16, 2.0, 100.0)
            assert v.param4 == 0.0  # ArduPilot ignores yaw; MP cannot parse nan
        assert (rtl.frame, rtl.command, rtl.x_e7, rtl.y_e7) == (2, 20, 0, 0)
        assert all(i.current == 0 for i in m.items[1:])
        assert all(i.autocontinue == 1 and i.mission_type == 0 for i in m.items)


def test_px4_mission_has_no_home_placeholder() -> None:
    p = tiny_plan()
    for ap, px4 in zip(
        build_missions(p, firmware="ardupilot"),
        build_missions(p, firmware="px4"),
        strict=True,
    ):
        assert len(px4.items) == len(ap.items) - 1
        takeoff = px4.items[0]
        assert (takeoff.seq, takeoff.command, takeoff.current) == (0, 22, 1)
        assert math.isnan(takeoff.param4)  # keep yaw: 0 would turn PX4 north
        for a, b in zip(ap.items[2:], px4.items[1:], strict=True):
            assert (a.command, a.x_e7, a.y_e7, a.z_m) == (
                b.command,
                b.x_e7,
                b.y_e7,
                b.z_m,
            )
        # PX4's hold starts at its acceptance radius, flying in: param2 set,
        # and the hold longer by the radius's flying time at the plan's speed
        for a, b in zip(ap.items[2:-1], px4.items[1:-1], strict=True):
            assert (a.param1, a.param2) == (p.params.hover_s, 0.0)
            assert b.param2 == PX4_ACCEPTANCE_M
            assert b.param1 == pytest.approx(
                p.params.hover_s + PX4_ACCEPTANCE_M / p.params.speed_m_s
            )


def test_waypoints_are_the_anchors_rounded_to_1e7() -> None:
    p = tiny_plan()
    frame = LocalFrame(HOME)
    for m, r in zip(build_missions(p), p.routes, strict=True):
        for item, (t, a) in zip(m.items[2:-1], r.visits, strict=True):
            ground = p.anchors_enu[t, a].copy()
            ground[2] = 0.0
            lat, lon, _ = frame.to_geodetic(ground)
            assert item.x_e7 == round(float(lat) * 1e7)
            assert item.y_e7 == round(float(lon) * 1e7)
            back = frame.to_enu([item.x_e7 / 1e7, item.y_e7 / 1e7, HOME.alt_m])
            assert np.hypot(*(back[:2] - p.anchors_enu[t, a, :2])) < 0.02  # 1e-7 deg


def test_deg_to_e7_rounds_rather_than_truncates() -> None:
    assert deg_to_e7(47.39774209) == 473977421
    assert deg_to_e7(-35.36326109) == -353632611


@pytest.mark.parametrize("firmware", ["ardupilot", "px4"])
def test_waypoint_map_points_at_the_measurement_items(firmware: str) -> None:
    p = tiny_plan()
    missions = {m.sysid: m for m in build_missions(p, firmware=firmware)}  # type: ignore[arg-type]
    wmap = waypoint_map(p, firmware)  # type: ignore[arg-type]
    assert len(wmap) == sum(len(r.visits) for r in p.routes)
    geo = {
        (r.sysid, k): pt for r in p.routes for k, pt in enumerate(route_geodetic(p, r))
    }
    for (sysid, seq), (target, anchor) in wmap.items():
        item = missions[sysid].items[seq]
        assert item.command == MavCmd.NAV_WAYPOINT
        assert item.frame == MavFrame.GLOBAL_RELATIVE_ALT
        k = seq - first_visit_seq(firmware)  # type: ignore[arg-type]
        assert p.route(sysid).visits[k] == (target, anchor)
        assert item.x_e7 == deg_to_e7(geo[(sysid, k)].lat_deg)
    # every (target, anchor) is measured exactly once
    assert sorted(wmap.values()) == sorted((t, a) for t in range(2) for a in range(3))


def test_hover_time_goes_into_param1() -> None:
    p = tiny_plan(hover_s=5.0)
    assert {i.param1 for i in build_missions(p)[0].items[2:-1]} == {5.0}
    assert {i.param1 for i in build_missions(p, hover_s=7.5)[0].items[2:-1]} == {7.5}
    holds = build_missions(p, holds_s={1: (3.0, 9.0)})
    assert [i.param1 for i in holds[0].items[2:-1]] == [3.0, 9.0]
    assert [i.param1 for i in holds[1].items[2:-1]] == [5.0, 5.0]


@pytest.mark.parametrize(
    "kwargs",
    [
        {"firmware": "inav"},
        {"hover_s": -1.0},
        {"hover_s": math.nan},
        {"holds_s": {1: (1.0,)}},
        {"holds_s": {1: (1.0, -2.0)}},
    ],
)
def test_bad_arguments_raise(kwargs: dict[str, object]) -> None:
    with pytest.raises(InvalidScenarioError):
        build_missions(tiny_plan(), **kwargs)  # type: ignore[arg-type]


def test_real_plan_matches_plan_json_positions(small_plan: Plan) -> None:
    """The missions fly to the lat/lon that plan.json records for each visit."""
    doc = plan_to_dict(small_plan)
    missions = {m.sysid: m for m in build_missions(small_plan, firmware="px4")}
    for v in doc["vehicles"]:
        items = missions[v["sysid"]].items[1:-1]
        assert len(items) == len(v["visits"])
        for item, visit in zip(items, v["visits"], strict=True):
            assert abs(item.x_e7 / 1e7 - visit["lat_deg"]) <= 1e-7
            assert abs(item.y_e7 / 1e7 - visit["lon_deg"]) <= 1e-7
            assert item.z_m == visit["alt_m"]


@st.composite
def random_plans(draw: st.DrawFn) -> Plan:
    """1-2 groups of three, each UAV visiting one anchor of each group target."""
    n_groups = draw(st.integers(1, 2))
    per_group = [draw(st.integers(0, 4)) for _ in range(n_groups)]
    m = sum(per_group)
    coord = st.floats(-5000, 5000, allow_nan=False)
    anchors = np.array(
        [[[draw(coord), draw(coord), 100.0] for _ in range(3)] for _ in range(m)]
    ).reshape(m, 3, 3)
    frame = LocalFrame(HOME)
    targets = []
    for i in range(m):
        lat, lon, _ = frame.to_geodetic([*anchors[i, :, :2].mean(axis=0), 0.0])
        targets.append(
            Target(
                name=f"T{i}",
                beacon=i + 1,
                position=GeoPoint(lat_deg=float(lat), lon_deg=float(lon)),
            )
        )
    routes, tours, first = [], [], 0
    for g, count in enumerate(per_group):
        order = list(range(first, first + count))
        first += count
        tours.append(GroupTour(group=g, target_order=tuple(order)))
        perms = [draw(st.permutations(range(3))) for _ in order]
        for slot in range(3):
            visits = tuple(
                (t, perm[slot]) for t, perm in zip(order, perms, strict=True)
            )
            wp = np.array([anchors[t, a] for t, a in visits]).reshape(-1, 3)
            routes.append(
                VehicleRoute(
                    sysid=3 * g + slot + 1,
                    group=g,
                    slot=slot,
                    visits=visits,
                    waypoints_enu=wp,
                    tour_length_m=1.0,
                    energy_j=1.0,
                )
            )
    return Plan(
        scenario=Scenario(home=HOME, targets=tuple(targets)),
        params=PlanParams(n_uavs=3 * n_groups),
        seed=0,
        targets_enu=np.zeros((m, 3)),
        anchors_enu=anchors,
        tours=tuple(tours),
        routes=tuple(routes),
        lower_bounds=(LowerBound(name="x", energy_j=1.0, why="test"),),
    )


@settings(max_examples=30, deadline=None)
@given(p=random_plans(), firmware=st.sampled_from(["ardupilot", "px4"]))
def test_random_plans_give_contiguous_missions_and_a_complete_map(
    p: Plan, firmware: str
) -> None:
    missions = build_missions(p, firmware=firmware)  # type: ignore[arg-type]
    wmap = waypoint_map(p, firmware)  # type: ignore[arg-type]
    for m in missions:
        assert [i.seq for i in m.items] == list(range(len(m.items)))
        assert m.items[-1].command == MavCmd.NAV_RETURN_TO_LAUNCH
        first = first_visit_seq(firmware)  # type: ignore[arg-type]
        assert m.items[first - 1].command == MavCmd.NAV_TAKEOFF
        n = len(p.route(m.sysid).visits)
        assert {s for (sysid, s) in wmap if sysid == m.sysid} == set(
            range(first, first + n)
        )
    # each target's three anchors are measured once each, by three different UAVs
    for t in range(len(p.scenario.targets)):
        hits = [(s, a) for (s, _), (tt, a) in wmap.items() if tt == t]
        assert sorted(a for _, a in hits) == [0, 1, 2]
        assert len({s for s, _ in hits}) == 3

"""planner.separation: launch points, cruise layers, staggered takeoffs and the
4-D closest-approach check (issue 13)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.errors import InvalidScenarioError
from planner.io import read_scenario
from planner.planfile import PlanRecord, dump_record, read_plan_record
from planner.separation import (
    AIRBORNE_ABOVE_M,
    SHIFT_STEP_S,
    SafetyParams,
    Trajectory,
    climb_j_per_m,
    closest_approach,
    deconflict,
    landing_extra_j,
    launch_grid,
    trajectory,
)
from planner.solve import plan_from_tours
from planner.timing import plan_timing
from planner.types import GeoPoint, GroupTour, PlanParams, Scenario, Target

HOME = GeoPoint(lat_deg=47.397742, lon_deg=8.545594, alt_m=488.0)


def _crossing_scenario() -> Scenario:
    """Two groups whose tours must cross: group 0 flies a north-south line of
    targets, group 1 an east-west line through the same middle."""
    from planner.geo import LocalFrame

    frame = LocalFrame(HOME)
    ns = [(0.0, y) for y in (-1500.0, -800.0, 800.0, 1500.0)]
    ew = [(x, 0.0) for x in (-1500.0, -800.0, 800.0, 1500.0)]
    targets = []
    for k, (x, y) in enumerate(ns + ew):
        lat, lon, _ = frame.to_geodetic([[x, y, 0.0]])[0]
        targets.append(
            Target(
                name=f"T{k}",
                beacon=k + 1,
                position=GeoPoint(lat_deg=float(lat), lon_deg=float(lon)),
            )
        )
    return Scenario(home=HOME, targets=tuple(targets))


def _crossing_plan(**params: float):  # type: ignore[no-untyped-def]
    sc = _crossing_scenario()
    tours = (
        GroupTour(group=0, target_order=(0, 1, 2, 3)),
        GroupTour(group=1, target_order=(4, 5, 6, 7)),
    )
    return plan_from_tours(
        sc, PlanParams(n_uavs=6, method="tdca", **params), tours, seed=0
    )


def test_launch_grid_is_distinct_and_centred() -> None:
    grid = launch_grid(12, 5.0)
    assert grid.shape == (12, 3)
    d = np.linalg.norm(grid[:, None, :2] - grid[None, :, :2], axis=2)
    assert np.min(d[~np.eye(12, dtype=bool)]) == pytest.approx(5.0)
    assert np.abs(grid[:, :2].mean(axis=0)).max() < 2.5


def test_crossing_groups_are_separated() -> None:
    p = _crossing_plan()
    sf = deconflict(p, plan_timing(p), SafetyParams())
    assert not sf.conflicts
    assert sf.closest is not None
    assert sf.closest.distance_m >= 10.0 - 1e-9
    # distinct launch points, every layer within ceiling and above altitude
    pts = {(q.lat_deg, q.lon_deg) for q in sf.launch_points.values()}
    assert len(pts) == 6
    assert all(100.0 <= z <= 120.0 for z in sf.altitudes_m.values())
    # without the measures the same fleet collides
    assert sf.baseline_closest is not None
    assert sf.baseline_closest.distance_m < 10.0
    # the safety costs something and it is recorded
    assert sf.max_energy_j > 0
    assert sf.baseline_max_energy_j > 0


def test_crossing_groups_refused_with_the_pair_named_when_no_stagger() -> None:
    """One layer (ceiling = altitude) and no takeoff delay allowed: the
    groups' legs out of the launch area cross; the pair is named."""
    p = _crossing_plan()
    sf = deconflict(p, plan_timing(p), SafetyParams(ceiling_m=105.0, max_delay_s=0.0))
    assert sf.conflicts
    worst = sf.conflicts[0]
    assert worst.sysid_a != worst.sysid_b
    assert worst.distance_m < 10.0
    assert {worst.sysid_a, worst.sysid_b} <= set(range(1, 7))


def test_ceiling_below_altitude_is_refused() -> None:
    p = _crossing_plan()
    with pytest.raises(
        InvalidScenarioError,
        match="leaves less than 5 m above the measurement altitude",
    ):
        deconflict(p, plan_timing(p), SafetyParams(ceiling_m=90.0))


def test_record_round_trips_with_safety() -> None:
    p = _crossing_plan()
    sf = deconflict(p, plan_timing(p), SafetyParams())
    record = PlanRecord.from_safety(p, sf)
    text = dump_record(record)
    back = read_plan_record(text)
    assert dump_record(back) == text
    assert back.min_separation_m == 10.0
    assert back.ceiling_m == 120.0
    assert dict(back.launch_points) == dict(sf.launch_points)
    assert back.closest_approach == sf.closest
    # each mission takes off at its own launch point, to its own layer
    for m in back.missions:
        takeoff = m.items[1]
        lp = back.launch_points[m.sysid]
        assert takeoff.x_e7 == round(lp.lat_deg * 1e7)
        assert takeoff.z_m == back.altitudes_m[m.sysid]


def test_old_plan_without_safety_reads_back_with_none() -> None:
    p = _crossing_plan()
    record = PlanRecord.from_plan(p)
    back = read_plan_record(dump_record(record))
    assert back.safety is None
    assert back.min_separation_m == 0.0
    assert set(back.launch_points) == set(back.sysids)


def test_explicit_launch_rows_are_used_and_checked() -> None:
    rows = "\n".join(
        f"launch,{s},{47.39770 + 0.00005 * s:.6f},8.545500,0" for s in range(1, 7)
    )
    text = (
        "kind,name,lat,lon,alt\nhome,h,47.397742,8.545594,488\n"
        "target,A,47.4012,8.5521,0\ntarget,B,47.3950,8.5400,0\n"
        "target,C,47.4000,8.5400,0\ntarget,D,47.3950,8.5520,0\n" + rows + "\n"
    )
    sc = read_scenario(text.encode(), source="t.csv")
    assert [lp.sysid for lp in sc.launch] == [1, 2, 3, 4, 5, 6]
    tours = (
        GroupTour(group=0, target_order=(0, 1)),
        GroupTour(group=1, target_order=(2, 3)),
    )
    p = plan_from_tours(sc, PlanParams(n_uavs=6, method="tdca"), tours, seed=0)
    sf = deconflict(p, plan_timing(p), SafetyParams())
    assert sf.launch_points[3].lat_deg == pytest.approx(47.39770 + 0.00015)
    # five rows for six vehicles: refused, naming the missing sysid
    short = read_scenario(text.rsplit("launch,6", 1)[0].encode(), source="t.csv")
    p5 = plan_from_tours(short, PlanParams(n_uavs=6, method="tdca"), tours, seed=0)
    with pytest.raises(InvalidScenarioError, match="no launch row for sysid 6"):
        deconflict(p5, plan_timing(p5), SafetyParams())


def _sampled_min(a: Trajectory, b: Trajectory, n: int = 20001) -> tuple[float, float]:
    lo = max(a.times_s[0], b.times_s[0])
    hi = min(a.times_s[-1], b.times_s[-1])
    t = np.linspace(lo, hi, n)
    pa = np.column_stack(
        [np.interp(t, a.times_s, a.points_enu[:, k]) for k in range(3)]
    )
    pb = np.column_stack(
        [np.interp(t, b.times_s, b.points_enu[:, k]) for k in range(3)]
    )
    d = np.linalg.norm(pa - pb, axis=1)
    return float(d.min()), float((hi - lo) / (n - 1))


_knots = st.lists(
    st.tuples(
        st.floats(0.1, 30.0),
        st.floats(-200, 200),
        st.floats(-200, 200),
        st.floats(0, 120),
    ),
    min_size=2,
    max_size=8,
)


def _traj(sysid: int, start: float, knots: list[tuple[float, ...]]) -> Trajectory:
    times = start + np.cumsum([k[0] for k in knots])
    return Trajectory(
        sysid=sysid, times_s=times, points_enu=np.array([k[1:] for k in knots])
    )


@settings(max_examples=80)
@given(_knots, _knots, st.floats(0, 20), st.floats(0, 20))
def test_closest_approach_matches_a_brute_force_sampler(
    ka: list[tuple[float, ...]], kb: list[tuple[float, ...]], sa: float, sb: float
) -> None:
    a, b = _traj(1, sa, ka), _traj(2, sb, kb)
    got = closest_approach(a, b)
    lo = max(a.times_s[0], b.times_s[0])
    hi = min(a.times_s[-1], b.times_s[-1])
    if hi < lo:
        assert got is None
        return
    assert got is not None
    sampled, dt = _sampled_min(a, b)
    # exact: never above what sampling finds, and below it by at most what the
    # fastest relative motion covers between two samples
    speeds = [
        np.linalg.norm(np.diff(tr.points_enu, axis=0), axis=1)
        / np.maximum(np.diff(tr.times_s), 1e-12)
        for tr in (a, b)
    ]
    vmax = float(sum(s.max() for s in speeds))
    assert got.distance_m <= sampled + 1e-6
    assert sampled - got.distance_m <= vmax * dt + 1e-6
    assert lo - 1e-9 <= got.time_s <= hi + 1e-9


@settings(max_examples=15, deadline=None)
@given(
    st.integers(0, 10_000),
    st.sampled_from([10.0, 15.0]),
    st.sampled_from([120.0, 140.0]),
)
def test_planned_separation_holds_by_a_brute_force_sampler_on_random_plans(
    seed: int, sep: float, ceiling: float
) -> None:
    """Random small fleets: the staggered plan keeps the minimum at every
    sampled instant, and the closest approach the check reports is the
    sampler's within its resolution."""
    rng = np.random.default_rng(seed)
    from planner.geo import LocalFrame

    frame = LocalFrame(HOME)
    xy = rng.uniform(-1500, 1500, size=(6, 2))
    targets = tuple(
        Target(
            name=f"T{k}",
            beacon=k + 1,
            position=GeoPoint(lat_deg=float(g[0]), lon_deg=float(g[1])),
        )
        for k, g in enumerate(frame.to_geodetic(np.column_stack([xy, np.zeros(6)])))
    )
    sc = Scenario(home=HOME, targets=targets)
    tours = (
        GroupTour(group=0, target_order=(0, 1, 2)),
        GroupTour(group=1, target_order=(3, 4, 5)),
    )
    p = plan_from_tours(sc, PlanParams(n_uavs=6, method="tdca"), tours, seed=seed)
    sf = deconflict(
        p, plan_timing(p), SafetyParams(min_separation_m=sep, ceiling_m=ceiling)
    )
    assert not sf.conflicts
    trs = [
        trajectory(
            p, sf.timing, s, launch_enu=sf.launch_enu[s], altitude_m=sf.altitudes_m[s]
        )
        for s in sorted(sf.altitudes_m)
    ]
    best = math.inf
    for i, a in enumerate(trs):
        for b in trs[i + 1 :]:
            if min(a.times_s[-1], b.times_s[-1]) < max(a.times_s[0], b.times_s[0]):
                continue
            sampled, _ = _sampled_min(a, b, 4001)
            assert sampled >= sep - 1e-6
            best = min(best, sampled)
    assert sf.closest is not None
    assert sf.closest.distance_m <= best + 1e-6
    assert sf.closest.distance_m >= sep - 1e-9
    # the sampled trajectory never flies below the airborne height or above the ceiling
    for tr in trs:
        assert tr.points_enu[:, 2].min() >= AIRBORNE_ABOVE_M - 1e-9
        assert tr.points_enu[:, 2].max() <= ceiling + 1e-9


def test_area_fleet_separated(tmp_path: Path) -> None:
    """The README's fleet (area.csv, 12 UAVs): separated with 3 layers."""
    root = Path(__file__).resolve().parents[2]
    from planner.solve import plan

    sc = read_scenario((root / "missions" / "area.csv").read_bytes(), source="area")
    p = plan(sc, PlanParams(n_uavs=12, iterations=5), seed=0)
    sf = deconflict(p, plan_timing(p), SafetyParams())
    assert not sf.conflicts
    assert sf.closest is not None
    assert sf.closest.distance_m >= 10.0 - 1e-9
    assert sorted(set(sf.altitudes_m.values())) == [100.0, 110.0]
    assert len({(q.lat_deg, q.lon_deg) for q in sf.launch_points.values()}) == 12


def _random_two_group_plan(seed: int):  # type: ignore[no-untyped-def]
    from planner.geo import LocalFrame

    rng = np.random.default_rng(seed)
    frame = LocalFrame(HOME)
    xy = rng.uniform(-1500, 1500, size=(6, 2))
    targets = tuple(
        Target(
            name=f"T{k}",
            beacon=k + 1,
            position=GeoPoint(lat_deg=float(g[0]), lon_deg=float(g[1])),
        )
        for k, g in enumerate(frame.to_geodetic(np.column_stack([xy, np.zeros(6)])))
    )
    tours = (
        GroupTour(group=0, target_order=(0, 1, 2)),
        GroupTour(group=1, target_order=(3, 4, 5)),
    )
    return plan_from_tours(
        Scenario(home=HOME, targets=targets),
        PlanParams(n_uavs=6, method="tdca"),
        tours,
        seed=seed,
    )


@settings(max_examples=10, deadline=None)
@given(st.integers(0, 10_000), st.sampled_from([1.0, 2.0, 3.0]))
def test_the_minimum_holds_for_takeoffs_within_the_tolerance(
    seed: int, tol: float
) -> None:
    """Any vehicle taking off up to the tolerance earlier or later than
    planned, relative to any other: on the checked grid of shifts the pair
    keeps the minimum exactly; between grid points it can lose at most the
    relative speed times half a grid step."""
    p = _random_two_group_plan(seed)
    sf = deconflict(p, plan_timing(p), SafetyParams(takeoff_tolerance_s=tol))
    assert not sf.conflicts
    trs = [
        trajectory(
            p, sf.timing, s, launch_enu=sf.launch_enu[s], altitude_m=sf.altitudes_m[s]
        )
        for s in sorted(sf.altitudes_m)
    ]
    rng = np.random.default_rng(seed)
    grid = np.arange(-tol, tol + 1e-9, SHIFT_STEP_S)
    v_rel = 2 * max(p.params.speed_m_s, p.params.climb_m_s, p.params.descent_m_s)
    for i, a in enumerate(trs):
        for b in trs[i + 1 :]:
            for delta in grid:
                got = closest_approach(a, b.shifted(float(delta)))
                assert got is None or got.distance_m >= 10.0 - 1e-6, (a.sysid, b.sysid)
            for delta in rng.uniform(-tol, tol, 5):
                got = closest_approach(a, b.shifted(float(delta)))
                slack = v_rel * SHIFT_STEP_S / 2
                assert got is None or got.distance_m >= 10.0 - slack - 1e-6


def test_without_a_tolerance_the_stagger_is_tighter() -> None:
    p = _random_two_group_plan(7)
    timing = plan_timing(p)
    loose = deconflict(p, timing, SafetyParams(takeoff_tolerance_s=0.0))
    tight = deconflict(p, timing, SafetyParams(takeoff_tolerance_s=3.0))
    assert not loose.conflicts
    assert not tight.conflicts
    assert max(tight.takeoff_s.values()) > max(loose.takeoff_s.values())
    # Some pair at the plain minimum with no tolerance loses it when a vehicle
    # is 3 s off its slot; with the tolerance none does.
    trs = {
        name: [
            trajectory(
                p,
                sf.timing,
                s,
                launch_enu=sf.launch_enu[s],
                altitude_m=sf.altitudes_m[s],
            )
            for s in sorted(sf.altitudes_m)
        ]
        for name, sf in (("loose", loose), ("tight", tight))
    }

    def worst(ts: list[Trajectory]) -> float:
        best = math.inf
        for i, a in enumerate(ts):
            for b in ts[i + 1 :]:
                for d in np.arange(-3.0, 3.01, 0.25):
                    got = closest_approach(a, b.shifted(float(d)))
                    if got is not None:
                        best = min(best, got.distance_m)
        return best

    assert worst(trs["loose"]) < 10.0 <= worst(trs["tight"]) + 1e-9


def test_the_descent_is_timed_at_the_descent_speed_and_the_climbs_charged() -> None:
    p = _crossing_plan(climb_m_s=4.0, descent_m_s=2.0)
    timing = plan_timing(p)
    assert (timing.climb_m_s, timing.descent_m_s) == (4.0, 2.0)
    sf = deconflict(p, timing, SafetyParams())
    s = 1
    tr = trajectory(
        p, sf.timing, s, launch_enu=sf.launch_enu[s], altitude_m=sf.altitudes_m[s]
    )
    v = sf.timing.vehicle(s)
    top = sf.altitudes_m[s]
    assert tr.times_s[1] - v.takeoff_s == pytest.approx(top / 4.0)
    # The RTL: 5 s loiter, down to 10 m at 2 m/s, then 0.5 m/s to 2 m.
    assert tr.times_s[-1] - v.end_s == pytest.approx(
        5.0 + (top - 10.0) / 2.0 + (10.0 - AIRBORNE_ABOVE_M) / 0.5
    )
    assert tuple(tr.points_enu[-2]) == pytest.approx(
        (*sf.launch_enu[s][:2], sf.launch_enu[s][2] + 10.0)
    )
    # The paper's model has no vertical constant: the hover power over the
    # vertical time, e_p / hover_s x (1/4 + 1/2) / 2 s per metre.
    assert climb_j_per_m(p) == pytest.approx(308.71 / 2.0 * (0.25 + 0.5) / 2)
    assert sf.climb_j_per_m == climb_j_per_m(p)
    # ... plus the loiter and the slow last 10 m, at the same power.
    extra_s = 5.0 + 10.0 / 0.5 - 10.0 / 2.0
    assert landing_extra_j(p, sf.timing, top) == pytest.approx(308.71 / 2.0 * extra_s)

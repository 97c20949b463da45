"""gcs.refine: selection, anchors around the first fixes, the second scenario,
the world, the merge of both sorties' samples, and the summary.

The RSSI of both sorties comes from a forward model written here (pymap3d for
geodesy, eq. 1 spelled out), independent of planner.localize and of sitl.
"""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pymap3d
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from gcs.errors import UsageError
from gcs.export import export_timing
from gcs.journal import Sample
from gcs.localization import locate_flight, render_fixes_csv
from gcs.planning import plan_scenario, safe_record
from gcs.refine import (
    ANCHOR_OFFSET,
    DEFAULT_QUANTILE,
    HOVER_FACTOR,
    FirstFix,
    default_accuracy_m,
    interleaved_orientation,
    locate_merged,
    merge_samples,
    read_first_fixes,
    refine_anchors,
    refine_params,
    refine_scenario,
    refine_summary,
    render_refine_json,
    render_refine_report,
    select_targets,
    sortie_world,
    worst_fifth,
)
from planner.errors import InvalidScenarioError
from planner.geo import LocalFrame
from planner.planfile import PlanRecord
from planner.separation import SafetyParams
from planner.types import (
    GeoPoint,
    LaunchPoint,
    PathLossModel,
    PlanParams,
    Scenario,
    World,
)
from planner.world import world_from_scenario
from planner.worldfile import dump_world, load_world

SAMPLES_PER_HOVER = 10


def _record(scenario: Scenario, params: PlanParams) -> PlanRecord:
    plan = plan_scenario(scenario, params, seed=0, source="test")
    return safe_record(plan, export_timing(plan), SafetyParams(), firmware="ardupilot")


@pytest.fixture(scope="module")
def first(small: Scenario) -> PlanRecord:
    return _record(small, PlanParams(n_uavs=6, time_limit_s=5.0, iterations=20))


@pytest.fixture(scope="module")
def world(first: PlanRecord) -> World:
    return world_from_scenario(
        first.plan.scenario,
        displacement_m=30.0,
        seed=3,
        shadowing_sigma_db=3.0,
        launch_points=first.launch_points,
    )


def synthesise(
    record: PlanRecord, world: World, *, sigma_db: float, seed: int
) -> list[Sample]:
    """Every hover's samples of every beacon in range, eq. 1 + Gaussian dB noise."""
    rng = np.random.default_rng(seed)
    home = record.plan.scenario.home
    radio = world.radio
    out = []
    for k, ((sysid, seq), wp) in enumerate(sorted(record.waypoints.items())):
        for j in range(SAMPLES_PER_HOVER):
            for b in world.beacons:
                e, n, u = pymap3d.geodetic2enu(
                    b.position.lat_deg, b.position.lon_deg,
                    home.alt_m + b.position.alt_m,
                    wp.lat_deg, wp.lon_deg, home.alt_m + wp.alt_m,
                )  # fmt: skip
                d = math.sqrt(e * e + n * n + u * u)
                if d > world.range_m:
                    continue
                rssi = radio.p0_dbm - 10 * radio.exponent * math.log10(d / radio.d0_m)
                out.append(
                    Sample(
                        sysid=sysid, time_boot_ms=10_000 * k + 200 * j,
                        beacon=b.number, rssi_dbm=rssi + float(rng.normal(0, sigma_db)),
                        lat_deg=wp.lat_deg, lon_deg=wp.lon_deg, alt_m=wp.alt_m,
                        seq=seq, target=wp.target, target_index=wp.target_index,
                        anchor=wp.anchor, hover=True, received_s=k + j / 10,
                    )
                )  # fmt: skip
    return out


def fix(name: str, beacon: int, error_m: float, *, ok: bool = True) -> FirstFix:
    return FirstFix(
        name=name,
        beacon=beacon,
        position=GeoPoint(lat_deg=47.4, lon_deg=8.55) if ok else None,
        error_m=error_m if ok else math.nan,
        status="ok" if ok else "too-few-measurements",
    )


# -- selection ---------------------------------------------------------------------


def test_default_threshold_is_the_first_quartile_of_the_located() -> None:
    fixes = [fix("A", 1, 10.0), fix("B", 2, 30.0), fix("C", 3, 20.0)]
    fixes.append(fix("D", 4, 0.0, ok=False))
    assert DEFAULT_QUANTILE == 0.25
    assert default_accuracy_m(fixes) == pytest.approx(15.0)  # linear, 10..20
    assert default_accuracy_m([fix("D", 4, 0.0, ok=False)]) is None


def test_selection_takes_errors_above_the_threshold_and_the_unlocated() -> None:
    fixes = [
        fix("A", 1, 10.0),
        fix("B", 2, 30.0),
        fix("C", 3, 20.0),
        fix("D", 4, 0.0, ok=False),
        replace(fix("E", 5, 1.0), error_m=math.nan),  # located, no estimate
    ]
    assert select_targets(fixes, 20.0) == ("B", "D", "E")
    assert select_targets(fixes, 9.0) == ("A", "B", "C", "D", "E")
    assert select_targets(fixes, 1e9) == ("D", "E")


def test_a_noise_free_first_sortie_selects_nothing_by_default() -> None:
    fixes = [fix(n, i, 0.0) for i, n in enumerate("ABC", start=1)]
    accuracy = default_accuracy_m(fixes)
    assert accuracy == 0.0
    assert select_targets(fixes, accuracy) == ()


@given(st.lists(st.floats(0.0, 500.0), min_size=1, max_size=40, unique=True))
@example([0.0, 1.0, 5e-324])  # the quartile between two radii a subnormal apart
def test_the_default_selects_the_worse_three_quarters(errors: list[float]) -> None:
    fixes = [fix(f"T{i}", i + 1, e) for i, e in enumerate(errors)]
    accuracy = default_accuracy_m(fixes)
    assert accuracy is not None
    chosen = select_targets(fixes, accuracy)
    n = len(errors)
    assert len(chosen) == n - 1 - math.floor(0.25 * (n - 1))
    worst = sorted(errors)[-1]
    assert n == 1 or f"T{errors.index(worst)}" in chosen


def test_worst_fifth_rounds_up_and_skips_unknown() -> None:
    before = {f"T{i}": float(i) for i in range(11)} | {"X": math.nan}
    assert worst_fifth(before) == ("T10", "T9", "T8")  # ceil(11 / 5)
    assert worst_fifth({"A": 1.0}) == ("A",)
    assert worst_fifth({}) == ()


# -- reading the first fixes ----------------------------------------------------------


def test_read_first_fixes_round_trips_locate(
    tmp_path: Path, first: PlanRecord, world: World
) -> None:
    samples = synthesise(first, world, sigma_db=3.0, seed=1)
    result = locate_flight(first, samples, radio=world.radio, world=world)
    path = tmp_path / "fixes.csv"
    path.write_text(render_fixes_csv(result.targets))
    fixes = read_first_fixes(path, first.plan.scenario)
    assert [f.name for f in fixes] == [t.name for t in first.plan.scenario.targets]
    for f, r in zip(fixes, result.targets, strict=True):
        assert f.located
        assert f.error_m == pytest.approx(r.fix.error_m, abs=1e-3)
        assert f.samples == r.fix.samples
        assert f.position is not None
        assert r.position is not None
        assert f.position.lat_deg == pytest.approx(r.position.lat_deg, abs=1e-9)


def test_read_first_fixes_errors(tmp_path: Path, first: PlanRecord) -> None:
    path = tmp_path / "fixes.csv"
    with pytest.raises(UsageError, match="gcs locate"):
        read_first_fixes(path, first.plan.scenario)
    path.write_text("name,beacon\nT01,1\n")
    with pytest.raises(UsageError, match="no column lat_deg"):
        read_first_fixes(path, first.plan.scenario)
    header = "name,beacon,lat_deg,lon_deg,alt_m,error_m,status\n"
    path.write_text(header + "T01,x,47.4,8.5,0,3,ok\n")
    with pytest.raises(UsageError, match=r"fixes.csv:2: bad fixes row"):
        read_first_fixes(path, first.plan.scenario)
    path.write_text(header + "T01,1,47.4\n")  # a short row
    with pytest.raises(UsageError, match=r"fixes.csv:2: bad fixes row"):
        read_first_fixes(path, first.plan.scenario)
    path.write_text(header + "T01,1,47.4,8.5,0,-3,ok\n")
    with pytest.raises(UsageError, match=r"fixes.csv:2: bad fixes row"):
        read_first_fixes(path, first.plan.scenario)
    path.write_text(header + "T01,1,47.4,8.5,0,3,ok\n")
    with pytest.raises(UsageError, match="no fix of target"):
        read_first_fixes(path, first.plan.scenario)


# -- anchors around the fixes ---------------------------------------------------------


@settings(max_examples=50, deadline=None)
@given(st.floats(0.0, 2 * math.pi), st.floats(20.0, 300.0))
def test_interleaved_orientation_turns_a_centred_triangle_by_60_degrees(
    phi: float, radius: float
) -> None:
    ang = phi + np.array([0, 2, 4]) * np.pi / 3
    old = radius * np.column_stack([np.cos(ang), np.sin(ang)])
    theta = interleaved_orientation(np.zeros(2), old)
    assert 0.0 <= theta < 2 * math.pi / 3
    new = theta + np.array([0, 2, 4]) * np.pi / 3
    gaps = np.abs(np.angle(np.exp(1j * (new[:, None] - ang[None, :]))))
    # a hexagon: every new direction 60 degrees from its neighbours (grid 0.5 deg)
    assert gaps.min() == pytest.approx(math.pi / 3, abs=math.radians(0.5))


def test_refine_anchors_are_on_the_circle_120_degrees_apart() -> None:
    home = GeoPoint(lat_deg=47.397742, lon_deg=8.545594, alt_m=488.0)
    frame = LocalFrame(home)
    center = GeoPoint(lat_deg=47.41, lon_deg=8.56, alt_m=3.0)
    anchors = refine_anchors(
        center, frame=frame, home_alt_m=home.alt_m, radius_m=100.0, theta_rad=0.3
    )
    c = frame.to_enu([center.lat_deg, center.lon_deg, home.alt_m + 3.0])
    angles = []
    for a in anchors:
        assert a.alt_m == 3.0
        p = frame.to_enu([a.lat_deg, a.lon_deg, home.alt_m + 3.0])
        assert math.hypot(p[0] - c[0], p[1] - c[1]) == pytest.approx(100.0, abs=0.01)
        angles.append(math.atan2(p[1] - c[1], p[0] - c[0]))
    assert angles[0] == pytest.approx(0.3, abs=1e-4)
    steps = np.diff(np.unwrap(angles))
    assert steps == pytest.approx([2 * math.pi / 3] * 2, abs=1e-4)


def test_refine_scenario_keeps_names_and_beacons_and_centres_on_the_fixes(
    small: Scenario, first: PlanRecord
) -> None:
    fixes = [
        FirstFix(
            name=t.name,
            beacon=t.beacon,
            position=GeoPoint(
                lat_deg=t.position.lat_deg + 2e-4, lon_deg=t.position.lon_deg
            ),
            error_m=10.0,
            status="ok",
        )
        for t in small.targets
    ]
    fixes[4] = replace(fixes[4], position=None, error_m=math.nan, status="x")
    names = (small.targets[1].name, small.targets[4].name)
    s2 = refine_scenario(first, fixes, names, radius_m=80.0, n_uavs=6)
    assert [t.name for t in s2.targets] == list(names)
    assert [t.beacon for t in s2.targets] == [2, 5]
    assert s2.home == small.home
    assert s2.targets[0].position.lat_deg == pytest.approx(
        small.targets[1].position.lat_deg + 2e-4
    )
    assert s2.targets[1].position == small.targets[4].position  # not located
    frame = first.frame
    for t in s2.targets:
        assert len(t.anchors) == 3
        c = frame.point_to_enu(t.position)
        for a in t.anchors:
            p = frame.point_to_enu(a)
            assert math.hypot(p[0] - c[0], p[1] - c[1]) == pytest.approx(80, abs=0.01)


def test_refine_params_follow_the_first_plan() -> None:
    p1 = PlanParams(n_uavs=12, hover_s=2.0, anchor_radius_m=120.0, altitude_m=80.0)
    p2 = refine_params(p1, targets=2)
    assert p2.n_uavs == 6  # at most 3 per target
    assert p2.altitude_m == 80.0
    assert p2.anchor_radius_m == 120.0
    assert p2.hover_s == HOVER_FACTOR * 2.0
    # the same hover power: e_p scales with the hover time
    assert p2.energy.measure_j / p2.hover_s == pytest.approx(
        p1.energy.measure_j / p1.hover_s
    )
    p3 = refine_params(p1, targets=30, hover_s=2.0, anchor_radius_m=50.0)
    assert p3.n_uavs == 12
    assert p3.hover_s == 2.0
    assert p3.anchor_radius_m == 50.0
    assert p3.energy == p1.energy
    with pytest.raises(InvalidScenarioError, match="multiple of 3"):
        refine_params(p1, targets=3, n_uavs=4)


def test_sortie_world_keeps_everything_but_the_launch_points_and_the_sortie(
    world: World,
) -> None:
    realistic = replace(world, fading_sigma_db=2.0, shadowing_corr_m=30.0)
    launch = {1: GeoPoint(lat_deg=47.3978, lon_deg=8.5456, alt_m=0.0)}
    second = sortie_world(realistic, launch)
    assert second.launch == (LaunchPoint(sysid=1, position=launch[1]),)
    # the next sortie: the same place, fresh per-sample noise
    assert second.sortie == 1
    assert replace(second, launch=realistic.launch, sortie=0) == realistic
    assert sortie_world(second, launch).sortie == 2
    # what the second sortie's simulator reads back is that world
    text = dump_world(second)
    assert load_world(text) == second
    assert json.loads(text)["sortie"] == 1


# -- merge ----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def sorties(
    first: PlanRecord, world: World
) -> tuple[PlanRecord, list[Sample], PlanRecord, list[Sample], tuple[str, ...]]:
    s1 = synthesise(first, world, sigma_db=3.0, seed=1)
    located = locate_flight(first, s1, radio=world.radio, world=world)
    fixes = [
        FirstFix(
            name=r.name,
            beacon=r.beacon,
            position=r.position,
            error_m=r.fix.error_m,
            status=r.fix.status,
            samples=r.fix.samples,
        )
        for r in located.targets
    ]
    names = select_targets(fixes, default_accuracy_m(fixes) or 0.0)
    params = refine_params(first.plan.params, targets=len(names))
    s2_scenario = refine_scenario(
        first, fixes, names, radius_m=params.anchor_radius_m, n_uavs=params.n_uavs
    )
    second = _record(s2_scenario, params)
    s2 = synthesise(second, world, sigma_db=3.0, seed=2)
    return first, s1, second, s2, names


def test_merge_attributes_the_second_sortie_through_the_first_plan(
    sorties: tuple[PlanRecord, list[Sample], PlanRecord, list[Sample], tuple[str, ...]],
) -> None:
    first, s1, second, s2, _names = sorties
    merged = merge_samples(first, s1, second, s2)
    assert merged[: len(s1)] == tuple(s1)
    index1 = {t.name: i for i, t in enumerate(first.plan.scenario.targets)}
    for before, after in zip(s2, merged[len(s1) :], strict=True):
        assert before.target is not None
        assert before.anchor is not None
        assert after.target_index == index1[before.target]
        assert after.anchor == before.anchor + ANCHOR_OFFSET
        assert (after.beacon, after.rssi_dbm, after.lat_deg) == (
            before.beacon,
            before.rssi_dbm,
            before.lat_deg,
        )
    unattributed = replace(s2[0], target_index=None, anchor=None, hover=False)
    assert merge_samples(first, [], second, [unattributed]) == (unattributed,)
    # the other way round the "second" plan has targets the "first" lacks
    with pytest.raises(UsageError, match="is not the first's"):
        merge_samples(second, [], first, [])


def test_merged_fix_uses_all_six_hovers_and_is_tighter(
    sorties: tuple[PlanRecord, list[Sample], PlanRecord, list[Sample], tuple[str, ...]],
    world: World,
) -> None:
    first, s1, second, s2, names = sorties
    assert names, "the default selects some targets"
    before = locate_flight(first, s1, radio=world.radio, world=world)
    after = locate_merged(first, s1, second, s2, radio=world.radio, world=world)
    b = {r.name: r for r in before.targets}
    for r in after.targets:
        if r.name in names:
            assert sorted(h.anchor for h in r.fix.hovers) == [0, 1, 2, 3, 4, 5]
            assert r.fix.samples > b[r.name].fix.samples
            assert r.fix.error_m < b[r.name].fix.error_m
        else:
            assert sorted(h.anchor for h in r.fix.hovers) == [0, 1, 2]
            assert r.fix.samples == b[r.name].fix.samples


def test_summary_reports_energy_and_before_after(
    sorties: tuple[PlanRecord, list[Sample], PlanRecord, list[Sample], tuple[str, ...]],
    world: World,
) -> None:
    first, s1, second, s2, names = sorties
    before = locate_flight(first, s1, radio=world.radio, world=world)
    fixes = [
        FirstFix(
            name=r.name,
            beacon=r.beacon,
            position=r.position,
            error_m=r.fix.error_m,
            status=r.fix.status,
            samples=r.fix.samples,
        )
        for r in before.targets
    ]
    after = locate_merged(first, s1, second, s2, radio=world.radio, world=world)
    planned = second.planned_energy_j
    flown = {s: 1.05 * e for s, e in planned.items()}
    summary = refine_summary(
        first_dir=Path("out"),
        record=first,
        fixes=fixes,
        refined=names,
        accuracy_m=12.0,
        accuracy_rule="test",
        after=after.targets,
        world=world,
        planned_j=planned,
        flown_j=flown,
    )
    assert [v.sysid for v in summary.vehicles] == sorted(planned)
    assert all(v.flown_j == pytest.approx(1.05 * v.planned_j) for v in summary.vehicles)
    assert all(
        v.first_planned_j == first.planned_energy_j[v.sysid] for v in summary.vehicles
    )
    assert len(summary.worst_names) == math.ceil(len(first.plan.scenario.targets) / 5)
    for c in summary.targets:
        assert c.refined == (c.name in names)
        assert math.isfinite(c.before_truth_m)
        assert math.isfinite(c.after_truth_m)
        if not c.refined:
            assert c.after_samples == c.before_samples
    doc = json.loads(render_refine_json(summary))
    assert doc["format"] == "uav-trilat-refine"
    assert doc["refined"] == list(names)
    assert doc["truth"]["worst_fifth_cut"] == pytest.approx(summary.worst_cut, abs=1e-3)
    md = render_refine_report(summary)
    assert "Extra energy per vehicle" in md
    assert "worst fifth" in md
    text = render_refine_report(summary, text=True)
    assert all(n in text for n in names)


def test_summary_without_a_world_has_no_truth(
    sorties: tuple[PlanRecord, list[Sample], PlanRecord, list[Sample], tuple[str, ...]],
) -> None:
    first, s1, second, s2, names = sorties
    radio = PathLossModel()
    after = locate_merged(first, s1, second, s2, radio=radio, world=None)
    fixes = [
        FirstFix(name=r.name, beacon=r.beacon, position=r.position,
                 error_m=r.fix.error_m, status=r.fix.status,
                 samples=r.fix.samples)
        for r in after.targets
    ]  # fmt: skip
    summary = refine_summary(
        first_dir=Path("out"),
        record=first,
        fixes=fixes,
        refined=names,
        accuracy_m=1.0,
        accuracy_rule="test",
        after=after.targets,
        world=None,
        planned_j=second.planned_energy_j,
        flown_j={},
    )
    assert summary.worst_names == ()
    assert math.isnan(summary.worst_cut)
    assert json.loads(render_refine_json(summary))["truth"] is None
    assert all(math.isnan(v.flown_j) for v in summary.vehicles)

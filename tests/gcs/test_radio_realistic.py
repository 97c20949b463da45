"""``--radio realistic`` on the gcs side: world.json, locating, predicted accuracy."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import pymap3d
import pytest

from gcs.cli import main
from gcs.errors import UsageError
from gcs.journal import Sample
from gcs.localization import locate_flight, radio_model, truth_errors_m
from gcs.report import accuracy_rows, accuracy_summary
from gcs.world_files import world_files
from planner.io import read_scenario
from planner.planfile import PlanRecord
from planner.solve import plan as solve
from planner.types import PlanParams, World
from planner.world import radio_preset, with_radio, world_from_scenario
from planner.worldfile import load_world
from tests.conftest import MISSIONS
from tests.gcs.test_localization import flight_samples


@pytest.fixture(scope="module")
def record() -> PlanRecord:
    path = MISSIONS / "small.csv"
    scenario = read_scenario(path.read_bytes(), source=str(path))
    return PlanRecord.from_plan(solve(scenario, PlanParams(n_uavs=6), seed=0))


def test_world_files_writes_the_preset(record: PlanRecord) -> None:
    files = world_files(record.plan, world=True, radio="realistic", world_seed=4)
    world = load_world(files["world.json"].decode())
    p = radio_preset("realistic")
    assert world.realistic
    assert world.shadowing_corr_m == p.shadowing_corr_m
    assert world.shadowing_sigma_db == p.shadowing_sigma_db
    assert world.exponent_sigma == p.exponent_sigma
    # --shadowing-db replaces the preset's sigma, keeps the rest.
    files = world_files(record.plan, world=True, radio="realistic", shadowing_db=2.5)
    world = load_world(files["world.json"].decode())
    assert world.shadowing_sigma_db == 2.5
    assert world.fading_sigma_db == p.fading_sigma_db
    # exact: no realism, and the original bytes.
    plain = world_files(record.plan, world=True)["world.json"].decode()
    assert "shadowing_corr_m" not in plain
    with pytest.raises(UsageError, match="add --world"):
        world_files(record.plan, world=False, radio="realistic")
    with pytest.raises(UsageError, match="--radio"):
        world_files(record.plan, world=True, radio="bogus")


def test_plan_cli_writes_a_realistic_world_and_predicts_accuracy(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    code = main(
        [
            "plan",
            str(MISSIONS / "small.csv"),
            "--uavs",
            "6",
            "--out",
            str(out),
            "--world",
            "--radio",
            "realistic",
        ]
    )
    assert code == 0
    text = capsys.readouterr().out
    assert (
        "predicted 1-sigma error (CRLB at the cruise layers, --radio realistic" in text
    )
    doc = json.loads((out / "world.json").read_text())
    assert doc["shadowing_corr_m"] == radio_preset("realistic").shadowing_corr_m
    report = (out / "report.md").read_text()
    assert "## Predicted localization accuracy" in report


def test_accuracy_rows_one_per_target(record: PlanRecord) -> None:
    rows = accuracy_rows(record.plan, heights_m=record.hover_heights_m)
    assert [r[0] for r in rows] == [t.name for t in record.plan.scenario.targets]
    assert all(0 < float(r[1]) < 200 for r in rows)
    assert "median" in accuracy_summary(record.plan, heights_m=None)
    # at the cruise layers (above --altitude for all but the lowest), the
    # slant ranges are longer: never a smaller predicted error
    flat = accuracy_rows(record.plan, heights_m=None)
    assert all(
        float(a[1]) >= float(b[1]) - 0.05 for a, b in zip(rows, flat, strict=True)
    )


def test_realistic_world_is_located_with_its_own_model(record: PlanRecord) -> None:
    """Exact eq. 1 samples located under a realistic world: the matched
    estimator (covariance from the radio model, not from the scatter, which
    is 0 here) still puts every target within 0.5 m, and claims a 1-sigma
    error of the size the bound predicts."""
    world = with_radio(
        world_from_scenario(record.plan.scenario, displacement_m=7.0, seed=3),
        "realistic",
    )
    exact = replace(world, shadowing_sigma_db=0.0)
    samples = flight_samples(record, exact)
    result = locate_flight(record, samples, radio=radio_model(world), world=world)
    assert result.failed == ()
    errors = truth_errors_m(
        result.targets, world, record.plan.scenario.home, frame=record.frame
    )
    assert max(errors.values()) < 0.5
    claimed = [r.fix.error_m for r in result.targets]
    assert all(10.0 < e < 100.0 for e in claimed), claimed


def test_iid_world_keeps_the_old_estimator(record: PlanRecord) -> None:
    world: World = world_from_scenario(
        record.plan.scenario, displacement_m=7.0, seed=3, shadowing_sigma_db=0.0
    )
    samples = flight_samples(record, world)
    result = locate_flight(record, samples, radio=radio_model(world), world=world)
    # No scatter and no model: the i.i.d. estimate is exact, its claim 0.
    assert all(
        r.fix.error_m == 0.0 or math.isnan(r.fix.error_m) for r in result.targets
    )


def all_beacon_samples(record: PlanRecord, world: World) -> list[Sample]:
    """Exact eq. 1 samples of *every* beacon at every hover, attributed to the
    hover's own target (what the payload sends: every beacon it hears)."""
    home = record.plan.scenario.home
    radio = world.radio
    out = []
    for (sysid, seq), w in sorted(record.waypoints.items()):
        for b in world.beacons:
            p = b.position
            e, n, u = pymap3d.geodetic2enu(
                p.lat_deg, p.lon_deg, home.alt_m + p.alt_m,
                w.lat_deg, w.lon_deg, home.alt_m + w.alt_m,
            )  # fmt: skip
            d = max(math.sqrt(e * e + n * n + u * u), radio.d0_m)
            dbm = radio.p0_dbm - 10.0 * radio.exponent * math.log10(d / radio.d0_m)
            for j in range(3):
                out.append(
                    Sample(
                        sysid=sysid, time_boot_ms=1000 * seq + 100 * j,
                        beacon=b.number, rssi_dbm=dbm, lat_deg=w.lat_deg,
                        lon_deg=w.lon_deg, alt_m=w.alt_m, seq=seq, target=w.target,
                        target_index=w.target_index, anchor=w.anchor, hover=True,
                        received_s=0.0,
                    )
                )  # fmt: skip
    return out


def test_matched_estimator_uses_the_other_targets_hovers(record: PlanRecord) -> None:
    world = with_radio(
        world_from_scenario(record.plan.scenario, displacement_m=7.0, seed=3),
        "realistic",
    )
    samples = all_beacon_samples(record, replace(world, shadowing_sigma_db=0.0))
    result = locate_flight(record, samples, radio=radio_model(world), world=world)
    assert result.failed == ()
    # Every beacon is heard at all 24 hovers of small.csv, well above the floor.
    assert all(len(r.fix.hovers) > 3 for r in result.targets)
    assert sum(r.unused_samples for r in result.targets) == 0
    errors = truth_errors_m(
        result.targets, world, record.plan.scenario.home, frame=record.frame
    )
    assert max(errors.values()) < 0.5
    own_only = locate_flight(
        record,
        [
            s
            for s in samples
            if s.beacon == record.plan.scenario.targets[s.target_index].beacon
        ],
        radio=radio_model(world),
        world=world,
    )
    # More positions: a smaller claimed error for every target.
    for a, b in zip(result.targets, own_only.targets, strict=True):
        assert a.fix.error_m < b.fix.error_m
    # The i.i.d. estimator (no realistic world) keeps them unused.
    plain = locate_flight(record, samples, radio=radio_model(world))
    assert all(len(r.fix.hovers) == 3 for r in plain.targets)
    assert sum(r.unused_samples for r in plain.targets) > 0


def test_foreign_hovers_near_the_floor_are_left_out(record: PlanRecord) -> None:
    world = with_radio(
        world_from_scenario(record.plan.scenario, displacement_m=7.0, seed=3),
        "realistic",
    )
    # A floor just below the strongest foreign hover: none is clear of it.
    samples = all_beacon_samples(record, replace(world, shadowing_sigma_db=0.0))
    high = replace(world, sensitivity_dbm=-60.0)
    result = locate_flight(record, samples, radio=radio_model(world), world=high)
    assert all(len(r.fix.hovers) == 3 for r in result.targets)

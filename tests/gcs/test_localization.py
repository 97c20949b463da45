"""The typed library under the thin commands, called without argparse:
gcs.localization (``gcs locate``), gcs.export.reexport / export_timing
(``gcs export``, ``gcs plan --sync``), gcs.world_files (``gcs plan --world``)
and gcs.params.resolve_params (flags + ``--config`` + defaults).

The RSSI here is eq. 1 spelled out on pymap3d's geodesy, independent of
planner.localize, as in tests/gcs/test_locate_command.py.
"""

from __future__ import annotations

import csv
import io
import json
import math
from dataclasses import replace
from pathlib import Path

import pymap3d
import pytest

from gcs.errors import UsageError
from gcs.export import export_timing, reexport
from gcs.journal import Sample
from gcs.localization import (
    FIXES_COLUMNS,
    FIXES_FILES,
    find_world,
    locate_flight,
    radio_model,
    truth_errors_m,
    write_fixes,
)
from gcs.params import config_text, resolve_params
from gcs.world_files import world_files
from planner.errors import InvalidScenarioError
from planner.io import read_scenario
from planner.planfile import PlanRecord
from planner.solve import plan as solve
from planner.timing import plan_timing, synchronise
from planner.types import PathLossModel, PlanParams, World
from planner.world import world_from_scenario
from planner.worldfile import dump_world, load_world
from tests.conftest import MISSIONS

SAMPLES_PER_HOVER = 5


@pytest.fixture(scope="module")
def record() -> PlanRecord:
    path = MISSIONS / "small.csv"
    scenario = read_scenario(path.read_bytes(), source=str(path))
    plan = solve(scenario, PlanParams(n_uavs=6, method="tdca"), seed=0)
    return PlanRecord.from_plan(plan)


@pytest.fixture(scope="module")
def world(record: PlanRecord) -> World:
    return world_from_scenario(record.plan.scenario, displacement_m=7.0, seed=3)


def flight_samples(record: PlanRecord, world: World) -> list[Sample]:
    """Exact eq. 1 samples of each hover's own beacon, from the world's truth."""
    home = record.plan.scenario.home
    radio = world.radio
    beacon = {b.number: b.position for b in world.beacons}
    targets = record.plan.scenario.targets
    out = []
    for (sysid, seq), w in sorted(record.waypoints.items()):
        t = targets[w.target_index]
        b = beacon[t.beacon]
        e, n, u = pymap3d.geodetic2enu(
            b.lat_deg, b.lon_deg, home.alt_m + b.alt_m,
            w.lat_deg, w.lon_deg, home.alt_m + w.alt_m,
        )  # fmt: skip
        d = max(math.sqrt(e * e + n * n + u * u), radio.d0_m)
        dbm = radio.p0_dbm - 10.0 * radio.exponent * math.log10(d / radio.d0_m)
        for j in range(SAMPLES_PER_HOVER):
            out.append(
                Sample(
                    sysid=sysid, time_boot_ms=1000 * seq + 100 * j, beacon=t.beacon,
                    rssi_dbm=dbm, lat_deg=w.lat_deg, lon_deg=w.lon_deg,
                    alt_m=w.alt_m, seq=seq, target=w.target,
                    target_index=w.target_index, anchor=w.anchor, hover=True,
                    received_s=0.0,
                )
            )  # fmt: skip
    return out


# -- gcs.localization -----------------------------------------------------------


def test_locate_flight_finds_every_target_of_a_noise_free_flight(
    record: PlanRecord, world: World
) -> None:
    samples = flight_samples(record, world)
    noise = replace(samples[0], time_boot_ms=1, hover=False, rssi_dbm=-150.0)
    result = locate_flight(
        record, [*samples, noise], radio=radio_model(world), world=world
    )
    assert result.failed == ()
    names = [t.name for t in record.plan.scenario.targets]
    assert [r.name for r in result.targets] == names
    assert result.truth is not None
    assert set(result.truth) == set(names)
    assert all(r.fix.samples == 3 * SAMPLES_PER_HOVER for r in result.targets)
    assert sum(r.unused_samples for r in result.targets) == 1  # the transit one
    errors = truth_errors_m(
        result.targets, world, record.plan.scenario.home, frame=record.frame
    )
    assert max(errors.values()) < 0.5, errors


def test_locate_flight_reports_a_target_missing_a_hover(
    record: PlanRecord, world: World
) -> None:
    first = record.plan.scenario.targets[0]
    samples = [
        s
        for s in flight_samples(record, world)
        if not (s.beacon == first.beacon and s.anchor == 0)
    ]
    result = locate_flight(record, samples, radio=radio_model(world))
    assert result.failed == (first.name,)
    assert result.truth is None
    assert result.targets[0].position is None


def test_locate_flight_refuses_a_negative_sigma(record: PlanRecord) -> None:
    with pytest.raises(UsageError, match=r"--sigma-db must be >= 0, got -1.0"):
        locate_flight(record, [], radio=PathLossModel(), sigma_db=-1.0)


def test_write_fixes_writes_the_three_files(
    tmp_path: Path, record: PlanRecord, world: World
) -> None:
    result = locate_flight(
        record, flight_samples(record, world), radio=radio_model(world), world=world
    )
    paths = write_fixes(tmp_path, result)
    assert paths == tuple(tmp_path / name for name in FIXES_FILES)
    rows = list(csv.reader(io.StringIO((tmp_path / "fixes.csv").read_text())))
    assert tuple(rows[0]) == FIXES_COLUMNS
    assert len(rows) == 1 + len(record.plan.scenario.targets)
    doc = json.loads((tmp_path / "fixes.geojson").read_text())
    assert len(doc["features"]) == len(record.plan.scenario.targets)
    assert (tmp_path / "fixes.png").read_bytes().startswith(b"\x89PNG")


def test_radio_model_is_the_worlds_with_overrides(world: World) -> None:
    assert radio_model(None) == PathLossModel()
    assert radio_model(world) == world.radio
    got = radio_model(world, exponent=3.0)
    assert (got.p0_dbm, got.d0_m, got.exponent) == (
        world.radio.p0_dbm,
        world.radio.d0_m,
        3.0,
    )


def test_find_world(tmp_path: Path) -> None:
    given = tmp_path / "elsewhere.json"
    assert find_world(tmp_path) is None
    assert find_world(tmp_path, given) == given
    (tmp_path / "world.json").write_text("{}")
    assert find_world(tmp_path) == tmp_path / "world.json"
    assert find_world(tmp_path, given) == given


# -- gcs.world_files --------------------------------------------------------------


def test_world_files_with_typed_arguments(record: PlanRecord) -> None:
    plan = record.plan
    assert world_files(plan, world=False) == {}
    with pytest.raises(UsageError, match=r"describe world\.json; add --world"):
        world_files(plan, world=False, truth_offset_m=5.0)
    with pytest.raises(UsageError, match="--shadowing-db must be >= 0 dB"):
        world_files(plan, world=True, shadowing_db=-1.0)
    files = world_files(
        plan, world=True, truth_offset_m=7.0, shadowing_db=2.0, world_seed=3
    )
    want = world_from_scenario(
        plan.scenario, displacement_m=7.0, seed=3, shadowing_sigma_db=2.0
    )
    assert files == {"world.json": dump_world(want).encode("utf-8")}
    assert load_world(files["world.json"].decode()).seed == 3


# -- gcs.export -------------------------------------------------------------------


def test_reexport_keeps_or_rederives_the_record(record: PlanRecord) -> None:
    assert reexport(record) is record
    assert reexport(record, firmware=record.firmware, sync=False) is record
    px4 = reexport(record, firmware="px4")
    assert px4.firmware == "px4"
    assert px4.timing is record.timing
    synced = reexport(record, sync=True)
    assert synced.firmware == record.firmware
    assert synced.timing.max_spread_s == 0.0
    assert reexport(synced, sync=True, max_spread_s=0.0) is synced
    with pytest.raises(UsageError, match="--max-spread-s applies only with --sync"):
        reexport(record, max_spread_s=5.0)


def test_export_timing(record: PlanRecord) -> None:
    plan = record.plan
    assert export_timing(plan).spread_s == plan_timing(plan).spread_s
    assert export_timing(plan).max_spread_s is None
    got = export_timing(plan, sync=True, max_spread_s=4.0)
    assert got.max_spread_s == 4.0
    assert got.spread_s == synchronise(plan, max_spread_s=4.0).spread_s


# -- gcs.params -------------------------------------------------------------------


def test_resolve_params_given_then_config_then_defaults(tmp_path: Path) -> None:
    toml = tmp_path / "mission.toml"
    toml.write_text(
        config_text({"uavs": 9, "e-mo": 20.0, "home": "47.1,8.2,400"}, header="t")
    )
    params, seed, home = resolve_params({"uavs": 12, "e-p": None}, config=toml)
    assert params.n_uavs == 12  # given beats the file
    assert params.energy.move_j_per_m == 20.0  # the file beats the default
    assert params.energy.measure_j == PlanParams().energy.measure_j  # None: default
    assert seed == 0
    assert home is not None
    assert (home.lat_deg, home.alt_m) == (47.1, 400.0)
    assert resolve_params({}) == (PlanParams(), 0, None)
    with pytest.raises(InvalidScenarioError, match="--seed -1 must be >= 0"):
        resolve_params({"seed": -1})

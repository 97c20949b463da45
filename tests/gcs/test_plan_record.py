"""The one plan.json reader of the gcs (gcs.plan_files) and what is built on it:
the flight's view (gcs.flight.FlightPlan) and `gcs run`'s record in memory."""

from __future__ import annotations

from pathlib import Path

import pytest

from gcs.cli import build_parser, main
from gcs.commands import run as run_command
from gcs.errors import UsageError
from gcs.flight import WaypointInfo, load_flight_plan
from gcs.plan_files import read_plan_file
from planner.mission import PX4_ACCEPTANCE_M
from planner.planfile import dump_record
from planner.types import MeasurementWaypoint
from tests.conftest import MISSIONS

SMALL = ["plan", str(MISSIONS / "small.csv"), "--uavs", "6", "--method", "tdca"]


@pytest.fixture(scope="module")
def synced(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("synced")
    assert main([*SMALL, "--sync", "--firmware", "px4", "--out", str(out)]) == 0
    return out


def test_missing_plan_names_the_command_that_writes_it(tmp_path: Path) -> None:
    with pytest.raises(UsageError) as info:
        read_plan_file(tmp_path)
    assert str(info.value) == (
        f"{tmp_path / 'plan.json'}: no such file; "
        f"run 'gcs plan CSV --out {tmp_path}' first"
    )


def test_unreadable_plans_are_usage_errors(tmp_path: Path) -> None:
    path = tmp_path / "plan.json"
    path.write_bytes(b'{"format": "\xff"}')
    with pytest.raises(UsageError, match=r"plan\.json:\d+: not UTF-8 text"):
        read_plan_file(tmp_path)
    path.write_text("{\n  nope\n", encoding="utf-8")
    with pytest.raises(UsageError, match=r"plan\.json:2:3: not valid JSON"):
        read_plan_file(path)  # the file itself works too
    path.write_text('{"format": "uav-trilat-plan", "version": 1}', encoding="utf-8")
    with pytest.raises(UsageError, match=r"\$\.parameters: missing"):
        read_plan_file(tmp_path)


def test_flight_plan_is_a_view_of_the_record(synced: Path) -> None:
    record = read_plan_file(synced)
    fp = load_flight_plan(synced)
    assert WaypointInfo is MeasurementWaypoint
    assert fp.path == synced / "plan.json"
    assert fp.firmware == record.firmware == "px4"
    assert dump_record(fp.record) == (synced / "plan.json").read_text()
    assert dict(fp.waypoints) == dict(record.waypoints)
    assert fp.missions == {m.sysid: m for m in record.missions}
    assert dict(fp.planned_energy_j) == record.planned_energy_j
    assert fp.sysids == (1, 2, 3, 4, 5, 6)
    # --sync holds are what plan.json records, in the waypoints and missions
    padded = [w for w in fp.waypoints.values() if w.hold_s > record.timing.hover_s]
    assert padded
    lead = PX4_ACCEPTANCE_M / fp.plan.params.speed_m_s  # PX4 holds from 2 m out
    for (sysid, seq), w in fp.waypoints.items():
        assert fp.missions[sysid].items[seq].param1 == w.hold_s + lead
    extra = record.timing.extra_hover_j
    assert any(extra.values())
    # With the safety measures the planned energy is the separated flight's:
    # from its own launch point, its climb to its layer charged (issue 13).
    assert record.safety is not None
    for r in fp.plan.routes:
        assert fp.planned_energy_j[r.sysid] == record.safety.energy_j[r.sysid]
        assert fp.planned_energy_j[r.sysid] > r.energy_j + extra[r.sysid]


@pytest.mark.parametrize("flags", [(), ("--sync", "--firmware", "px4")])
def test_run_keeps_the_record_it_wrote(tmp_path: Path, flags: tuple[str, ...]) -> None:
    """`gcs run` flies and locates the record it planned, equal to the file."""
    argv = ["run", *SMALL[1:], "--out", str(tmp_path), *flags]
    args = build_parser(argv).parse_args(argv)
    record, world = run_command._write_plan(args)
    assert world == tmp_path / "world.json"
    assert world.is_file()
    assert dump_record(record) == (tmp_path / "plan.json").read_text()
    assert record.firmware == ("px4" if flags else "ardupilot")
    assert (record.timing.max_spread_s is not None) == bool(flags)

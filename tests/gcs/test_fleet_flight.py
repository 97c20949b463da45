"""gcs.fleet_flight's options and files, and the commands' stderr (gcs.live_view).

Flights themselves (fly, run_mission) run in memory in test_memory_link.py.
"""

from __future__ import annotations

import errno
import io
import math
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from gcs.cli import build_parser, main
from gcs.commands.fly import flight_options
from gcs.errors import UsageError
from gcs.fleet_flight import (
    DEFAULT_OPTIONS,
    FlightFiles,
    FlightOptions,
    FlightOptionsError,
    open_flight,
)
from gcs.flight import FlightPlan, load_flight_plan
from gcs.folder_lock import hold_folder
from gcs.journal import JournalWriteError, read_journal
from gcs.live_view import Console
from gcs.mission_client import Download
from tests.conftest import MISSIONS

# -- FlightOptions --------------------------------------------------------------------


def fly_args(*flags: str) -> Any:
    argv = ["fly", "OUT", *flags]
    return build_parser(argv).parse_args(argv)


def test_the_flags_defaults_are_the_options_defaults() -> None:
    assert flight_options(fly_args()) == FlightOptions() == DEFAULT_OPTIONS
    assert FlightOptions().position_hz is None  # the link's default rate


@pytest.mark.parametrize(
    ("field", "value", "need"),
    [
        ("reserve_j", -1.0, ">= 0"),
        ("reserve_j", math.inf, ">= 0"),
        ("settle_s", math.nan, ">= 0"),
        ("link_timeout_s", 0.0, "> 0"),
        ("ready_timeout_s", -5.0, "> 0"),
        ("arm_timeout_s", 0.0, "> 0"),
        ("max_flight_s", math.inf, "> 0"),
        ("position_hz", 0.0, "> 0"),
    ],
)
def test_options_out_of_range_are_refused_naming_the_field(
    field: str, value: float, need: str
) -> None:
    with pytest.raises(FlightOptionsError) as info:
        FlightOptions(**{field: value})
    err = info.value
    assert (err.option, err.need) == (field, need)
    assert str(err) == f"{field} must be a number {need}, got {value:g}"
    assert isinstance(err, UsageError)  # exit 2


def test_zero_is_a_reserve_and_a_settle_time() -> None:
    opts = FlightOptions(reserve_j=0.0, settle_s=0.0, position_hz=2.5)
    assert (opts.reserve_j, opts.settle_s, opts.position_hz) == (0.0, 0.0, 2.5)
    with pytest.raises(AttributeError):
        opts.settle_s = 1.0  # type: ignore[misc]


@pytest.mark.parametrize(
    ("flag", "value", "need"),
    [
        ("--reserve-j", "-1", ">= 0"),
        ("--position-hz", "0", "> 0"),
        ("--ready-timeout", "nan", "> 0"),
        ("--arm-timeout", "-1", "> 0"),
        ("--link-timeout", "0", "> 0"),
        ("--settle-s", "-0.5", ">= 0"),
        ("--max-flight-s", "inf", "> 0"),
    ],
)
def test_the_command_line_names_the_flag(flag: str, value: str, need: str) -> None:
    with pytest.raises(UsageError) as info:
        flight_options(fly_args(flag, value))
    assert str(info.value) == f"{flag} must be a number {need}, got {float(value):g}"


def test_flags_become_the_options() -> None:
    args = fly_args("--reserve-j", "500", "--ready-timeout", "5", "--position-hz", "8")
    assert flight_options(args) == FlightOptions(
        reserve_j=500.0, ready_timeout_s=5.0, position_hz=8.0
    )


# -- the flight's files -------------------------------------------------------------


@pytest.fixture(scope="module")
def plan(tmp_path_factory: pytest.TempPathFactory) -> FlightPlan:
    from gcs.cli import main

    out = tmp_path_factory.mktemp("plan")
    small = str(MISSIONS / "small.csv")
    assert main(["plan", small, "--uavs", "6", "--out", str(out)]) == 0
    return load_flight_plan(out)


def _from_vehicle(msg: Any, sysid: int = 1) -> Any:
    msg._header = mavlink2.MAVLink_header(msg.id, srcSystem=sysid, srcComponent=1)
    return msg


def _pending_sample(files: FlightFiles, t_ms: int) -> None:
    """One RSSI sample the collector holds (a position, then the sample)."""
    c = files.collector
    position = mavlink2.MAVLink_global_position_int_message(
        t_ms + 100, 473977420, 85455940, 0, 50_000, 0, 0, 0, 0
    )
    c.on_message(1, _from_vehicle(position), 1.0)
    sample = mavlink2.MAVLink_named_value_float_message(t_ms, b"RSSI1", -60.0)
    c.on_message(1, _from_vehicle(sample), 1.0)


def _kill_writer(files: FlightFiles) -> None:
    """The journal's disk fills: its writer thread dies on the next write."""

    def full(samples: Any) -> int:
        raise OSError(errno.ENOSPC, "No space left on device")

    files.journal.writer.extend = full  # type: ignore[method-assign]
    _pending_sample(files, 800)
    files.collector.flush(math.inf, force=True)  # queued: the thread fails on it
    deadline = time.monotonic() + 5.0
    while files.journal.error is None and time.monotonic() < deadline:
        time.sleep(0.01)
    assert isinstance(files.journal.error, OSError)


FRAME = bytes.fromhex("fd09000000ffbe000000") + bytes(11)
"""A MAVLink 2 HEARTBEAT-shaped frame (the tlog writer does not check it)."""


def test_a_failing_journal_flush_still_closes_journal_and_tlog(
    plan: FlightPlan, tmp_path: Path
) -> None:
    """The last flush raising (a dead journal writer) used to skip both
    closes, so the tlog was never flushed nor fsynced."""
    files = open_flight(plan, tmp_path, resume=False)
    files.tlog.write(0.1, FRAME)  # buffered: only close() writes it out
    _kill_writer(files)
    _pending_sample(files, 900)  # the last flush appends it: that raises
    with pytest.raises(JournalWriteError, match=r"measurements\.jsonl: cannot write"):
        files.close()
    assert files.tlog._f.closed
    assert files.journal.writer._file is None
    stamp = (100_000).to_bytes(8, "big")  # 0.1 s in microseconds
    assert (tmp_path / "flight.tlog").read_bytes() == stamp + FRAME


def test_a_journal_that_fails_on_close_still_closes_the_tlog(
    plan: FlightPlan, tmp_path: Path
) -> None:
    files = open_flight(plan, tmp_path, resume=False)
    _kill_writer(files)  # nothing appended since: close() reports it
    with pytest.raises(JournalWriteError):
        files.close()
    assert files.tlog._f.closed


def test_the_flights_own_error_comes_first(plan: FlightPlan, tmp_path: Path) -> None:
    """Closing after a failed flight raises the flight's error; a failure to
    close is noted on it."""
    files = open_flight(plan, tmp_path, resume=False)
    _kill_writer(files)
    with pytest.raises(RuntimeError, match="link went away") as info, files:
        raise RuntimeError("link went away")
    assert files.tlog._f.closed
    assert any("cannot write the journal" in n for n in info.value.__notes__)


def test_a_clean_close_writes_what_the_collector_held(
    plan: FlightPlan, tmp_path: Path
) -> None:
    with open_flight(plan, tmp_path, resume=False) as files:
        _pending_sample(files, 900)
    assert len(read_journal(tmp_path / "measurements.jsonl").samples) == 1
    assert files.tlog._f.closed


def test_a_new_flight_keeps_the_last_ones_files(
    plan: FlightPlan, tmp_path: Path
) -> None:
    """Nothing a flight recorded is lost to the next: its journal and tlog
    move aside under the first number free for both."""
    (tmp_path / "flight.tlog").write_bytes(b"old")
    (tmp_path / "flight.1.tlog").write_bytes(b"older")  # number 1 is taken
    (tmp_path / "measurements.jsonl").write_bytes(b"")  # empty: removed
    said: list[str] = []
    with open_flight(plan, tmp_path, resume=False, say=said.append):
        pass
    kept = tmp_path / "flight.2.tlog"
    assert said == [
        f"fly: starting a new flight; the last one's files are kept as {kept}"
    ]
    assert kept.read_bytes() == b"old"
    assert (tmp_path / "flight.1.tlog").read_bytes() == b"older"
    assert not (tmp_path / "measurements.2.jsonl").exists()
    assert (tmp_path / "flight.tlog").read_bytes() == b""
    # both files of a flight keep one number
    (tmp_path / "measurements.jsonl").write_text('{"x": 1}\n')
    (tmp_path / "flight.tlog").write_bytes(b"new")
    with open_flight(plan, tmp_path, resume=False, say=said.append):
        pass
    assert (tmp_path / "measurements.3.jsonl").read_text() == '{"x": 1}\n'
    assert (tmp_path / "flight.3.tlog").read_bytes() == b"new"


# -- the console -----------------------------------------------------------------


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_off_a_terminal_only_messages_are_written() -> None:
    out = io.StringIO()
    console = Console(out)
    assert (console.show, console.transfers) == (None, None)
    console.progress("upload", {1: Download(1)})
    console.say("fly: sysid 1: armed")
    assert out.getvalue() == "fly: sysid 1: armed\n"


def test_on_a_terminal_progress_and_table_are_redrawn_in_place() -> None:
    out = _Terminal()
    console = Console(out)
    assert console.show is not None
    assert console.transfers is not None
    console.progress("upload", {1: Download(1)})
    console.say("upload: sysid 1: mission store not ready yet")  # ends the line
    console.table("a\nb")
    console.table("c\nd")  # over the last table
    console.say("note")
    console.table("e")  # below the note
    assert out.getvalue() == (
        "\rupload 1:0/0\nupload: sysid 1: mission store not ready yet\n"
        "a\nb\n\x1b[2F\x1b[Jc\nd\nnote\ne\n"
    )


def test_a_second_gcs_flying_from_the_same_folder_is_refused_naming_the_first(
    plan: FlightPlan, tmp_path: Path
) -> None:
    """Another process holds OUT: opening a flight there is refused with its
    pid, and the other flight's journal is left as it was; once it is gone,
    the folder is free (the lock dies with its process)."""
    journal = tmp_path / "measurements.jsonl"
    journal.write_text("the other flight's samples\n")
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import sys, time; from pathlib import Path; "
            "from gcs.folder_lock import hold_folder; "
            "lock = hold_folder(Path(sys.argv[1])); print('held', flush=True); "
            "time.sleep(60)",
            str(tmp_path),
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert holder.stdout is not None
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(
            UsageError, match=rf"in use by another gcs \(pid {holder.pid}"
        ):
            open_flight(plan, tmp_path, resume=False)
        assert journal.read_text() == "the other flight's samples\n"
    finally:
        holder.kill()
        holder.wait(timeout=10)
        if holder.stdout is not None:
            holder.stdout.close()
    with open_flight(plan, tmp_path, resume=False) as files:
        assert files.lock is not None
    with open_flight(plan, tmp_path, resume=True):  # released at close
        pass


def test_the_folder_lock_is_reentrant_within_one_process(tmp_path: Path) -> None:
    """gcs run holds OUT for the whole job; the flight it starts takes it again."""
    with hold_folder(tmp_path) as outer:
        with hold_folder(tmp_path) as inner:
            assert inner is outer
        again = hold_folder(tmp_path)  # still held by the outer one
        again.release()
    with hold_folder(tmp_path):
        pass


def test_a_run_refused_before_writing_leaves_no_folder_behind(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """gcs run takes OUT's lock before it plans; bad input must still leave
    no output: the folder it created, and its lock file, go with the lock."""
    out = tmp_path / "new" / "out"
    bad = Path(__file__).parents[1] / "data" / "bad" / "lat_not_number.csv"
    assert main(["run", str(bad), "--out", str(out)]) == 2
    assert "lat_not_number.csv" in capsys.readouterr().err
    assert not out.exists()
    assert not (tmp_path / "new").exists()
    kept = tmp_path / "kept"
    kept.mkdir()
    with hold_folder(kept):
        pass
    assert kept.is_dir()  # a folder it did not create stays, with its lock file


def test_gcs_run_starts_the_simulator_with_the_plans_speeds_and_landing() -> None:
    """``gcs run`` starts the embedded simulator as the plan's vehicle: the
    climb, descent and landing the separation timeline was planned with."""
    from gcs.embedded_run import sitl_argv
    from planner.io import read_scenario
    from planner.solve import plan
    from planner.types import PlanParams

    root = Path(__file__).resolve().parents[2]
    sc = read_scenario((root / "missions" / "small.csv").read_bytes(), source="small")
    params = PlanParams(
        n_uavs=3,
        iterations=0,
        climb_m_s=2.5,
        descent_m_s=1.5,
        land_speed_m_s=0.4,
        land_alt_low_m=8.0,
        rtl_loiter_s=3.0,
    )
    argv = sitl_argv(
        plan(sc, params, seed=0), firmware="ardupilot", speedup=50.0, world=None
    )
    flags = dict(zip(argv[3::2], argv[4::2], strict=False))
    assert flags["--climb-speed"] == "2.5"
    assert flags["--descent-speed"] == "1.5"
    assert flags["--land-speed"] == "0.4"
    assert flags["--land-alt-low"] == "8.0"
    assert flags["--rtl-loiter-s"] == "3.0"


def test_the_calibrate_hint_judges_the_vehicles_that_flew_their_mission(
    plan: FlightPlan, tmp_path: Path
) -> None:
    """A vehicle that never took off (0 J) or failed is no evidence against
    the energy model; one that completed 20 % over its plan is."""
    from gcs.fleet_flight import FlightResult, energy_note
    from gcs.flight import Phase, VehicleFlight

    def vehicle(sysid: int, used_of_plan: float, phase: Phase) -> VehicleFlight:
        f = VehicleFlight(
            sysid=sysid,
            firmware=plan.firmware,
            planned_j=plan.planned_energy_j[sysid],
            budget_j=plan.budget_j,
            n_items=len(plan.missions[sysid].items),
        )
        f.consumed_j = used_of_plan * plan.planned_energy_j[sysid]
        f.phase = phase
        if phase is Phase.FAILED:
            f.cause = "never took off"
        return f

    flights = {s: vehicle(s, 1.02, Phase.LANDED) for s in plan.sysids}
    flights[2] = vehicle(2, 0.0, Phase.FAILED)
    result = FlightResult(flights=flights, samples=0, duplicates=0, counts={}, wall_s=1)
    assert "gcs calibrate" not in energy_note(plan, result, tmp_path)
    flights[3] = vehicle(3, 1.2, Phase.LANDED)
    note = energy_note(plan, result, tmp_path)
    assert "the vehicles used up to +20 % of the plan's energy" in note


def test_resume_in_a_folder_with_no_flight_is_refused(
    plan: FlightPlan, tmp_path: Path
) -> None:
    """A mistyped folder, or one never flown from: nothing to resume, said at
    once (it used to wait for the vehicles, then count them as landed)."""
    with pytest.raises(UsageError, match=r"holds no flight to resume") as info:
        open_flight(plan, tmp_path, resume=True)
    assert f"start one with 'gcs fly {tmp_path}'" in str(info.value)
    assert not (tmp_path / "measurements.jsonl").exists()  # nothing written
    assert not (tmp_path / "flight.tlog").exists()
    with open_flight(plan, tmp_path, resume=False):  # and the folder is free
        pass

"""gcs upload / fly / run end to end over loopback UDP against a sitl child.

The simulator always runs as a child process on free loopback ports and is
ended by its PID (``gcs run`` does it itself; here ``SimProcess.close``).
"""

from __future__ import annotations

import json
import math
import os
import re
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from gcs.cli import main
from gcs.flight import load_flight_plan
from planner.geo import LocalFrame
from planner.worldfile import load_world
from tests.sitl_harness import MavClient, SimProcess, gcs_killed_when

ROOT = Path(__file__).resolve().parents[2]
SMALL = ROOT / "missions" / "small.csv"
RSSI_HZ = 5.0

pytestmark = [pytest.mark.integration]


def gcs(*args: str, timeout_s: float = 120) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "gcs", *args],
        capture_output=True,
        text=True,
        timeout=timeout_s,
        cwd=ROOT,
        stdin=subprocess.DEVNULL,
    )


def gcs_here(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    """``gcs ARGS`` in this process (saves the interpreter start-up)."""
    code = main(list(args))
    out = capsys.readouterr()
    return code, out.out, out.err


def expected_samples(out: Path) -> int:
    """What the simulator sends: per measurement hover, ``hold * rssi_hz``
    samples of every beacon within ``range_m`` (3-D) of the waypoint."""
    fp = load_flight_plan(out)
    world = load_world((out / "world.json").read_text())
    frame = LocalFrame(fp.home)
    beacons = [
        frame.to_enu(
            [b.position.lat_deg, b.position.lon_deg, fp.home.alt_m + b.position.alt_m]
        )
        for b in world.beacons
    ]
    n = 0
    for wp in fp.waypoints.values():
        e, nn, u = frame.to_enu([wp.lat_deg, wp.lon_deg, fp.home.alt_m + wp.alt_m])
        heard = sum(
            math.dist((e, nn, u), (float(b[0]), float(b[1]), float(b[2])))
            <= world.range_m
            for b in beacons
        )
        n += heard * round(wp.hold_s * RSSI_HZ)
    return n


def plan_copy(plan: Path, tmp_path: Path) -> Path:
    """``tmp_path/out``: a copy of the plan folder ``plan`` to fly from."""
    out = tmp_path / "out"
    out.mkdir()
    for f in plan.iterdir():
        (out / f.name).write_bytes(f.read_bytes())
    return out


def journal(out: Path) -> list[dict[str, object]]:
    return [
        json.loads(line)
        for line in (out / "measurements.jsonl").read_text().splitlines()
    ]


def energy_rows(stdout: str) -> dict[int, tuple[float, float, str]]:
    """sysid -> (planned kJ, flown kJ, result) from the run summary."""
    rows: dict[int, tuple[float, float, str]] = {}
    pat = re.compile(
        r"^\s*(\d+)\s+([\d.]+)\s+([\d.-]+)\s+([\d.-]+)\s+\S+\s+\d+\s+(.*)$"
    )
    for line in stdout.splitlines():
        m = pat.match(line)
        if m:
            rows[int(m[1])] = (float(m[2]), float(m[3]), m[5].strip())
    return rows


@pytest.mark.slow
@pytest.mark.timeout(150)
def test_run_small_end_to_end(tmp_path: Path) -> None:
    out = tmp_path / "out"
    t0 = time.monotonic()
    done = gcs("run", str(SMALL), "--uavs", "6", "--speedup", "100", "--out", str(out))
    wall = time.monotonic() - t0
    assert done.returncode == 0, done.stderr[-3000:]
    # Every mission verified, every vehicle landed. The simulator pays hover
    # power while climbing and descending, as the plan charges its climbs
    # (the hover power over the vertical time at the plan's climb and descent
    # speeds), so each vehicle used what was planned...
    assert "every mission read back and equal to the plan" in done.stderr
    rows = energy_rows(done.stdout)
    assert sorted(rows) == [1, 2, 3, 4, 5, 6]
    for sysid, (planned, flown, result) in rows.items():
        assert result == "ok", sysid
        assert abs(flown - planned) <= 0.03 * planned, sysid
    assert "fly: planned with e-mo 13.19 J/m, e-p 308.71 J" in done.stderr
    # ... and 'gcs calibrate' on this flight fits the vertical cost the paper's
    # model leaves out.
    cal = gcs("calibrate", str(out), "--out", str(tmp_path / "mission.toml"))
    assert cal.returncode == 0, cal.stderr
    toml = (tmp_path / "mission.toml").read_text()
    vertical = float(re.search(r"vertical-j-per-m = ([\d.]+)", toml)[1])  # type: ignore[index]
    assert vertical > 10.0  # hover power over the climb and descent speeds
    errors = [
        float(m[1])
        for m in re.finditer(
            r"^\S+\s+\d+\s+[\d.]+\s+[\d.]+\s+[\d.]+\s+([+-]?[\d.]+)", cal.stdout, re.M
        )
    ]
    assert len(errors) == 6, cal.stdout
    assert max(abs(e) for e in errors) < 3.0, cal.stdout
    # The journal holds exactly the samples the simulator sent, once each.
    recs = journal(out)
    keys = {(r["sysid"], r["time_boot_ms"], r["beacon"]) for r in recs}
    assert len(keys) == len(recs) == expected_samples(out)
    off_hover = [r for r in recs if not (r["hover"] and r["target"] is not None)]
    assert off_hover == [], f"{len(off_hover)} off a hover: {json.dumps(off_hover[:3])}"
    # Every target located within 1 cm (noise-free default), and every range
    # agrees with its geotag (a residual of decimetres is a geometry mismatch
    # between where the simulator samples and where the vehicle says it is).
    assert "every target located" in done.stderr
    fixes = (out / "fixes.csv").read_text().splitlines()
    assert len(fixes) == 1 + 8
    m = re.search(r"located 8/8: mean error [\d.]+ m, max ([\d.]+) m", done.stdout)
    assert m is not None
    assert float(m[1]) < 0.01
    head = fixes[0].split(",")
    residuals = [float(f.split(",")[head.index("residual_m")]) for f in fixes[1:]]
    assert max(residuals) < 0.02, residuals
    # The tlog replays through pymavlink and carries every sample.
    os.environ.setdefault("MAVLINK20", "1")
    from pymavlink import mavutil

    log = mavutil.mavlink_connection(str(out / "flight.tlog"))
    rssi = 0
    while log.recv_match(type="NAMED_VALUE_FLOAT", blocking=False) is not None:
        rssi += 1
    log.close()
    assert rssi >= len(recs)
    print(f"gcs run small: {wall:.1f} s wall")


@pytest.fixture(scope="module")
def small_plan(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("plan") / "out"
    # --world: the true beacons and each vehicle's launch point, where the
    # simulator boots it (gcs fly refuses a vehicle whose home is not there).
    done = gcs("plan", str(SMALL), "--uavs", "6", "--world", "--out", str(out))
    assert done.returncode == 0, done.stderr
    return out


@pytest.fixture
def sim6() -> Iterator[SimProcess]:
    with SimProcess(["--vehicles", "6", "--base-port", "0", "--speedup", "100"]) as sim:
        yield sim


@pytest.mark.slow
@pytest.mark.timeout(150)
def test_vehicles_that_disarm_before_their_takeoff_are_armed_again_over_udp(
    small_plan: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The simulator as a process, DISARM_DELAY 5 s (``--disarm-delay``),
    under a 9 s arm lead (``--arm-lead-s``): preflight reads the delay and
    warns; every vehicle disarms on the ground before its takeoff, ``gcs fly``
    arms it again and starts it at once, and every one lands ok. At 20 x a
    restart's last two round trips (AUTO, MISSION_START after the arm) have
    250 ms of wall time before the next disarm, and a vehicle escapes the
    first one only if it arms 4 s (200 ms) late."""
    out = plan_copy(small_plan, tmp_path)
    args = ["--vehicles", "6", "--base-port", "0", "--speedup", "20", "--boot-s", "1"]
    with SimProcess(
        [*args, "--disarm-delay", "5", "--world", str(out / "world.json")]
    ) as sim:
        spec = ",".join(f"{s}=udp:127.0.0.1:{p}" for s, p in sorted(sim.ports.items()))
        assert gcs_here(capsys, "upload", str(out), "--vehicles", spec)[0] == 0
        code, _, err = gcs_here(
            capsys, "fly", str(out), "--vehicles", spec, "--arm-lead-s", "9"
        )
    assert code == 0, err[-3000:]
    for sysid in range(1, 7):
        # preflight read DISARM_DELAY and said what would happen
        assert (
            f"sysid {sysid}: DISARM_DELAY is 5 s, too short for its 9 s arm lead" in err
        )
    # A vehicle whose arming a loaded machine holds up 200 ms escapes the
    # disarm (the full suite on 2 cores did once): most are armed again.
    again = [
        sysid
        for sysid in range(1, 7)
        if f"sysid {sysid}: disarmed on the ground before its takeoff" in err
    ]
    assert len(again) >= 4, err[-3000:]
    assert "fly: 6 of 6 vehicles completed" in err, err[-3000:]


@pytest.mark.timeout(60)
def test_mismatched_sysid_refused_before_upload(
    small_plan: Path, sim6: SimProcess, capsys: pytest.CaptureFixture[str]
) -> None:
    ports = sim6.ports
    # Plan sysid 1 pinned on the port where sysid 2 answers, then all ports
    # given in order but shifted by one: both refused before anything is sent.
    code, _, err = gcs_here(
        capsys, "upload", str(small_plan), "--vehicles", f"1=udp:127.0.0.1:{ports[2]}"
    )
    assert code == 2
    assert "answers as sysid 2, but the plan puts sysid 1 there" in err
    shifted = ",".join(f"udp:127.0.0.1:{ports[s]}" for s in (2, 3, 4, 5, 6, 1))
    code, out, err = gcs_here(capsys, "upload", str(small_plan), "--vehicles", shifted)
    assert code == 2
    assert "refusing to upload" in err
    assert "uploaded" not in out
    # Nothing reached the vehicles: their missions are still empty (home only).
    with MavClient(remote=("127.0.0.1", ports[2])) as client:
        items = client.download(2)
        assert items is not None
        assert len(items) <= 1


@pytest.mark.timeout(60)
def test_autopilot_mismatch_refused(
    small_plan: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    with SimProcess(
        ["--vehicles", "6", "--base-port", "0", "--autopilot", "px4"]
    ) as sim:
        spec = ",".join(f"udp:127.0.0.1:{p}" for _, p in sorted(sim.ports.items()))
        code, _, err = gcs_here(capsys, "upload", str(small_plan), "--vehicles", spec)
    assert code == 2
    assert "re-plan with --firmware" in err


@pytest.mark.slow
@pytest.mark.timeout(150)
def test_run_with_loss_and_duplication_both_ways(tmp_path: Path) -> None:
    """10 % loss and 10 % duplication each way, at 100x with the default 2 s
    holds (20 ms of wall time each): every mission verified, every target
    located, and the journal holds exactly the samples the simulator sent,
    the lost ones fetched again by replay; each one geotagged where it was
    taken; the tlog gives the same fixes as the journal."""
    out = tmp_path / "out"
    done = gcs(
        "run",
        str(SMALL),
        "--uavs",
        "6",
        "--iterations",
        "10",
        "--speedup",
        "100",
        "--out",
        str(out),
        "--sitl-arg=--boot-s=1",  # the boot window is test_run_small's subject
        "--sitl-arg=--loss=10",
        "--sitl-arg=--duplicate=10",
        "--sitl-arg=--seed=5",
    )
    assert done.returncode == 0, done.stderr[-3000:]
    assert "every mission read back and equal to the plan" in done.stderr
    assert "located 8/8" in done.stdout
    m = re.search(
        r"(\d+) samples journaled \((\d+) duplicates dropped; (\d+) of the (\d+) "
        r"the vehicles sent, (\d+) of them replayed\)",
        done.stderr,
    )
    assert m is not None, done.stderr[-2000:]
    journaled, dups, held, sent, replayed = (int(x) for x in m.groups())
    assert dups > 0
    assert replayed > 0
    recs = journal(out)
    keys = {(r["sysid"], r["time_boot_ms"], r["beacon"]) for r in recs}
    assert len(keys) == len(recs) == journaled == held == sent
    assert sent == expected_samples(out)
    wrong = not_where_taken(out, recs)
    assert wrong == [], wrong
    m = re.search(r"located 8/8: mean error [\d.]+ m, max ([\d.]+) m", done.stdout)
    assert m is not None
    assert float(m[1]) < 0.5
    from_journal = (out / "fixes.csv").read_text()
    assert gcs("locate", str(out), "--tlog", str(out / "flight.tlog")).returncode == 0
    tlog_fixes, journal_fixes = fix_positions(out), fix_positions_of(from_journal)
    assert [f[0] for f in tlog_fixes] == [f[0] for f in journal_fixes]
    for a, b in zip(tlog_fixes, journal_fixes, strict=True):
        assert a[1:] == pytest.approx(b[1:], abs=1e-6)  # ~0.1 m


def not_where_taken(out: Path, recs: list[dict[str, object]]) -> list[object]:
    """Records whose RSSI (noise-free eq. 1) does not match the distance from
    their geotag to the beacon: a sample placed at the wrong hover."""
    fp = load_flight_plan(out)
    world = load_world((out / "world.json").read_text())
    frame = LocalFrame(fp.home)
    radio = world.radio
    beacons = {
        b.number: frame.to_enu(
            [b.position.lat_deg, b.position.lon_deg, fp.home.alt_m + b.position.alt_m]
        )
        for b in world.beacons
    }
    wrong = []
    for r in recs:
        at = frame.to_enu(
            [
                float(r["lat_deg"]),
                float(r["lon_deg"]),
                fp.home.alt_m + float(r["alt_m"]),
            ]  # type: ignore[arg-type]
        )
        dist = math.dist(at, beacons[int(r["beacon"])])  # type: ignore[call-overload]
        heard = radio.d0_m * 10 ** (
            (radio.p0_dbm - float(r["rssi_dbm"])) / (10 * radio.exponent)  # type: ignore[arg-type]
        )
        if not r["hover"] or abs(dist - heard) > 1.0:
            wrong.append(
                {**r, "why": f"{dist:.2f} m from the beacon, heard {heard:.2f}"}
            )
    return wrong


def fix_positions_of(csv_text: str) -> list[tuple[str, float, float]]:
    rows = [line.split(",") for line in csv_text.splitlines()]
    head = rows[0]
    i, la, lo = head.index("name"), head.index("lat_deg"), head.index("lon_deg")
    return [(r[i], float(r[la]), float(r[lo])) for r in rows[1:]]


def fix_positions(out: Path) -> list[tuple[str, float, float]]:
    return fix_positions_of((out / "fixes.csv").read_text())


@pytest.mark.slow
@pytest.mark.timeout(280)
def test_error_estimate_is_calibrated_under_3_db_shadowing(tmp_path: Path) -> None:
    """60 targets, 3 dB log-normal shadowing, true beacons 30 m from the CSV:
    the reported 1-sigma radius should cover the actual error for about
    68 % of the targets (binomial sd 3.6 of 60: accept 30..52)."""
    out = tmp_path / "out"
    done = gcs(
        "run",
        str(ROOT / "missions" / "area.csv"),
        "--uavs",
        "12",
        "--iterations",
        "10",
        "--speedup",
        # 50 x, as `make run` (at 100 x on a loaded machine a hover once went
        # without a position report and its target was not located: the
        # simulator now streams on its own clock however long a tick).
        "50",
        "--shadowing-db",
        "3",
        "--truth-offset-m",
        "30",
        "--sitl-arg=--boot-s=1",
        "--out",
        str(out),
        timeout_s=270,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    m = re.search(
        r"located 60/60: mean error ([\d.]+) m, max ([\d.]+) m, "
        r"estimate covers (\d+)/60",
        done.stdout,
    )
    assert m is not None, done.stdout[-2000:]
    assert 30 <= int(m[3]) <= 52
    assert (out / "fixes.png").read_bytes()[:4] == b"\x89PNG"


@pytest.mark.slow
@pytest.mark.timeout(150)
def test_resume_after_sigkill_loses_and_duplicates_nothing(
    small_plan: Path, tmp_path: Path
) -> None:
    out = plan_copy(small_plan, tmp_path)
    args = ["--vehicles", "6", "--base-port", "0", "--speedup", "100", "--boot-s", "1"]
    with SimProcess([*args, "--world", str(out / "world.json")]) as sim:
        spec = ",".join(f"{s}=udp:127.0.0.1:{p}" for s, p in sorted(sim.ports.items()))
        assert gcs("upload", str(out), "--vehicles", spec).returncode == 0
        fly = ["fly", str(out), "--vehicles", spec]
        gcs_killed_when(fly, out / "measurements.jsonl", 10_000, cwd=ROOT)
        before = journal(out)
        assert before, "the first gcs never journaled a sample"
        resumed = gcs("fly", str(out), "--resume", "--vehicles", spec)
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    assert "6 of 6 vehicles completed" in resumed.stderr
    after = journal(out)
    keys = [(r["sysid"], r["time_boot_ms"], r["beacon"]) for r in after]
    assert len(set(keys)) == len(keys)  # nothing duplicated
    assert after[: len(before)] == before  # appended, never rewritten
    # Samples sent while no gcs listened came back by replay: none lost.
    assert len(after) == expected_samples(out)
    wrong = not_where_taken(out, after)
    assert wrong == [], wrong
    m = re.search(r"; (\d+) of the (\d+) the vehicles sent", resumed.stderr)
    assert m is not None
    assert m[1] == m[2] == str(len(after))


def _heard_armed(client: MavClient, sysid: int) -> bool:
    beat = client.wait_for("HEARTBEAT", sysid=sysid, timeout_s=5.0)
    assert beat is not None, f"sysid {sysid} is silent"
    return bool(beat.base_mode & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED)


def _resume_a_start_cut_short(
    small_plan: Path, tmp_path: Path, *flags: str
) -> tuple[subprocess.CompletedProcess[str], bool]:
    """The earlier gcs stopped (SIGKILL) in preflight, and its vehicles were
    then left as a start cut short leaves them: sysid 1 flying its mission,
    sysid 2 armed in AUTO waiting for its MISSION_START, the rest disarmed;
    then ``gcs fly --resume FLAGS``: what it did, and whether sysid 2 was
    heard armed after it."""
    out = plan_copy(small_plan, tmp_path)
    args = ["--vehicles", "6", "--base-port", "0", "--speedup", "100", "--boot-s", "1"]
    # No fix for 10 s of wall time: the first gcs stays in preflight.
    args += ["--gps-fix-delay", "10", "--world", str(out / "world.json")]
    with SimProcess(args) as sim:
        spec = ",".join(f"{s}=udp:127.0.0.1:{p}" for s, p in sorted(sim.ports.items()))
        assert gcs("upload", str(out), "--vehicles", spec).returncode == 0
        fly = ["fly", str(out), "--vehicles", spec]
        gcs_killed_when(fly, out / "flight.tlog", 2_000, cwd=ROOT)
        guided, auto = (1.0, 4.0), (1.0, 3.0)
        for sysid, steps in (
            (1, [guided, "arm", auto, "start"]),
            (2, [guided, "arm", auto]),
        ):
            with MavClient(remote=("127.0.0.1", sim.ports[sysid])) as client:
                assert client.wait_ready(sysid), f"sysid {sysid}: no fix"
                for step in steps:
                    if step == "arm":
                        cmd, params = mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, (1.0,)
                    elif step == "start":
                        cmd, params = mavlink2.MAV_CMD_MISSION_START, ()
                    else:
                        cmd, params = mavlink2.MAV_CMD_DO_SET_MODE, step
                    assert client.command(sysid, cmd, *params) == 0, (sysid, step)
        for sysid in range(3, 7):  # the first gcs armed nothing
            with MavClient(remote=("127.0.0.1", sim.ports[sysid])) as client:
                client.heartbeat()
                assert not _heard_armed(client, sysid)
        resumed = gcs(
            "fly", str(out), "--resume", *flags, "--vehicles", spec, timeout_s=120
        )
        with MavClient(remote=("127.0.0.1", sim.ports[2])) as client:
            client.heartbeat()
            armed = _heard_armed(client, 2)
    return resumed, armed


@pytest.mark.slow
@pytest.mark.timeout(150)
def test_resume_follows_the_flying_and_ends_those_that_never_took_off(
    small_plan: Path, tmp_path: Path
) -> None:
    """``gcs fly --resume`` follows sysid 1 to its landing, disarms sysid 2
    and names every vehicle that never took off, at once (it used to wait
    for sysid 2's landing until --max-flight-s, and count the others as
    landed)."""
    resumed, armed = _resume_a_start_cut_short(small_plan, tmp_path)
    assert not armed
    assert resumed.returncode == 1, resumed.stderr[-3000:]
    never = (
        "never took off: the earlier gcs stopped before its start, and --resume "
        "starts no vehicle"
    )
    err = resumed.stderr
    assert f"fly: sysid 2: {never}; disarmed it on the ground" in err, err[-3000:]
    for sysid in range(3, 7):
        assert f"fly: sysid {sysid}: {never}\n" in err, err[-3000:]
    assert "fly: 1 of 6 vehicles completed" in err, err[-3000:]
    row = r"^\s*1\s+[\d.]+\s+[\d.]+\s+\S+\s+[1-9]\d*\s+ok$"
    assert re.search(row, resumed.stdout, re.M), resumed.stdout  # with samples
    # The calibrate hint judges the vehicle that flew, not the five at 0 J.
    assert "gcs calibrate" not in err


@pytest.mark.slow
@pytest.mark.timeout(200)
def test_resume_start_late_flies_those_that_never_took_off(
    small_plan: Path, tmp_path: Path
) -> None:
    """The same start cut short, ``gcs fly --resume --start-late``: sysid 1
    is followed to its landing, sysid 2 disarmed, and then sysids 2-6 fly
    their missions with their samples: all six complete (exit 0)."""
    resumed, armed = _resume_a_start_cut_short(small_plan, tmp_path, "--start-late")
    assert not armed  # landed and disarmed after its late flight
    err = resumed.stderr
    assert resumed.returncode == 0, err[-3000:]
    for sysid in range(2, 7):
        assert f"fly: sysid {sysid}: never took off: it starts once every" in err
        assert f"fly: sysid {sysid}: starting late: preflight" in err
    assert "fly: 6 of 6 vehicles completed" in err, err[-3000:]
    for sysid in range(1, 7):
        row = rf"^\s*{sysid}\s+[\d.]+\s+[\d.]+\s+\S+\s+[1-9]\d*\s+ok$"
        assert re.search(row, resumed.stdout, re.M), resumed.stdout


@pytest.mark.slow
@pytest.mark.timeout(150)
def test_a_second_fly_on_the_same_simulator_journals_only_its_own_samples(
    small_plan: Path, tmp_path: Path
) -> None:
    """Issue 16, point 6: ``gcs fly`` twice on one simulator that stays up
    (its ``time_boot_ms`` and RSSI_N count run on). The second flight journals
    its own samples only, asks for none of the first's, and locates every
    target as exactly (the old gcs reported "1440 of the 1440 the vehicles
    sent, 720 of them replayed")."""
    out = plan_copy(small_plan, tmp_path)
    args = ["--vehicles", "6", "--base-port", "0", "--speedup", "100", "--boot-s", "1"]
    with SimProcess([*args, "--world", str(out / "world.json")]) as sim:
        spec = ",".join(f"{s}=udp:127.0.0.1:{p}" for s, p in sorted(sim.ports.items()))
        assert gcs("upload", str(out), "--vehicles", spec).returncode == 0
        first = gcs("fly", str(out), "--vehicles", spec)
        assert first.returncode == 0, first.stderr[-2000:]
        second = gcs("fly", str(out), "--vehicles", spec)  # the missions on board
    assert second.returncode == 0, second.stderr[-2000:]
    expected = expected_samples(out)
    m = re.search(
        r"(\d+) samples journaled \(\d+ duplicates dropped; (\d+) of the (\d+) "
        r"the vehicles sent, (\d+) of them replayed\)",
        second.stderr,
    )
    assert m is not None, second.stderr[-2000:]
    journaled, held, sent, replayed = (int(x) for x in m.groups())
    assert journaled == held == sent == expected
    assert replayed == 0  # nothing was lost, and nothing of the first flight
    recs = journal(out)
    assert len({(r["sysid"], r["time_boot_ms"], r["beacon"]) for r in recs}) == len(
        recs
    )
    assert len(recs) == expected
    wrong = not_where_taken(out, recs)
    assert wrong == [], wrong
    located = gcs("locate", str(out))
    assert located.returncode == 0, located.stderr[-2000:]
    fix = re.search(r"located 8/8: mean error [\d.]+ m, max ([\d.]+) m", located.stdout)
    assert fix is not None, located.stdout
    assert float(fix[1]) < 0.5


@pytest.mark.timeout(90)
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_run_interrupted_stops_the_simulator(tmp_path: Path, sig: int) -> None:
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "gcs",
            "run",
            str(SMALL),
            "--uavs",
            "6",
            "--speedup",
            "5",
            "--out",
            str(out),
        ],
        cwd=ROOT,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert proc.stderr is not None
        sim_pid = None
        deadline = time.monotonic() + 60
        while sim_pid is None and time.monotonic() < deadline:
            line = proc.stderr.readline()
            if not line:
                break
            m = re.search(r"run: sitl done .*\(pid (\d+)", line)
            if m:
                sim_pid = int(m[1])
        assert sim_pid is not None, "gcs run never started the simulator"
        time.sleep(1.5)  # uploading or flying by now
        os.kill(proc.pid, sig)
        assert proc.wait(timeout=30) == 130
    finally:
        if proc.poll() is None:
            os.kill(proc.pid, signal.SIGKILL)
            proc.wait(timeout=10)
        if proc.stderr is not None:
            proc.stderr.close()
    with pytest.raises(ProcessLookupError):
        os.kill(sim_pid, 0)


def closest_in_flight_log(out: Path) -> tuple[float, dict[int, tuple[float, float]]]:
    """The closest approach of two vehicles both more than 2 m above their
    homes, measured from OUT/flight.tlog (each vehicle's clock fitted onto the
    log's), and each vehicle's HOME_POSITION (lat, lon)."""
    from gcs.proximity import FlatFrame, ProximityMonitor, closest_in_tlog
    from gcs.tlog import TlogScan, iter_tlog_messages
    from planner.types import GeoPoint

    doc = json.loads((out / "plan.json").read_text())
    home = GeoPoint(**doc["scenario"]["home"])
    sysids = [v["sysid"] for v in doc["safety"]["vehicles"]]
    data = (out / "flight.tlog").read_bytes()
    homes: dict[int, tuple[float, float]] = {}
    messages = []
    for stamp_us, msg in iter_tlog_messages(data, TlogScan()):
        messages.append((stamp_us / 1e6, msg))
        if msg.get_type() == "HOME_POSITION":
            homes[int(msg.get_srcSystem())] = (msg.latitude / 1e7, msg.longitude / 1e7)
    monitor = ProximityMonitor(min_separation_m=10.0)
    got = closest_in_tlog(messages, monitor, FlatFrame(home), sysids)
    assert got is not None
    return got.distance_m, homes


@pytest.mark.slow
@pytest.mark.timeout(240)
def test_a_fleet_run_keeps_its_separation_and_its_energy(tmp_path: Path) -> None:
    """Six vehicles from six launch points: measured from the flight log the
    closest approach keeps the 10 m minimum and is the planned one within
    3 m, and each vehicle flies within 3 % of its planned energy."""
    out = tmp_path / "out"
    done = gcs(
        "run",
        str(SMALL),
        "--uavs",
        "6",
        "--speedup",
        "30",
        "--out",
        str(out),
        timeout_s=220,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    planned = json.loads((out / "plan.json").read_text())["safety"]
    planned_m = planned["closest_approach"]["distance_m"]
    assert planned_m >= 10.0
    assert "Closest planned approach" in (out / "report.md").read_text()
    measured_m, homes = closest_in_flight_log(out)
    assert measured_m >= 10.0, (measured_m, planned_m)
    assert abs(measured_m - planned_m) <= 3.0, (measured_m, planned_m)
    # Each vehicle's home is its own launch point, 5 m from its neighbours.
    assert sorted(homes) == [1, 2, 3, 4, 5, 6]
    frame = LocalFrame(load_world((out / "world.json").read_text()).home)
    enu = frame.to_enu([[lat, lon, 0.0] for lat, lon in homes.values()])
    gaps = [math.dist(a[:2], b[:2]) for i, a in enumerate(enu) for b in enu[i + 1 :]]
    assert min(gaps) == pytest.approx(5.0, abs=0.05)
    for sysid, (kj, flown, result) in energy_rows(done.stdout).items():
        assert result == "ok", sysid
        assert abs(flown - kj) <= 0.03 * kj, sysid
    assert "fly: takeoffs: within " in done.stderr
    m = re.search(
        r"closest measured approach: sysid \d+ and \d+: ([\d.]+) m", done.stderr
    )
    assert m is not None, done.stderr[-2000:]
    assert abs(float(m[1]) - measured_m) <= 1.0

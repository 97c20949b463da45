"""The gcs flies three real ArduCopter SITL vehicles (``fleet_driver.py``).

Acceptance of "a ground station that real autopilots accept": the vehicles
start the moment before the gcs connects (no warm-up), ``gcs upload`` (and its
read-back verify), ``gcs fly`` and ``gcs locate`` run as a user runs them,
every vehicle completes its mission and lands, every target is located within
1 m from the project's Lua payload (noise-free world), the energy measured vs
planned is reported per vehicle, and after ``gcs calibrate`` on that flight a
second, different plan predicts the next flight's energy within 10 %. A
vehicle whose pre-arm check fails is named with its PreArm text while the
others fly.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from gcs.netns import preexec_private_netns

DRIVER = "tests.autopilot.fleet_driver"  # run from the repository: tests imports
ROOT = Path(__file__).resolve().parents[2]

pytestmark = [pytest.mark.autopilot, pytest.mark.slow, pytest.mark.integration]


def drive(scenario: str, work: Path, binary: Path, timeout_s: float) -> dict[str, Any]:
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            DRIVER,
            "--scenario",
            scenario,
            "--work",
            str(work),
            "--binary",
            str(binary),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=ROOT,
        preexec_fn=preexec_private_netns,
    )
    try:
        out, err = proc.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
        pytest.fail(f"{scenario} driver still running after {timeout_s} s:\n{err}")
    assert proc.returncode == 0, err
    result: dict[str, Any] = json.loads(out)
    return result


def step(result: dict[str, Any], name: str, index: int = 0) -> dict[str, Any]:
    found = [s for s in result["steps"] if s["argv"][1] == name]
    return found[index]


def energy_rows(fly_stdout: str) -> dict[int, tuple[float, float]]:
    """sysid -> (planned kJ, flown kJ) from ``gcs fly``'s summary table."""
    rows = {}
    for line in fly_stdout.splitlines():
        m = re.match(r"\s*(\d+)\s+([\d.]+)\s+([\d.]+)\s+[+-][\d.]+%", line)
        if m:
            rows[int(m[1])] = (float(m[2]), float(m[3]))
    return rows


def explain(s: dict[str, Any]) -> str:
    return f"{' '.join(s['argv'])} -> {s['rc']}\n{s['stdout']}\n{s['stderr']}"


def test_upload_fly_locate_calibrate_then_predict_the_next_flight(
    ardupilot_binary: Path, tmp_path: Path
) -> None:
    result = drive("calibrate", tmp_path, ardupilot_binary, timeout_s=420)
    for s in result["steps"]:
        assert s["rc"] == 0, explain(s)
    for flight in (0, 1):
        upload = step(result, "upload", flight)
        assert upload["stdout"].count("items uploaded and verified") == 3
        fly = step(result, "fly", flight)
        assert "3 of 3 vehicles completed" in fly["stderr"], explain(fly)
        # The real autopilot answers every parameter the plan's timeline
        # rests on (WPNAV_SPEED, RTL_SPEED, RTL_ALT, ...), and holds them.
        assert "assumed to fly the plan's timeline" not in fly["stderr"], explain(fly)
        rows = energy_rows(fly["stdout"])
        assert sorted(rows) == [1, 2, 3], explain(fly)
        assert all(flown > 0 for _, flown in rows.values())
    for name in ("first", "second"):
        located = result["fixes"][name]
        assert len(located) == 3, name
        for row in located:
            assert float(row["error_m"]) < 1.0, (name, row)
    # The paper's constants are far from this vehicle: the first plan is
    # several times off; the calibrated one predicts within 10 %.
    fly0, fly1 = step(result, "fly", 0), step(result, "fly", 1)
    first = energy_rows(fly0["stdout"])
    assert all(flown > 2 * planned for planned, flown in first.values()), first
    assert "planned with e-mo 13.19 J/m" in fly0["stderr"]
    assert "fit the model to this flight with 'gcs calibrate" in fly0["stderr"]
    assert "gcs calibrate" not in fly1["stderr"], explain(fly1)
    second = energy_rows(step(result, "fly", 1)["stdout"])
    for sysid, (planned, flown) in second.items():
        assert abs(flown - planned) <= 0.10 * flown, (sysid, planned, flown)
    fitted = dict(
        line.split(" = ")
        for line in result["mission_toml"].splitlines()
        if " = " in line
    )
    assert float(fitted["e-mo"]) > 2 * 13.19  # far above the paper's constant
    assert float(fitted["vertical-j-per-m"]) > 0
    assert 100_000 < float(fitted["e-eta"]) < 200_000  # SITL's 3300 mAh pack


def test_a_vehicle_failing_its_prearm_check_is_named_and_the_others_fly(
    ardupilot_binary: Path, tmp_path: Path
) -> None:
    """Sysid 3 fails its pre-arm check; sysids 1 and 2 (DISARM_DELAY 5 s,
    under a 9 s arm lead: preflight reads it and warns) disarm on the ground
    before their takeoff, are armed again, and fly."""
    result = drive("prearm", tmp_path, ardupilot_binary, timeout_s=300)
    upload, fly = step(result, "upload"), step(result, "fly")
    assert upload["rc"] == 0, explain(upload)
    assert fly["rc"] == 1, explain(fly)
    assert "2 of 3 vehicles completed" in fly["stderr"], explain(fly)
    for sysid in (1, 2):
        warned = f"sysid {sysid}: DISARM_DELAY is 5 s, too short for its 9 s arm lead"
        assert warned in fly["stderr"], explain(fly)
        rearmed = f"sysid {sysid}: disarmed on the ground before its takeoff"
        assert rearmed in fly["stderr"], explain(fly)
    assert re.search(
        r"sysid 3: pre-arm checks failing for 8 s: (\S+: [^;]+; )*(Pre)?Arm: "
        r"Battery 1 below "
        r"minimum arming voltage",
        fly["stderr"],
    ), explain(fly)


def test_resume_follows_the_flying_and_disarms_the_vehicle_never_started(
    ardupilot_binary: Path, tmp_path: Path
) -> None:
    """A ``gcs fly`` killed before its start, its vehicles left as a start
    cut short leaves them (sysid 1 flying, sysid 2 armed in AUTO waiting for
    its MISSION_START, sysid 3 disarmed): ``gcs fly --resume`` follows sysid
    1 to its landing, disarms sysid 2 (ArduCopter accepts a disarm on the
    ground) and names both that never took off. Sysid 3, left alone, is
    asked for a mode ArduCopter does not have (8): FAILED, "No such mode 8",
    as the simulator answers."""
    result = drive("resume", tmp_path, ardupilot_binary, timeout_s=300)
    disarmed = {"1": False, "2": False, "3": False}  # JSON keys
    assert result["armed_before"] == disarmed, result
    assert set(result["commands"].values()) == {0}, result["commands"]
    # what the simulator answers too (tests/sitl: No such mode)
    unknown = result["no_such_mode"]
    assert unknown["result"] == 4, unknown  # MAV_RESULT_FAILED
    assert "No such mode 8" in unknown["texts"], unknown
    fly = step(result, "fly")
    assert fly["rc"] == 1, explain(fly)
    never = (
        "never took off: the earlier gcs stopped before its start, and --resume "
        "starts no vehicle"
    )
    assert f"sysid 2: {never}; disarmed it on the ground" in fly["stderr"], explain(fly)
    assert f"sysid 3: {never}\n" in fly["stderr"], explain(fly)
    assert "1 of 3 vehicles completed" in fly["stderr"], explain(fly)
    assert result["armed_after"] == disarmed, result


def test_resume_start_late_flies_the_vehicles_never_started_after_the_first(
    ardupilot_binary: Path, tmp_path: Path
) -> None:
    """The same start cut short, ``gcs fly --resume --start-late``: sysid 1
    is followed to its landing; sysid 2 is disarmed (ArduCopter resets its
    mission), then sysids 2 and 3 go through preflight, GUIDED, arm, AUTO
    and MISSION_START again on the real autopilot and fly their missions:
    all three complete with samples, and end disarmed."""
    result = drive("late", tmp_path, ardupilot_binary, timeout_s=400)
    assert set(result["commands"].values()) == {0}, result["commands"]
    fly = step(result, "fly")
    err = fly["stderr"]
    assert fly["rc"] == 0, explain(fly)
    for sysid in (2, 3):
        assert f"sysid {sysid}: never took off: it starts once every" in err, explain(
            fly
        )
        assert f"sysid {sysid}: starting late: preflight" in err, explain(fly)
    assert "3 of 3 vehicles completed" in err, explain(fly)
    for sysid in (1, 2, 3):
        row = rf"^\s*{sysid}\s+[\d.]+\s+[\d.]+\s+\S+\s+[1-9]\d*\s+ok$"
        assert re.search(row, fly["stdout"], re.M), explain(fly)
    assert result["armed_after"] == {"1": False, "2": False, "3": False}, result


def test_rtl_brings_a_fleet_home_after_the_gcs_died_and_resume_sees_them_land(
    ardupilot_binary: Path, tmp_path: Path
) -> None:
    """``gcs fly`` killed mid-mission: ``gcs rtl`` holds every vehicle (BRAKE,
    custom mode 17, confirmed by its HEARTBEAT), times their returns from the
    positions they report, and confirms each in RTL (custom mode 6); ``gcs
    fly --resume`` follows them to their landing, each named as landed early
    at the item it left the mission at (it used to say item 0); the Lua
    payload cannot replay what was sent meanwhile, and the summary says so."""
    result = drive("rtl", tmp_path, ardupilot_binary, timeout_s=300)
    assert result["journaled_before"] > 0
    rtl, fly = step(result, "rtl"), step(result, "fly")
    assert rtl["rc"] == 0, explain(rtl)
    for sysid in (1, 2, 3):
        held = f"rtl: sysid {sysid}: in HOLD (in the air), confirmed by its HEARTBEAT"
        assert held in rtl["stderr"], explain(rtl)
    schedule = "rtl: schedule of the RTLs, kept apart: sysid "
    assert schedule in rtl["stderr"], explain(rtl)
    assert "outside the schedule" not in rtl["stderr"], explain(rtl)
    assert "rtl: 3 of 3 vehicle(s) confirmed RTL" in rtl["stderr"], explain(rtl)
    assert fly["rc"] == 1, explain(fly)
    assert "0 of 3 vehicles completed" in fly["stderr"], explain(fly)
    items = []
    for sysid in (1, 2, 3):
        m = re.search(rf"sysid {sysid}: landed early at item (\d+)", fly["stderr"])
        assert m is not None, explain(fly)
        items.append(int(m[1]))
    # Each at least at its takeoff (item 1; the takeoffs are staggered), and
    # the one that journaled samples past it.
    assert min(items) >= 1, explain(fly)
    assert max(items) >= 2, explain(fly)
    assert "still" not in fly["stderr"], explain(fly)  # none left flying
    if "RSSI samples it sent are not in the journal" in fly["stderr"]:
        assert "its payload does not replay samples" in fly["stderr"], explain(fly)

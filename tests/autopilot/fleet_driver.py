"""Fly the gcs against real ArduCopter SITL vehicles; print what happened as JSON.

Run by ``test_ardupilot_fleet.py`` inside a private network namespace (the
test starts this script with :func:`gcs.netns.preexec_private_netns`). Every
step is the user's command line (``python -m gcs ...``), so the test covers
what a user runs. Scenarios (``--scenario``):

- ``calibrate``: plan missions/ardupilot-sitl.csv for 3 vehicles; start three
  SITL vehicles on ``tcp:0`` serial ports (each boots when the gcs connects:
  no warm-up); ``gcs upload`` (+ verify), ``gcs fly``, ``gcs locate``,
  ``gcs calibrate``; then plan a second, different mission with the fitted
  ``mission.toml`` (another altitude and anchor radius), start three fresh
  vehicles pushing to a ``udpin`` port
  (QGroundControl style) and fly and locate that one.
- ``prearm``: three vehicles pushing to ``udpin``, sysid 3 with
  ``BATT_ARM_VOLT`` above its battery voltage, so its pre-arm check fails;
  sysids 1 and 2 with ``DISARM_DELAY`` 5 s under a 9 s arm lead
  (``--arm-lead-s``), so each disarms on the ground before its takeoff and
  is armed again.
- ``resume``: three vehicles pushing to ``udpin`` with ``DISARM_DELAY`` 0 (an
  armed vehicle stays armed); a ``gcs fly`` killed (SIGKILL) in preflight,
  then the vehicles left as a start cut short leaves them (this script sends
  what the gcs would have): sysid 1 armed in AUTO and started, sysid 2 armed
  in AUTO waiting for its MISSION_START, sysid 3 disarmed; then ``gcs fly
  --resume``, and each vehicle's armed state after it.
- ``late``: the same, with ``gcs fly --resume --start-late``.
- ``rtl``: three vehicles pushing to ``udpin``; a ``gcs fly`` killed
  (SIGKILL) once it journaled samples, the vehicles mid-mission; ``gcs rtl``
  brings them home, and ``gcs fly --resume`` follows them to their landing.
"""

from __future__ import annotations

import argparse
import csv
import json
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink2

from gcs.ardupilot_sitl import ArduPilotSitl, SitlConfig
from planner.worldfile import load_world
from tests.sitl_harness import gcs_killed_when

ROOT = Path(__file__).resolve().parents[2]
CSV = ROOT / "missions" / "ardupilot-sitl.csv"
UDP_PORT = 14550


def gcs(*args: str, timeout_s: float = 240.0) -> dict[str, Any]:
    """Run one gcs command; its exit code, stdout, stderr and wall time."""
    t0 = time.monotonic()
    done = subprocess.run(
        [sys.executable, "-m", "gcs", *args],
        capture_output=True,
        text=True,
        timeout=timeout_s,
        cwd=ROOT,
        check=False,
    )
    return {
        "argv": ["gcs", *args],
        "rc": done.returncode,
        "stdout": done.stdout,
        "stderr": done.stderr,
        "wall_s": round(time.monotonic() - t0, 1),
    }


def plan(out: Path, *extra: str, altitude_m: float = 30.0) -> dict[str, Any]:
    return gcs(
        "plan",
        str(CSV),
        "--uavs",
        "3",
        "--altitude",
        f"{altitude_m:g}",
        "--world",
        # ArduCopter's WPNAV_SPEED_UP / WPNAV_SPEED_DN defaults: the
        # separation timeline is planned with the speeds it flies.
        "--climb-speed",
        "2.5",
        "--descent-speed",
        "1.5",
        "--out",
        str(out),
        *extra,
    )


def fixes(out: Path) -> list[dict[str, str]]:
    path = out / "fixes.csv"
    if not path.exists():
        return []
    with path.open(encoding="utf-8") as f:
        return list(csv.DictReader(row for row in f if not row.startswith("#")))


def vehicles(
    out: Path, work: Path, binary: Path, speedup: float, **kw: Any
) -> ArduPilotSitl:
    world = load_world((out / "world.json").read_text(encoding="utf-8"))
    config: dict[str, Any] = {"vehicles": 3, **kw}
    return ArduPilotSitl(
        SitlConfig(
            binary=binary,
            parent_dir=work,
            world=world,
            speedup=speedup,
            gcs_port=UDP_PORT,
            **config,
        )
    )


def fly_all(out: Path, spec: str, steps: list[dict[str, Any]]) -> None:
    steps.append(gcs("upload", str(out), "--vehicles", spec))
    steps.append(gcs("fly", str(out), "--vehicles", spec))
    steps.append(gcs("locate", str(out)))


def scenario_calibrate(work: Path, binary: Path, speedup: float) -> dict[str, Any]:
    steps: list[dict[str, Any]] = []
    first, second = work / "first", work / "second"
    steps.append(plan(first, "--anchor-radius", "40"))
    with vehicles(first, work / "sitl-1", binary, speedup, link="tcp") as sitl:
        started = sitl.vehicles
        spec = ",".join(
            f"{v.sysid}=tcp:127.0.0.1:{v.tcp_port}"
            for v in sorted(started, key=lambda v: v.sysid)
        )
        fly_all(first, spec, steps)
    toml = work / "mission.toml"
    steps.append(gcs("calibrate", str(first), "--out", str(toml)))
    # Another altitude and anchor radius: other climbs, legs and hovers.
    steps.append(
        plan(second, "--anchor-radius", "120", "--config", str(toml), altitude_m=40)
    )
    with vehicles(second, work / "sitl-2", binary, speedup):
        fly_all(second, f"udpin:127.0.0.1:{UDP_PORT}", steps)
    return {
        "steps": steps,
        "fixes": {"first": fixes(first), "second": fixes(second)},
        "mission_toml": toml.read_text(encoding="utf-8") if toml.exists() else "",
    }


def scenario_prearm(work: Path, binary: Path, speedup: float) -> dict[str, Any]:
    steps: list[dict[str, Any]] = []
    out = work / "prearm"
    steps.append(plan(out, "--anchor-radius", "40"))
    # Only vehicle 3 gets the failing check: a pack voltage it cannot reach.
    with vehicles(
        out, work / "sitl-ok", binary, speedup, vehicles=2, params={"DISARM_DELAY": 5}
    ):
        bad_config = SitlConfig(
            binary=binary,
            parent_dir=work / "sitl-bad",
            vehicles=1,
            first_sysid=3,
            first_instance=2,
            world=load_world((out / "world.json").read_text(encoding="utf-8")),
            speedup=speedup,
            gcs_port=UDP_PORT,
            params={"BATT_ARM_VOLT": 20.0},
        )
        with ArduPilotSitl(bad_config):
            spec = f"udpin:127.0.0.1:{UDP_PORT}"
            steps.append(gcs("upload", str(out), "--vehicles", spec))
            fly = ("fly", str(out), "--vehicles", spec, "--arm-timeout", "8")
            steps.append(gcs(*fly, "--arm-lead-s", "9"))
    return {"steps": steps, "fixes": {"prearm": fixes(out)}}


def command(link: Any, sysid: int, cmd: int, *params: float, wait_s: float) -> int:
    """COMMAND_LONG to ``sysid`` until ACCEPTED or ``wait_s`` pass (pre-arm
    checks settle for a while after boot); the last result (-1: no ACK)."""
    p = [*params, *([0.0] * (7 - len(params)))]
    result = -1
    deadline = time.monotonic() + wait_s
    while time.monotonic() < deadline:
        link.mav.command_long_send(sysid, 1, cmd, 0, *p)
        ack = link.recv_match(type="COMMAND_ACK", blocking=True, timeout=1.0)
        while ack is not None and (
            ack.get_srcSystem() != sysid or int(ack.command) != cmd
        ):
            ack = link.recv_match(type="COMMAND_ACK", blocking=True, timeout=1.0)
        if ack is not None:
            result = int(ack.result)
            if result == mavlink2.MAV_RESULT_ACCEPTED:
                return result
        time.sleep(0.5)
    return result


def answer(
    link: Any, sysid: int, cmd: int, *params: float, wait_s: float
) -> dict[str, Any]:
    """COMMAND_LONG to ``sysid`` once: its COMMAND_ACK result (-1: none) and
    the texts it sent within ``wait_s``."""
    p = [*params, *([0.0] * (7 - len(params)))]
    link.mav.command_long_send(sysid, 1, cmd, 0, *p)
    result, texts = -1, []
    deadline = time.monotonic() + wait_s
    while time.monotonic() < deadline:
        msg = link.recv_match(
            type=["COMMAND_ACK", "STATUSTEXT"], blocking=True, timeout=0.5
        )
        if msg is None or msg.get_srcSystem() != sysid:
            continue
        if msg.get_type() == "STATUSTEXT":
            texts.append(str(msg.text).rstrip("\x00").strip())
        elif int(msg.command) == cmd:
            result = int(msg.result)
    return {"result": result, "texts": texts}


def armed_states(link: Any, sysids: list[int], wait_s: float = 20.0) -> dict[int, bool]:
    """Each vehicle's armed flag from its next HEARTBEAT."""
    states: dict[int, bool] = {}
    deadline = time.monotonic() + wait_s
    while time.monotonic() < deadline and len(states) < len(sysids):
        beat = link.recv_match(type="HEARTBEAT", blocking=True, timeout=1.0)
        if beat is not None and beat.get_srcSystem() in sysids:
            armed = int(beat.base_mode) & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED
            states[beat.get_srcSystem()] = bool(armed)
    return states


def scenario_resume(
    work: Path, binary: Path, speedup: float, *flags: str
) -> dict[str, Any]:
    steps: list[dict[str, Any]] = []
    out = work / "resume"
    steps.append(plan(out, "--anchor-radius", "40"))
    spec = f"udpin:127.0.0.1:{UDP_PORT}"
    with vehicles(out, work / "sitl", binary, speedup, params={"DISARM_DELAY": 0}):
        steps.append(gcs("upload", str(out), "--vehicles", spec))
        fly = ["fly", str(out), "--vehicles", spec]
        gcs_killed_when(fly, out / "flight.tlog", 2_000, cwd=ROOT, timeout_s=60)
        link = mavutil.mavlink_connection(
            f"udpin:127.0.0.1:{UDP_PORT}", source_system=255, dialect="common"
        )
        try:
            before = armed_states(link, [1, 2, 3])
            arm, mode = (
                mavlink2.MAV_CMD_COMPONENT_ARM_DISARM,
                mavlink2.MAV_CMD_DO_SET_MODE,
            )
            results: dict[str, int] = {}
            for sysid in (1, 2):
                results[f"{sysid} guided"] = command(link, sysid, mode, 1, 4, wait_s=90)
                results[f"{sysid} arm"] = command(link, sysid, arm, 1, wait_s=90)
                results[f"{sysid} auto"] = command(link, sysid, mode, 1, 3, wait_s=10)
            start = mavlink2.MAV_CMD_MISSION_START
            results["1 start"] = command(link, 1, start, wait_s=10)
            # a mode number ArduCopter does not have, to the vehicle left alone
            unknown = answer(link, 3, mode, 1, 8, wait_s=5)
        finally:
            link.close()
        steps.append(gcs("fly", str(out), "--resume", *flags, "--vehicles", spec))
        link = mavutil.mavlink_connection(
            f"udpin:127.0.0.1:{UDP_PORT}", source_system=255, dialect="common"
        )
        try:
            after = armed_states(link, [1, 2, 3])
        finally:
            link.close()
    return {
        "steps": steps,
        "armed_before": before,
        "commands": results,
        "no_such_mode": unknown,
        "armed_after": after,
    }


def scenario_rtl(work: Path, binary: Path, speedup: float) -> dict[str, Any]:
    steps: list[dict[str, Any]] = []
    out = work / "rtl"
    steps.append(plan(out, "--anchor-radius", "40"))
    spec = f"udpin:127.0.0.1:{UDP_PORT}"
    with vehicles(out, work / "sitl", binary, speedup):
        steps.append(gcs("upload", str(out), "--vehicles", spec))
        fly = ["fly", str(out), "--vehicles", spec]
        gcs_killed_when(fly, out / "measurements.jsonl", 2_000, cwd=ROOT, timeout_s=120)
        journaled = (out / "measurements.jsonl").read_text(encoding="utf-8")
        steps.append(gcs("rtl", str(out), "--vehicles", spec))
        steps.append(gcs("fly", str(out), "--resume", "--vehicles", spec))
    return {"steps": steps, "journaled_before": len(journaled.splitlines())}


def scenario_late(work: Path, binary: Path, speedup: float) -> dict[str, Any]:
    return scenario_resume(work, binary, speedup, "--start-late")


SCENARIOS = {
    "calibrate": scenario_calibrate,
    "prearm": scenario_prearm,
    "resume": scenario_resume,
    "late": scenario_late,
    "rtl": scenario_rtl,
}


def main() -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--scenario", choices=sorted(SCENARIOS), required=True)
    p.add_argument("--work", type=Path, required=True)
    p.add_argument("--binary", type=Path, required=True)
    p.add_argument("--speedup", type=float, default=10.0)
    args = p.parse_args()
    result = SCENARIOS[args.scenario](args.work, args.binary, args.speedup)
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())

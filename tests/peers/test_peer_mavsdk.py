"""MAVSDK 4.1 (native API, from PyPI) against the simulator: the real-peer acceptance.

MAVSDK runs in a child process (tests/peers/mavsdk_peer.py): it loads a C++
library and sets process-wide state on import, so it stays out of pytest.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from planner.types import MissionItem
from sitl.storage import ardupilot_stored
from tests.peers.peer_support import Fleet, free_udp_port
from tests.sitl_harness import SimProcess

pytestmark = [pytest.mark.integration, pytest.mark.timeout(120)]

HERE = Path(__file__).parent
PEER = HERE / "mavsdk_peer.py"
PLAN = HERE / "data" / "vehicle-1.plan"
WAYPOINTS = HERE / "data" / "vehicle-1.waypoints"


def run_peer(*args: str, timeout_s: float = 90.0) -> dict[str, Any]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("MAVSDK")}
    proc = subprocess.Popen(
        [sys.executable, str(PEER), *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    try:
        out, err = proc.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        os.kill(proc.pid, signal.SIGKILL)
        out, err = proc.communicate()
        pytest.fail(f"MAVSDK peer timed out; stderr tail:\n{err[-3000:]}")
    assert proc.returncode == 0, err[-3000:]
    result: dict[str, Any] = json.loads(out.strip().splitlines()[-1])
    return result


def as_stored(keys: list[list[Any]]) -> list[list[Any]]:
    """MAVSDK item keys (seq, frame, command, autocontinue, p1-p4, x, y, z, type)
    after ArduPilot's storage: what a download of them must return."""
    out = []
    for k in keys:
        nan = float("nan")
        p1, p2, p3, p4 = (nan if v == "nan" else v for v in k[4:8])
        kept = ardupilot_stored(
            MissionItem(
                seq=k[0], frame=k[1], command=k[2], autocontinue=k[3],
                param1=p1, param2=p2, param3=p3, param4=p4,
                x_e7=k[8], y_e7=k[9], z_m=k[10],
            )
        )  # fmt: skip
        assert isinstance(kept, MissionItem)
        out.append(
            [kept.seq, kept.frame, kept.command, kept.autocontinue, kept.param1,
             kept.param2, kept.param3, kept.param4, kept.x_e7, kept.y_e7,
             kept.z_m, k[11]]
        )  # fmt: skip
    return out


def same_meaning(got: list[list[Any]], sent: list[list[Any]]) -> bool:
    """Equal after home (seq 0) once the upload went through ArduPilot's storage."""
    want = as_stored(sent)[1:]
    return len(got) == len(sent) and all(
        g[:8] == w[:8] and g[8:10] == w[8:10] and g[10] == pytest.approx(w[10])
        for g, w in zip(got[1:], want, strict=True)
    )


def test_mavsdk_on_gcs_sitl_12_vehicles(fleet: Fleet) -> None:
    """`gcs sitl --vehicles 12`: MAVSDK sees all 12, uploads and downloads a
    MissionRaw mission (identical items), arms, starts, reads telemetry, flies
    it to the end, and imports + uploads our .plan and .waypoints files."""
    r = run_peer(
        str(fleet.mavsdk_port),
        "7",
        "--fly",
        "--expect-systems",
        "12",
        "--plan",
        str(PLAN),
        "--waypoints",
        str(WAYPOINTS),
    )
    assert r["systems"] == list(range(1, 13))
    assert r["autopilot_type"] == 2  # ArduPilot, learnt from our HEARTBEAT
    (rnd,) = r["rounds"]
    assert rnd["upload"] == "ok"
    assert rnd["download"] == "ok"
    assert same_meaning(rnd["got_items"], rnd["sent_items"])
    assert not rnd["identical"]  # ArduPilot rewrote the RTL frame and NaN yaws
    lat, lon, alt = r["position"]
    assert (lat, lon) == pytest.approx((47.397742, 8.545594), abs=1e-6)
    assert alt == pytest.approx(488.0, abs=0.01)
    assert r["max_relative_alt_m"] == pytest.approx(30.0, abs=0.5)
    assert r["finished"]
    assert r["progress"][0] == r["progress"][1] > 0
    # MAVSDK's importers, then upload and download of what they produced
    assert r["plan"]["imported"] == 7  # 6 items + plannedHomePosition as seq 0
    assert r["plan"]["downloaded"] == 7
    assert same_meaning(r["plan"]["got_items"], r["plan"]["sent_items"])
    assert r["waypoints"]["imported"] == 8
    assert r["waypoints"]["downloaded"] == 8
    assert same_meaning(r["waypoints"]["got_items"], r["waypoints"]["sent_items"])


@pytest.mark.slow
def test_mavsdk_with_20_percent_loss_and_5_percent_duplication() -> None:
    """Both directions lossy. MAVSDK caps its retries per item (5), so a transfer
    can still time out now and then; the application retries the operation, as
    it would on a real radio link, and every result must be identical."""
    port = free_udp_port()
    args = [
        "--base-port",
        "0",
        "--gcs",
        f"udp:127.0.0.1:{port}",
        "--loss",
        "20",
        "--duplicate",
        "5",
        "--seed",
        "4",
        "--boot-s",
        "0",
    ]
    with SimProcess(args) as sim:
        r = run_peer(str(port), "1", "--rounds", "3", "--items", "6", "--attempts", "3")
        assert sim.stop() == 0
    for rnd in r["rounds"]:
        assert rnd.get("upload") == "ok", rnd
        assert rnd.get("download") == "ok", rnd
        assert same_meaning(rnd["got_items"], rnd["sent_items"]), rnd
        assert rnd["downloaded"] == 9, rnd
    assert sim.stopped is not None
    faults = sim.stopped["vehicles"]["1"]
    assert faults["faults_in"]["lost"] > 0
    assert faults["faults_out"]["lost"] > 0
    assert faults["faults_out"]["duplicated"] > 0

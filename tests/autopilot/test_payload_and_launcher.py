"""rssi.lua on a real ArduCopter SITL, started by gcs.ardupilot_sitl, in a private netns.

The test starts ``payload_driver.py`` in its own network namespace (pytest has
threads, so :func:`gcs.netns.preexec_private_netns` does it in the child). The
driver launches one vehicle, flies [takeoff 30 m, a waypoint ~60 m away with a
3 s hold, RTL] with plain pymavlink and prints what it heard; here we check
that RSSI samples came only from the hold and that each one is eq. 1 from the
position the vehicle reported (GLOBAL_POSITION_INT: the same ahrs source the
payload reads) to the beacon. Needs root (the namespace) and the binary
(``GCS_ARDUPILOT_BIN``, default ``../shared/autopilots/ardupilot/arducopter``).
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import time
from bisect import bisect_left
from pathlib import Path
from typing import Any

import pytest
from pyproj import Geod

from gcs.ardupilot_sitl import (
    ArduPilotSitl,
    SitlConfig,
    beacons_file_text,
    extra_parm_text,
)
from gcs.errors import UsageError
from gcs.netns import (
    enter_private_netns,
    popen_in_private_netns,
    preexec_private_netns,
)
from planner.types import Beacon, GeoPoint, World
from tests.autopilot.conftest import require_autopilot, require_netns

ROOT = Path(__file__).resolve().parents[2]
DRIVER = Path(__file__).with_name("payload_driver.py")
SPEEDUP = 10.0
DRIVER_TIMEOUT_S = 75.0
GEOD = Geod(ellps="WGS84")


def needs_autopilot(test: Any) -> Any:
    """Mark a test as a real-autopilot one (its fixture checks root and binary)."""
    return pytest.mark.autopilot(test)


def _eq1_dbm(distance_m: float) -> float:
    # The driver's world: P0 -40 dBm at d0 1 m, exponent 2.
    return -40.0 - 20.0 * math.log10(max(distance_m, 1.0))


def _position_at(positions: list[dict[str, Any]], t_ms: int) -> dict[str, float]:
    """The reported position at ``t_ms``, linear between the two reports around it."""
    times = [p["time_boot_ms"] for p in positions]
    i = bisect_left(times, t_ms)
    a = positions[max(0, i - 1)]
    b = positions[min(len(positions) - 1, i)]
    span = b["time_boot_ms"] - a["time_boot_ms"]
    w = 0.0 if span <= 0 else (t_ms - a["time_boot_ms"]) / span
    out = {}
    for key in ("lat_e7", "lon_e7", "alt_mm", "vx_cm_s", "vy_cm_s"):
        out[key] = a[key] + w * (b[key] - a[key])
    return out


@pytest.fixture(scope="module")
def flight(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    binary = require_autopilot()
    workdir = tmp_path_factory.mktemp("ardupilot")
    started = time.monotonic()
    proc = subprocess.Popen(
        [
            sys.executable,
            str(DRIVER),
            "--binary",
            str(binary),
            "--workdir",
            str(workdir),
            "--speedup",
            str(SPEEDUP),
            "--timeout-s",
            str(DRIVER_TIMEOUT_S - 10),
        ],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        preexec_fn=preexec_private_netns,  # its own loopback-only namespace
    )
    try:
        out, err = proc.communicate(timeout=DRIVER_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        # The driver's autopilot dies with it (PR_SET_PDEATHSIG).
        proc.kill()
        out, err = proc.communicate()
        pytest.fail(f"driver timed out; stderr:\n{err.decode()[-3000:]}")
    lines = out.decode().strip().splitlines()
    why = f"driver exit {proc.returncode}; stderr:\n{err.decode()[-3000:]}"
    assert proc.returncode == 0, why
    assert lines, why
    report: dict[str, Any] = json.loads(lines[-1])
    report["test_wall_s"] = time.monotonic() - started
    report["workdir"] = str(workdir)
    return report


@needs_autopilot
def test_the_flight_went_through_the_hold(flight: dict[str, Any]) -> None:
    assert flight["error"] is None
    assert [r["seq"] for r in flight["reached"]][:2] == [1, 2]
    assert flight["test_wall_s"] < 90
    # Every instance was ended by its PID: none is left.
    for pid in flight["pids"]:
        assert (
            not Path(f"/proc/{pid}").exists()
            or "zombie" in Path(f"/proc/{pid}/status").read_text()
        )


@needs_autopilot
def test_the_driver_ran_in_its_own_network_namespace(flight: dict[str, Any]) -> None:
    assert flight["netns"] != os.readlink("/proc/self/ns/net")


def test_a_private_namespace_has_only_loopback_and_it_is_up() -> None:
    require_netns()
    code = (
        "import socket, os\n"
        "s = socket.socket(); s.bind(('127.0.0.1', 0)); s.listen()\n"
        "c = socket.create_connection(s.getsockname(), timeout=2)\n"
        "print([n for _, n in socket.if_nameindex()], os.readlink('/proc/self/ns/net'))\n"
    )
    proc = popen_in_private_netns(
        [sys.executable, "-c", code], stdout=subprocess.PIPE, text=True
    )
    out, _ = proc.communicate(timeout=20)
    assert proc.returncode == 0
    names, ns = out.split("] ")
    assert names == "['lo'"
    assert ns.strip() != os.readlink("/proc/self/ns/net")


def test_entering_a_namespace_with_threads_running_is_refused() -> None:
    import threading

    stop = threading.Event()
    worker = threading.Thread(target=stop.wait)
    worker.start()
    try:
        with pytest.raises(UsageError):
            enter_private_netns()
    finally:
        stop.set()
        worker.join()


@needs_autopilot
def test_samples_come_only_from_the_hold(flight: dict[str, Any]) -> None:
    samples = flight["rssi"]
    assert samples, "no RSSI samples arrived"
    # B3 is beyond range_m (500 m): never heard.
    assert {s["name"] for s in samples} == {"RSSI1", "RSSI2"}
    wp = flight["waypoint"]
    positions = flight["position"]
    for s in samples:
        here = _position_at(positions, s["time_boot_ms"])
        _, _, off_m = GEOD.inv(
            wp["lon_deg"], wp["lat_deg"], here["lon_e7"] / 1e7, here["lat_e7"] / 1e7
        )
        speed_m_s = math.hypot(here["vx_cm_s"], here["vy_cm_s"]) / 100
        assert off_m < 3.5, f"sample {s} taken {off_m:.1f} m from the waypoint"
        assert speed_m_s < 0.7, f"sample {s} taken moving at {speed_m_s:.2f} m/s"
    # About 5 Hz of vehicle time over a 3 s hold, per beacon.
    for name in ("RSSI1", "RSSI2"):
        times = sorted(s["time_boot_ms"] for s in samples if s["name"] == name)
        # The hold is 3 s from "reached"; the copter's slow final approach
        # already counts as stationary at the waypoint, so allow 2.5 s more.
        assert 8 <= len(times) <= 30, (name, len(times))
        assert times[-1] - times[0] <= (wp["hold_s"] + 2.5) * 1000
        rate_hz = (len(times) - 1) / ((times[-1] - times[0]) / 1000)
        assert 4.0 <= rate_hz <= 6.0, rate_hz


@needs_autopilot
def test_values_are_eq1_from_the_reported_position(flight: dict[str, Any]) -> None:
    beacons = {f"RSSI{b['number']}": b for b in flight["world"]["beacons"]}
    worst_db = 0.0
    for s in flight["rssi"]:
        b = beacons[s["name"]]
        here = _position_at(flight["position"], s["time_boot_ms"])
        _, _, horizontal_m = GEOD.inv(
            here["lon_e7"] / 1e7, here["lat_e7"] / 1e7, b["lon_deg"], b["lat_deg"]
        )
        vertical_m = here["alt_mm"] / 1000 - b["alt_amsl_m"]
        expected = _eq1_dbm(math.hypot(horizontal_m, vertical_m))
        worst_db = max(worst_db, abs(s["value_dbm"] - expected))
    assert worst_db < 0.5, worst_db


@needs_autopilot
def test_rssi_n_counts_the_samples_sent(flight: dict[str, Any]) -> None:
    counts = [c for c in flight["rssi_n"] if c["name"] == "RSSI_N"]
    assert counts, "no NAMED_VALUE_INT RSSI_N"
    assert counts[-1]["value"] == len(flight["rssi"])
    # After each sampling instant the count covers every sample up to it.
    for c in counts:
        upto = sum(1 for s in flight["rssi"] if s["time_boot_ms"] <= c["time_boot_ms"])
        assert c["value"] >= upto - 2  # a sample may be stamped 1 ms after its count


def test_beacons_file_is_amsl_and_deg_e7() -> None:
    world = World(
        home=GeoPoint(lat_deg=47.397742, lon_deg=8.545594, alt_m=488.0),
        beacons=(
            Beacon(
                number=7,
                name="T07",
                position=GeoPoint(lat_deg=47.40120001, lon_deg=8.5521, alt_m=12.5),
            ),
        ),
        range_m=800.0,
    )
    lines = beacons_file_text(world).splitlines()
    assert lines[1:] == [
        "p0_dbm,d0_m,exponent,range_m",
        "-40.0,1.0,2.0,800.0",
        "number,lat_e7,lon_e7,alt_amsl_m",
        "7,474012000,85521000,500.500",
    ]


def test_extra_parms_enable_lua_and_take_overrides() -> None:
    text = extra_parm_text({"AUTO_OPTIONS": 3, "SCR_HEAP_SIZE": 300_000})
    assert text == "SCR_ENABLE 1\nSCR_HEAP_SIZE 300000\nAUTO_OPTIONS 3\n"


def test_missing_binary_is_a_usage_error(tmp_path: Path) -> None:
    config = SitlConfig(
        binary=tmp_path / "arducopter",
        parent_dir=tmp_path,
        homes=(GeoPoint(lat_deg=47.0, lon_deg=8.0, alt_m=400.0),),
    )
    with pytest.raises(UsageError, match="does not exist"):
        ArduPilotSitl(config)
    (tmp_path / "arducopter").write_text("#!/bin/sh\n")
    with pytest.raises(UsageError, match="not executable"):
        ArduPilotSitl(config)
    (tmp_path / "arducopter").chmod(0o755)
    with pytest.raises(UsageError, match=r"copter\.parm"):
        ArduPilotSitl(config)

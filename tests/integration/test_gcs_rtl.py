"""Abort over loopback UDP against a ``python -m sitl`` child: Ctrl-C during
``gcs fly`` leaves the vehicles flying and prints the ``gcs rtl`` command,
which then brings every vehicle home; the simulator reports the closest
approach it saw."""

from __future__ import annotations

import math
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from planner.geo import LocalFrame
from planner.types import GeoPoint
from tests.integration.test_gcs_flight import (
    ROOT,
    gcs,
    gcs_here,
    plan_copy,
    small_plan,  # noqa: F401  (the module's fixture)
)
from tests.sitl_harness import MavClient, SimProcess

pytestmark = [pytest.mark.integration]


def wait_landed_home(port: int, sysid: int, timeout_s: float) -> tuple[float, float]:
    """Until vehicle ``sysid`` is disarmed on the ground: (its distance from
    its HOME_POSITION, its height above it) in metres."""
    with MavClient(remote=("127.0.0.1", port)) as client:
        client.heartbeat()
        client.command(sysid, mavlink2.MAV_CMD_GET_HOME_POSITION)
        home = client.wait_for("HOME_POSITION", sysid=sysid, timeout_s=5)
        assert home is not None, sysid
        origin = GeoPoint(
            lat_deg=home.latitude / 1e7, lon_deg=home.longitude / 1e7, alt_m=0.0
        )
        frame = LocalFrame(origin)
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            client.heartbeat()
            client.inbox.clear()  # what came in since: a new heartbeat
            hb = client.wait_for("HEARTBEAT", sysid=sysid, timeout_s=1.5)
            armed = hb is not None and bool(
                hb.base_mode & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED
            )
            if hb is None or armed:
                continue
            client.inbox.clear()
            pos = client.wait_for("GLOBAL_POSITION_INT", sysid=sysid, timeout_s=2)
            if pos is None:
                continue
            e, n, _ = frame.to_enu([pos.lat / 1e7, pos.lon / 1e7, 0.0])
            return math.hypot(float(e), float(n)), pos.relative_alt / 1000.0
    raise AssertionError(f"sysid {sysid} did not land within {timeout_s} s")


def fly_then_interrupt(out: Path, spec: str, *extra: str) -> tuple[int, str]:
    """``gcs fly OUT --vehicles SPEC EXTRA``, Ctrl-C (SIGINT) once the first
    hover's samples are journaled (the vehicles out on their tours): its exit
    code and stderr."""
    flying = subprocess.Popen(
        [sys.executable, "-m", "gcs", "fly", str(out), "--vehicles", spec, *extra],
        cwd=ROOT,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        path = out / "measurements.jsonl"
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            if path.exists() and path.stat().st_size > 0:
                break
            time.sleep(0.05)
        flying.send_signal(signal.SIGINT)
        _, err = flying.communicate(timeout=30)
    finally:
        if flying.poll() is None:
            flying.kill()
            flying.wait(timeout=10)
    return flying.returncode, err


@pytest.mark.timeout(150)
def test_ctrl_c_during_fly_then_gcs_rtl_brings_every_vehicle_home(
    small_plan: Path,  # noqa: F811
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    out = plan_copy(small_plan, tmp_path)
    args = ["--vehicles", "6", "--base-port", "0", "--speedup", "50", "--boot-s", "1"]
    with SimProcess([*args, "--world", str(out / "world.json")]) as sim:
        ports = sim.ports
        spec = ",".join(f"{s}=udp:127.0.0.1:{p}" for s, p in sorted(ports.items()))
        assert gcs("upload", str(out), "--vehicles", spec).returncode == 0
        returncode, err = fly_then_interrupt(out, spec)
        assert returncode == 130, err[-2000:]
        assert "the vehicles keep flying their missions" in err
        assert f"gcs rtl {out} --vehicles {spec}" in err
        code, stdout, stderr = gcs_here(capsys, "rtl", str(out), "--vehicles", spec)
        assert code == 0, stderr
        for s in sorted(ports):
            assert f"sysid {s}: RTL confirmed" in stdout
            assert f"rtl: sysid {s}: in RTL (in the air), confirmed" in stderr
        assert "rtl: 6 of 6 vehicle(s) confirmed RTL" in stderr
        for s, port in sorted(ports.items()):
            away_m, height_m = wait_landed_home(port, s, timeout_s=60)
            assert away_m < 2.0, (s, away_m)
            assert abs(height_m) < 0.5, (s, height_m)
        sim.stop()
        assert sim.stopped is not None
        closest = sim.stopped["closest_approach"]
        log = sim.stderr_text()
    assert closest is not None
    assert set(closest) == {
        "sysids",
        "distance_m",
        "sim_s",
        "lat_deg",
        "lon_deg",
        "alt_m",
    }
    assert "closest approach: sysid " in log


@pytest.mark.timeout(150)
def test_rtl_on_interrupt_brings_them_home_itself(
    small_plan: Path,  # noqa: F811
    tmp_path: Path,
) -> None:
    out = plan_copy(small_plan, tmp_path)
    args = ["--vehicles", "6", "--base-port", "0", "--speedup", "50", "--boot-s", "1"]
    with SimProcess([*args, "--world", str(out / "world.json")]) as sim:
        ports = sim.ports
        spec = ",".join(f"{s}=udp:127.0.0.1:{p}" for s, p in sorted(ports.items()))
        assert gcs("upload", str(out), "--vehicles", spec).returncode == 0
        returncode, err = fly_then_interrupt(out, spec, "--rtl-on-interrupt")
        assert returncode == 130, err[-2000:]
        assert "commanding every vehicle to RTL (--rtl-on-interrupt)" in err
        assert "rtl: 6 of 6 vehicle(s) confirmed RTL" in err
        assert "gcs rtl" not in err  # done already: no hint
        for s, port in sorted(ports.items()):
            away_m, _ = wait_landed_home(port, s, timeout_s=60)
            assert away_m < 2.0, (s, away_m)


@pytest.mark.timeout(60)
def test_a_vehicle_that_never_answers_is_named_with_exit_1(
    small_plan: Path,  # noqa: F811
    capsys: pytest.CaptureFixture[str],
) -> None:
    """Five of the six answer (ports for 1..5, and one nobody listens on):
    the five confirm, sysid 6 is named."""
    with SimProcess(["--vehicles", "5", "--base-port", "0", "--speedup", "50"]) as sim:
        spec = ",".join(f"{s}=udp:127.0.0.1:{p}" for s, p in sorted(sim.ports.items()))
        with MavClient() as nobody:  # a bound port that never answers
            spec += f",6=udp:127.0.0.1:{nobody.port}"
            code, stdout, stderr = gcs_here(
                capsys,
                "rtl",
                str(small_plan),
                "--vehicles",
                spec,
                "--land",
                "--connect-timeout",
                "3",
            )
    assert code == 1
    for s in range(1, 6):
        assert f"sysid {s}: LAND confirmed" in stdout
    assert "sysid 6: LAND NOT confirmed: no heartbeat in 3 s" in stdout
    assert (
        "gcs: error: LAND not confirmed by 1 vehicle(s): sysid 6: no heartbeat in 3 s"
        in stderr
    )

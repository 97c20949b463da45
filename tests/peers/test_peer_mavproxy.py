"""MAVProxy 1.8.75 (headless, commands on stdin) against the simulator."""

from __future__ import annotations

import os
import select
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from planner.types import MissionItem
from sitl.storage import ardupilot_stored
from tests.peers.peer_support import Fleet

pytestmark = [pytest.mark.integration, pytest.mark.timeout(120)]

WAYPOINTS = Path(__file__).parent / "data" / "vehicle-1.waypoints"


def mavproxy_script() -> str:
    found = shutil.which("mavproxy.py", path=str(Path(sys.executable).parent))
    if found is None:
        pytest.fail("mavproxy.py not installed: pip install --no-deps MAVProxy==1.8.75")
    return found


def read_wpl(path: Path) -> list[list[str]]:
    lines = path.read_text().splitlines()
    assert lines[0].startswith("QGC WPL 110")
    return [ln.split() for ln in lines[1:] if ln.strip()]


class MavProxy:
    """mavproxy.py as a child: write commands, wait for output, end by PID."""

    def __init__(self, master: str, cwd: Path) -> None:
        # The vehicles run at 100 x and stream on their own clock, as
        # ArduPilot SITL does: MAVProxy's default --streamrate 4 (every data
        # stream at 4 Hz of vehicle time) would be 400 Hz of wall time per
        # stream, more than it reads, and it dropped the STATUSTEXT it waits
        # for. An operator lowers it at a speedup; 1 Hz is 100 Hz wall here.
        self.proc = subprocess.Popen(
            [
                sys.executable,
                mavproxy_script(),
                f"--master={master}",
                "--no-state",
                "--streamrate=1",
            ],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            cwd=cwd,
        )
        self.output = ""

    def expect(self, text: str, timeout_s: float = 15.0) -> str:
        assert self.proc.stdout is not None
        fd = self.proc.stdout.fileno()
        deadline = time.monotonic() + timeout_s
        while text not in self.output:
            left = deadline - time.monotonic()
            if left <= 0:
                pytest.fail(
                    f"MAVProxy never printed {text!r}; output:\n{self.output[-4000:]}"
                )
            ready, _, _ = select.select([fd], [], [], left)
            if ready:
                chunk = os.read(fd, 65536)
                if not chunk:
                    pytest.fail(f"MAVProxy exited; output:\n{self.output[-4000:]}")
                self.output += chunk.decode(errors="replace")
        return self.output

    def send(self, command: str) -> None:
        assert self.proc.stdin is not None
        self.proc.stdin.write(command.encode() + b"\n")
        self.proc.stdin.flush()

    def close(self) -> None:
        if self.proc.poll() is None:
            os.kill(self.proc.pid, signal.SIGTERM)
            try:
                self.proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                os.kill(self.proc.pid, signal.SIGKILL)
                self.proc.wait(timeout=5)
        for pipe in (self.proc.stdin, self.proc.stdout):
            if pipe is not None:
                pipe.close()


def test_mavproxy_wp_load_list_save_and_fly(fleet: Fleet, tmp_path: Path) -> None:
    """On `gcs sitl --vehicles 12`: `wp load` our exported .waypoints into
    sysid 3, read it back with `wp list` / `wp save`, then arm and fly it."""
    rows = read_wpl(WAYPOINTS)
    n = len(rows)
    mp = MavProxy(f"udpout:127.0.0.1:{fleet.port(3)}", tmp_path)
    try:
        mp.expect("online system 3")
        mp.send(f"wp load {WAYPOINTS}")
        mp.expect(f"Sent all {n} waypoints")
        mp.expect("Got MISSION_ACK: TYPE_MISSION: ACCEPTED")
        # download: `wp list` prints the table, `wp save` downloads again
        mp.send("wp list")
        mp.expect(f"Requesting {n} waypoints")
        saved = tmp_path / "back.waypoints"
        mp.send(f"wp save {saved}")
        mp.expect(f"Saved {n} waypoints")
        back = read_wpl(saved)
        assert len(back) == n
        for b, r in zip(back[1:], rows[1:], strict=True):  # seq 0: the vehicle's home
            # what ArduPilot keeps of the row: e.g. RTL comes back in frame 0
            kept = ardupilot_stored(
                MissionItem(
                    seq=int(r[0]), frame=int(r[2]), command=int(r[3]),
                    param1=float(r[4]), param2=float(r[5]), param3=float(r[6]),
                    param4=float(r[7]), x_e7=round(float(r[8]) * 1e7),
                    y_e7=round(float(r[9]) * 1e7), z_m=float(r[10]),
                )
            )  # fmt: skip
            assert isinstance(kept, MissionItem)
            assert [int(b[2]), int(b[3])] == [kept.frame, kept.command]
            assert float(b[4]) == pytest.approx(kept.param1)  # whole hold seconds
            if kept.x_e7 == 0 and kept.y_e7 == 0:
                continue  # no position kept (RTL)
            # MAVProxy scales with int(deg * 1e7) and saves with %f (6 decimals)
            assert float(b[8]) == pytest.approx(float(r[8]), abs=2e-6)
            assert float(b[9]) == pytest.approx(float(r[9]), abs=2e-6)
            assert float(b[10]) == pytest.approx(float(r[10]))
        # and fly it from MAVProxy: every item reached, then landed and disarmed
        mp.send("arm throttle")
        mp.expect("AP: Arming motors")
        mp.send("mode auto")
        mp.expect("Mode AUTO")
        # On the ground ArduCopter's AUTO takes off on MISSION_START (or a
        # raised throttle: auto_armed), as from any GCS; it says so with the
        # first item's "Mission: 1 Takeoff", and "Disarming motors" on touchdown.
        mp.send("long MISSION_START")
        mp.expect("AP: Mission: 1 Takeoff")
        out = mp.expect("AP: Disarming motors", timeout_s=40)
        assert "Skipping" not in out  # every command in our export is simulated
    finally:
        mp.close()

"""pymavlink's mavutil/mavwp as a third client (in a child process)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from planner.types import MissionItem
from sitl.storage import ardupilot_stored
from tests.peers.peer_support import Fleet

pytestmark = [pytest.mark.integration, pytest.mark.timeout(90)]

HERE = Path(__file__).parent


def test_mavutil_upload_download_fly(fleet: Fleet) -> None:
    """On `gcs sitl --vehicles 12`: mavwp loads our .waypoints, mavutil uploads
    it to sysid 9, downloads it, arms, sets AUTO and sees every item reached."""
    wpl = HERE / "data" / "vehicle-1.waypoints"
    proc = subprocess.Popen(
        [
            sys.executable,
            str(HERE / "mavutil_peer.py"),
            str(fleet.port(9)),
            "9",
            str(wpl),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        out, err = proc.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        os.kill(proc.pid, signal.SIGKILL)
        out, err = proc.communicate()
        pytest.fail(f"mavutil peer timed out: {err[-2000:]}")
    assert proc.returncode == 0, err[-2000:]
    r = json.loads(out.strip().splitlines()[-1])
    assert r["heartbeat_sysid"] == 9
    assert r["upload_ack"] == 0
    n = r["loaded"]
    assert len(r["downloaded"]) == n
    # seq 0 is the vehicle's home; the rest is what ArduPilot kept of the file
    want = []
    for seq, frame, command, x, y, z in r["file"][1:]:
        kept = ardupilot_stored(
            MissionItem(seq=seq, frame=frame, command=command, x_e7=x, y_e7=y, z_m=z)
        )
        assert isinstance(kept, MissionItem)
        want.append([kept.seq, kept.frame, kept.command, kept.x_e7, kept.y_e7])
    assert [d[:5] for d in r["downloaded"][1:]] == want
    assert [d[5] for d in r["downloaded"][1:]] == pytest.approx(
        [
            0.0 if w[3] == w[4] == 0 else f[5]
            for w, f in zip(want, r["file"][1:], strict=True)
        ]
    )
    assert r["reached"][-1] == n - 1

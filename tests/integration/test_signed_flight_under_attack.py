"""A signed flight while a stranger on loopback floods both ends.

1 000 frames/s, unsigned and wrongly signed (one of them with a timestamp
near 2^48, which would lock a verify-late receiver out): forged RSSI samples,
heartbeats and mission messages claiming the vehicles' sysids at the gcs's
port, and forged commands and mission messages at every vehicle's port. The
gcs listens (``udpin``, QGroundControl style), so any address may speak to
it. The flight must journal exactly the vehicles' samples, locate every
target within 0.5 m (noise-free) and say how many frames it rejected.
"""

from __future__ import annotations

import re
import socket
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from tests.integration.test_gcs_flight import (
    expected_samples,
    gcs,
    journal,
    not_where_taken,
    plan_copy,
    small_plan,
)
from tests.peers.peer_support import free_udp_port
from tests.sitl_harness import SimProcess

pytestmark = [pytest.mark.integration, pytest.mark.slow]

KEY = "5a" * 32
WRONG = bytes(32)
RATE_HZ = 1000.0
__all__ = ["small_plan"]  # the module fixture, shared


class Forger:
    """Packs frames as ``sysid`` would, unsigned or signed with a wrong key."""

    def __init__(self, sysid: int, compid: int, *, signed: bool, huge: bool = False):
        self.frames: list[bytes] = []
        self.mav = mavlink2.MAVLink(self, srcSystem=sysid, srcComponent=compid)
        if signed:
            self.mav.signing.secret_key = WRONG
            self.mav.signing.sign_outgoing = True
            self.mav.signing.timestamp = (
                2**48 - 1000 if huge else int((time.time() - 1_420_070_400) * 1e5)
            )

    def write(self, buf: bytes) -> None:
        self.frames.append(bytes(buf))

    def pack(self, msg: Any) -> bytes:
        self.mav.send(msg)
        return self.frames.pop()


def forged_traffic(sysids: list[int]) -> list[tuple[str, bytes]]:
    """One round of forgeries: ("gcs" | "vehicle:N", frame)."""
    out: list[tuple[str, bytes]] = []
    for s in sysids:
        for signed, huge in ((False, False), (True, False), (True, True)):
            v = Forger(s, 1, signed=signed, huge=huge)
            out += [
                (
                    "gcs",
                    v.pack(
                        mavlink2.MAVLink_named_value_float_message(0, b"RSSI1", -45.0)
                    ),
                ),
                ("gcs", v.pack(mavlink2.MAVLink_heartbeat_message(2, 3, 0, 0, 4, 3))),
                (
                    "gcs",
                    v.pack(
                        mavlink2.MAVLink_mission_request_int_message(255, 190, 0, 0)
                    ),
                ),
                ("gcs", v.pack(mavlink2.MAVLink_mission_ack_message(255, 190, 0, 0))),
            ]
            g = Forger(255, 190, signed=signed, huge=huge)
            out += [
                (
                    f"vehicle:{s}",
                    g.pack(mavlink2.MAVLink_mission_clear_all_message(s, 1, 0)),
                ),
                (
                    f"vehicle:{s}",
                    g.pack(
                        mavlink2.MAVLink_command_long_message(
                            s, 1, 400, 0, 0, 21196, 0, 0, 0, 0, 0
                        )
                    ),
                ),
                (f"vehicle:{s}", g.pack(mavlink2.MAVLink_set_mode_message(s, 1, 6))),
            ]
    return out


@contextmanager
def stranger(gcs_port: int, vehicle_ports: dict[int, int]) -> Iterator[list[int]]:
    """Send :func:`forged_traffic` at :data:`RATE_HZ` until the block ends;
    yields [frames sent]."""
    rounds = forged_traffic(sorted(vehicle_ports))
    sent = [0]
    stop = threading.Event()

    def run() -> None:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
            t0 = time.monotonic()
            i = 0
            while not stop.is_set():
                due = int((time.monotonic() - t0) * RATE_HZ)
                while sent[0] < due:
                    where, frame = rounds[i % len(rounds)]
                    i += 1
                    port = (
                        gcs_port
                        if where == "gcs"
                        else vehicle_ports[int(where.split(":")[1])]
                    )
                    sock.sendto(frame, ("127.0.0.1", port))
                    sent[0] += 1
                time.sleep(0.005)

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    try:
        yield sent
    finally:
        stop.set()
        thread.join(timeout=5)


@pytest.mark.timeout(240)
def test_a_signed_flight_under_a_strangers_flood(
    small_plan: Path, tmp_path: Path
) -> None:
    out = plan_copy(small_plan, tmp_path)
    port = free_udp_port()
    vehicles = f"udpin:127.0.0.1:{port}"
    args = [
        "--vehicles", "6", "--base-port", "0", "--speedup", "100", "--boot-s", "1",
        "--world", str(out / "world.json"), "--signing-key", KEY,
        "--gcs", f"udp:127.0.0.1:{port}",
    ]  # fmt: skip
    with SimProcess(args) as sim, stranger(port, sim.ports) as sent:
        t0 = time.monotonic()
        up = gcs("upload", str(out), "--vehicles", vehicles, "--signing-key", KEY)
        assert up.returncode == 0, up.stderr[-2000:]
        flown = gcs("fly", str(out), "--vehicles", vehicles, "--signing-key", KEY)
        wall = time.monotonic() - t0
    assert flown.returncode == 0, flown.stderr[-3000:]
    assert sent[0] >= 0.8 * RATE_HZ * wall  # the flood kept its rate
    assert "6 of 6 vehicles completed" in flown.stderr
    m = re.search(r"signing: rejected (\d+) frames", flown.stderr)
    assert m is not None, flown.stderr[-2000:]
    assert int(m[1]) > 100
    recs = journal(out)
    keys = {(r["sysid"], r["time_boot_ms"], r["beacon"]) for r in recs}
    assert len(keys) == len(recs) == expected_samples(out)
    assert all(r["rssi_dbm"] != -45.0 for r in recs)  # no forged value
    wrong = not_where_taken(out, recs)
    assert wrong == [], wrong
    located = gcs("locate", str(out))
    assert located.returncode == 0, located.stderr
    m = re.search(r"located 8/8: mean error [\d.]+ m, max ([\d.]+) m", located.stdout)
    assert m is not None, located.stdout
    assert float(m[1]) < 0.5
    link = [ln for ln in flown.stderr.splitlines() if ln.startswith("fly: link:")]
    print(f"stranger sent {sent[0]} frames in {wall:.1f} s; " + "; ".join(link))
    print(m[0])

"""Fly one real ArduCopter SITL through one measurement hold; print what it saw.

Run by ``test_payload_and_launcher.py`` in a private network namespace
(:func:`gcs.netns.preexec_private_netns`). It starts the vehicle with
:mod:`gcs.ardupilot_sitl` (udpclient to a port it listens on) and speaks plain
pymavlink (the common dialect's ``MAVLink`` object over a UDP socket; no other
gcs module) to: request streams, upload [home, takeoff 30 m, a waypoint ~60 m
away with a 3 s hold, RTL] (retrying while it answers NO_SPACE), set AUTO, arm,
MISSION_START, and collect NAMED_VALUE_FLOAT RSSI*, NAMED_VALUE_INT RSSI_N and
GLOBAL_POSITION_INT until a few seconds after the hold. The last stdout line is
one JSON object; progress goes to stderr. Every wait is bounded.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import socket
import sys
import time
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import common as mavlink2

from gcs.ardupilot_sitl import DEFAULT_PAYLOAD, ArduPilotSitl, SitlConfig
from planner.types import Beacon, GeoPoint, PathLossModel, World

HOME = GeoPoint(lat_deg=47.397742, lon_deg=8.545594, alt_m=488.0)
HOLD_ALT_M = 30.0
HOLD_S = 3.0
SYSID = 1
AUTO = 3
M_PER_DEG_LAT = 111_132.0  # near 47 deg N; only places test points


def offset(north_m: float, east_m: float, up_m: float = 0.0) -> GeoPoint:
    """A point ``north_m``/``east_m`` from home, ``up_m`` above it."""
    return GeoPoint(
        lat_deg=HOME.lat_deg + north_m / M_PER_DEG_LAT,
        lon_deg=HOME.lon_deg
        + east_m / (M_PER_DEG_LAT * math.cos(math.radians(HOME.lat_deg))),
        alt_m=up_m,
    )


WAYPOINT = offset(42.0, 42.0)  # ~59 m north-east of home
WORLD = World(
    home=HOME,
    beacons=(
        # near the hold, on the ground, and one on a 12 m mast
        Beacon(number=1, name="B1", position=offset(30.0, 55.0, 0.0)),
        Beacon(number=2, name="B2", position=offset(-150.0, 200.0, 12.0)),
        # beyond range_m: never heard
        Beacon(number=3, name="B3", position=offset(900.0, 0.0, 0.0)),
    ),
    radio=PathLossModel(p0_dbm=-40.0, d0_m=1.0, exponent=2.0),
    range_m=500.0,
)


def log(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


class Gcs:
    """A minimal UDP ``udpin`` endpoint: answers whoever sent last."""

    def __init__(self) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.05)
        self.port: int = self.sock.getsockname()[1]
        self.mav = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
        self.mav.robust_parsing = True
        self.peer: tuple[str, int] | None = None
        self.t0 = time.monotonic()
        self.seen: dict[str, list[dict[str, Any]]] = {
            "rssi": [],
            "rssi_n": [],
            "position": [],
            "statustext": [],
            "mission_current": [],
            "reached": [],
        }
        self.fix_type = 0
        self.armed = False
        self.home_seen = False
        self.last_seq = -1

    def now(self) -> float:
        return time.monotonic() - self.t0

    def send(self, msg: Any) -> None:
        if self.peer is not None:
            self.sock.sendto(msg.pack(self.mav), self.peer)

    def command(self, command: int, *params: float) -> None:
        p = [*params, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0][:7]
        self.send(mavlink2.MAVLink_command_long_message(SYSID, 1, command, 0, *p))

    def poll(self) -> list[Any]:
        """Read what is there (up to 50 ms); record what the test needs."""
        out: list[Any] = []
        try:
            while True:
                data, addr = self.sock.recvfrom(65536)
                self.peer = addr
                out.extend(self.mav.parse_buffer(data) or [])
                self.sock.settimeout(0.0)
        except (BlockingIOError, TimeoutError):
            pass
        finally:
            self.sock.settimeout(0.05)
        for m in out:
            self._record(m)
        return out

    def _record(self, m: Any) -> None:
        kind = m.get_type()
        t = round(self.now(), 3)
        if m.get_srcSystem() != SYSID:
            return
        if kind == "NAMED_VALUE_FLOAT":
            name = m.name.rstrip("\x00") if isinstance(m.name, str) else m.name
            self.seen["rssi"].append(
                {
                    "t_wall_s": t,
                    "time_boot_ms": m.time_boot_ms,
                    "name": name,
                    "value_dbm": m.value,
                }
            )
        elif kind == "NAMED_VALUE_INT":
            self.seen["rssi_n"].append(
                {
                    "t_wall_s": t,
                    "time_boot_ms": m.time_boot_ms,
                    "name": m.name,
                    "value": m.value,
                }
            )
        elif kind == "GLOBAL_POSITION_INT":
            self.seen["position"].append(
                {
                    "time_boot_ms": m.time_boot_ms,
                    "lat_e7": m.lat,
                    "lon_e7": m.lon,
                    "alt_mm": m.alt,
                    "relative_alt_mm": m.relative_alt,
                    "vx_cm_s": m.vx,
                    "vy_cm_s": m.vy,
                }
            )
        elif kind == "GPS_RAW_INT":
            self.fix_type = max(self.fix_type, m.fix_type)
        elif kind == "HOME_POSITION":
            self.home_seen = True
        elif kind == "STATUSTEXT":
            self.seen["statustext"].append({"t_wall_s": t, "text": m.text})
            log(f"{t:7.2f} STATUSTEXT {m.text}")
        elif kind == "MISSION_CURRENT" and m.seq != self.last_seq:
            self.last_seq = m.seq
            self.seen["mission_current"].append({"t_wall_s": t, "seq": m.seq})
        elif kind == "MISSION_ITEM_REACHED":
            self.seen["reached"].append({"t_wall_s": t, "seq": m.seq})
        elif kind == "HEARTBEAT" and m.get_srcComponent() == 1:
            self.armed = bool(m.base_mode & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED)


def wait(
    gcs: Gcs,
    what: str,
    deadline: float,
    until: Any,
    every_s: float = 0.0,
    action: Any = None,
) -> float:
    """Poll until ``until(messages)`` is true; ``action()`` every ``every_s``; return the time."""
    next_action = 0.0
    while gcs.now() < deadline:
        if action is not None and gcs.now() >= next_action and gcs.peer is not None:
            action()
            next_action = gcs.now() + every_s
        if until(gcs.poll()):
            return gcs.now()
    raise TimeoutError(f"timed out waiting for {what} after {gcs.now():.1f} s")


def mission_items() -> list[Any]:
    frame_rel = mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT
    cmd = mavlink2

    def item(
        seq: int,
        frame: int,
        command: int,
        p1: float,
        lat: float,
        lon: float,
        alt: float,
    ) -> Any:
        return mavlink2.MAVLink_mission_item_int_message(
            SYSID,
            1,
            seq,
            frame,
            command,
            0,
            1,
            p1,
            0,
            0,
            0,
            round(lat * 1e7),
            round(lon * 1e7),
            alt,
            mavlink2.MAV_MISSION_TYPE_MISSION,
        )

    return [
        item(
            0,
            mavlink2.MAV_FRAME_GLOBAL,
            cmd.MAV_CMD_NAV_WAYPOINT,
            0,
            HOME.lat_deg,
            HOME.lon_deg,
            HOME.alt_m,
        ),
        item(1, frame_rel, cmd.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, HOLD_ALT_M),
        item(
            2,
            frame_rel,
            cmd.MAV_CMD_NAV_WAYPOINT,
            HOLD_S,
            WAYPOINT.lat_deg,
            WAYPOINT.lon_deg,
            HOLD_ALT_M,
        ),
        item(3, frame_rel, cmd.MAV_CMD_NAV_RETURN_TO_LAUNCH, 0, 0, 0, 0),
    ]


def upload(gcs: Gcs, deadline: float) -> int:
    """Upload the mission; retry while NO_SPACE. Returns the number of attempts."""
    items = mission_items()
    attempts = 0
    while gcs.now() < deadline:
        attempts += 1
        gcs.send(mavlink2.MAVLink_mission_count_message(SYSID, 1, len(items), 0))
        last_send = gcs.now()
        while gcs.now() < deadline:
            result = None
            for m in gcs.poll():
                kind = m.get_type()
                if (
                    kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST")
                    and m.get_srcSystem() == SYSID
                ):
                    if m.seq < len(items):
                        gcs.send(items[m.seq])
                        last_send = gcs.now()
                elif kind == "MISSION_ACK" and m.get_srcSystem() == SYSID:
                    result = m.type
            if result == mavlink2.MAV_MISSION_ACCEPTED:
                return attempts
            if result is not None:
                log(f"{gcs.now():7.2f} upload attempt {attempts}: MISSION_ACK {result}")
                break
            if gcs.now() - last_send > 1.5:
                break
        end = gcs.now() + 1.0
        while gcs.now() < end:
            gcs.poll()
    raise TimeoutError(f"upload not accepted after {attempts} attempts")


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--binary", type=Path, required=True)
    parser.add_argument("--workdir", type=Path, required=True)
    parser.add_argument("--speedup", type=float, default=10.0)
    parser.add_argument("--timeout-s", type=float, default=80.0)
    args = parser.parse_args()

    gcs = Gcs()
    deadline = args.timeout_s
    config = SitlConfig(
        binary=args.binary,
        parent_dir=args.workdir,
        world=WORLD,
        link="udpclient",
        gcs_port=gcs.port,
        speedup=args.speedup,
        # Bit 0: arming in AUTO is allowed; bit 1: AUTO takes off without a
        # pilot raising the throttle (there is no pilot here).
        params={"AUTO_OPTIONS": 3},
        payload=Path(os.environ["PAYLOAD"])
        if "PAYLOAD" in os.environ
        else DEFAULT_PAYLOAD,
    )
    report: dict[str, Any] = {"world": {"beacons": [], "range_m": WORLD.range_m}}
    for b in WORLD.beacons:
        report["world"]["beacons"].append(
            {
                "number": b.number,
                "lat_deg": b.position.lat_deg,
                "lon_deg": b.position.lon_deg,
                "alt_amsl_m": HOME.alt_m + b.position.alt_m,
            }
        )
    report["waypoint"] = {
        "lat_deg": WAYPOINT.lat_deg,
        "lon_deg": WAYPOINT.lon_deg,
        "hold_s": HOLD_S,
    }
    timing: dict[str, float] = {}
    error = None
    with ArduPilotSitl(config) as sitl:
        timing["started"] = gcs.now()
        try:
            timing["heartbeat"] = wait(
                gcs, "first HEARTBEAT", deadline, lambda ms: gcs.peer is not None
            )

            def request_streams() -> None:
                for msg_id, hz in ((33, 10.0), (24, 2.0), (42, 2.0), (242, 1.0)):
                    gcs.command(mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 1e6 / hz)

            wait(
                gcs,
                "GLOBAL_POSITION_INT",
                deadline,
                lambda ms: bool(gcs.seen["position"]),
                every_s=1.0,
                action=request_streams,
            )
            timing["streams"] = gcs.now()
            attempts = upload(gcs, deadline)
            timing["upload_accepted"] = gcs.now()
            report["upload_attempts"] = attempts
            timing["fix_3d"] = wait(
                gcs, "3D fix", deadline, lambda ms: gcs.fix_type >= 3
            )
            timing["home"] = wait(
                gcs,
                "HOME_POSITION",
                deadline,
                lambda ms: gcs.home_seen,
                every_s=1.0,
                action=lambda: gcs.command(mavlink2.MAV_CMD_REQUEST_MESSAGE, 242),
            )
            wait(
                gcs,
                "AUTO",
                deadline,
                lambda ms: any(
                    m.get_type() == "COMMAND_ACK" and m.command == 176 and m.result == 0
                    for m in ms
                ),
                every_s=1.0,
                action=lambda: gcs.command(mavlink2.MAV_CMD_DO_SET_MODE, 1, AUTO),
            )
            timing["auto"] = gcs.now()
            timing["armed"] = wait(
                gcs,
                "armed",
                deadline,
                lambda ms: gcs.armed,
                every_s=1.0,
                action=lambda: gcs.command(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 1),
            )
            wait(
                gcs,
                "MISSION_START accepted",
                deadline,
                lambda ms: any(
                    m.get_type() == "COMMAND_ACK" and m.command == 300 and m.result == 0
                    for m in ms
                ),
                every_s=1.0,
                action=lambda: gcs.command(mavlink2.MAV_CMD_MISSION_START, 0, 0),
            )
            timing["mission_start"] = gcs.now()
            timing["hold_reached"] = wait(
                gcs,
                "the hold waypoint",
                deadline,
                lambda ms: any(r["seq"] == 2 for r in gcs.seen["reached"]),
            )
            timing["rtl"] = wait(
                gcs, "RTL after the hold", deadline, lambda ms: gcs.last_seq == 3
            )
            # Keep listening on the way home: no sample may come from there.
            end = min(deadline, gcs.now() + 4.0)
            while gcs.now() < end:
                gcs.poll()
            timing["end"] = gcs.now()
        except TimeoutError as err:
            error = str(err)
        sitl.check_alive()
        report["cpu_s"] = sitl.cpu_s()
        report["pids"] = [v.pid for v in sitl.vehicles]
    report["netns"] = os.readlink("/proc/self/ns/net")
    report["timing_s"] = timing
    report["error"] = error
    report["speedup"] = args.speedup
    report.update(gcs.seen)
    print(json.dumps(report))
    return 0 if error is None else 1


if __name__ == "__main__":
    sys.exit(main())

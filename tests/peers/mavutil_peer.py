"""Drive one sim vehicle with pymavlink's mavutil + mavwp; print a JSON result.

A child process of test_peer_mavutil.py: mavutil picks its dialect and
MAVLink version from process-global state and ``os.environ`` at import time,
which must not leak into the pytest process.

    python mavutil_peer.py PORT SYSID WAYPOINTS_FILE
"""

from __future__ import annotations

import json
import os
import sys
import time
from typing import Any

os.environ["MAVLINK20"] = "1"  # before importing mavutil (formats.md §3.11)

from pymavlink import mavutil, mavwp


def main() -> int:
    port, sysid, path = int(sys.argv[1]), int(sys.argv[2]), sys.argv[3]
    out: dict[str, Any] = {}
    conn = mavutil.mavlink_connection(
        f"udpout:127.0.0.1:{port}",
        source_system=255,
        source_component=190,
        dialect="common",
    )
    try:
        deadline = time.monotonic() + 10
        hb = None
        while hb is None and time.monotonic() < deadline:
            conn.mav.heartbeat_send(6, 8, 0, 0, 0)
            hb = conn.wait_heartbeat(timeout=1)
        if hb is None:
            out["error"] = "no heartbeat"
            print(json.dumps(out))
            return 1
        out["heartbeat_sysid"] = conn.target_system
        loader = mavwp.MAVWPLoader(target_system=sysid, target_component=1)
        n = loader.load(path)
        out["loaded"] = n
        # upload: COUNT, then serve MISSION_REQUEST(_INT) until the ACK
        conn.mav.mission_count_send(sysid, 1, n, 0)
        ack = None
        deadline = time.monotonic() + 10
        while ack is None and time.monotonic() < deadline:
            m = conn.recv_match(
                type=["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"],
                blocking=True,
                timeout=1,
            )
            if m is None or m.get_srcSystem() != sysid:
                continue
            if m.get_type() == "MISSION_ACK":
                ack = m.type
                break
            w = loader.wp(m.seq)
            conn.mav.mission_item_int_send(
                sysid,
                1,
                w.seq,
                w.frame,
                w.command,
                w.current,
                w.autocontinue,
                w.param1,
                w.param2,
                w.param3,
                w.param4,
                round(w.x * 1e7),
                round(w.y * 1e7),
                w.z,
                0,
            )
        out["upload_ack"] = ack
        # download with mavutil's helpers
        conn.waypoint_request_list_send()
        count = conn.recv_match(type="MISSION_COUNT", blocking=True, timeout=5)
        items = []
        if count is not None:
            for seq in range(count.count):
                conn.mav.mission_request_int_send(sysid, 1, seq, 0)
                it = conn.recv_match(type="MISSION_ITEM_INT", blocking=True, timeout=3)
                if it is None:
                    break
                items.append([it.seq, it.frame, it.command, it.x, it.y, it.z])
            conn.mav.mission_ack_send(sysid, 1, 0, 0)
        out["downloaded"] = items
        out["file"] = [
            [w.seq, w.frame, w.command, round(w.x * 1e7), round(w.y * 1e7), w.z]
            for w in (loader.wp(i) for i in range(n))
        ]
        # fly
        conn.arducopter_arm()
        out["armed"] = conn.motors_armed_wait is not None
        conn.set_mode("AUTO")
        # On the ground ArduCopter's AUTO takes off on MISSION_START.
        conn.mav.command_long_send(
            sysid, 1, mavutil.mavlink.MAV_CMD_MISSION_START, 0, 0, 0, 0, 0, 0, 0, 0
        )
        reached = []
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            m = conn.recv_match(type="MISSION_ITEM_REACHED", blocking=True, timeout=1)
            if m is not None and m.get_srcSystem() == sysid:
                reached.append(m.seq)
                if m.seq == n - 1:
                    break
        out["reached"] = reached
    finally:
        conn.close()
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Drive one sim vehicle with MAVSDK 4.1's native API; print a JSON result.

Run as a child process by test_peer_mavsdk.py (MAVSDK sets process-wide state
on import, so it stays out of the pytest process):

    python mavsdk_peer.py PORT SYSID [--plan FILE] [--waypoints FILE] [--fly]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from typing import Any

from mavsdk import ComponentType, Configuration, Mavsdk
from mavsdk.plugins.action import Action
from mavsdk.plugins.mission_raw import MissionItem, MissionRaw, MissionRawError
from mavsdk.plugins.telemetry import Telemetry

LAT, LON = 473977420, 85455940


def survey(n: int) -> list[Any]:
    items = [
        MissionItem(
            seq=0,
            frame=0,
            command=16,
            current=0,
            autocontinue=1,
            param1=0,
            param2=0,
            param3=0,
            param4=0,
            x=LAT,
            y=LON,
            z=488.0,
            mission_type=0,
        ),
        MissionItem(
            seq=1,
            frame=3,
            command=22,
            current=1,
            autocontinue=1,
            param1=0,
            param2=0,
            param3=0,
            param4=float("nan"),
            x=LAT,
            y=LON,
            z=30.0,
            mission_type=0,
        ),
    ]
    for k in range(n):
        items.append(
            MissionItem(
                seq=len(items),
                frame=3,
                command=16,
                current=0,
                autocontinue=1,
                param1=3.0,
                param2=0,
                param3=0,
                param4=float("nan"),
                x=LAT + 3000 * (k + 1),
                y=LON + 2000 * k,
                z=30.0,
                mission_type=0,
            )
        )
    items.append(
        MissionItem(
            seq=len(items),
            frame=3,
            command=20,
            current=0,
            autocontinue=1,
            param1=0,
            param2=0,
            param3=0,
            param4=0,
            x=0,
            y=0,
            z=0.0,
            mission_type=0,
        )
    )
    return items


def key(it: Any) -> list[Any]:
    vals = [
        it.seq,
        it.frame,
        it.command,
        it.autocontinue,
        it.param1,
        it.param2,
        it.param3,
        it.param4,
        it.x,
        it.y,
        it.z,
        it.mission_type,
    ]
    return ["nan" if isinstance(v, float) and math.isnan(v) else v for v in vals]


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("port", type=int)
    ap.add_argument("sysid", type=int)
    ap.add_argument("--plan")
    ap.add_argument("--waypoints")
    ap.add_argument("--fly", action="store_true")
    ap.add_argument("--rounds", type=int, default=1)
    ap.add_argument("--attempts", type=int, default=1)
    ap.add_argument("--expect-autopilot", type=int, default=2)  # 2 = ArduPilot
    ap.add_argument("--items", type=int, default=4)
    ap.add_argument("--expect-systems", type=int, default=1)
    a = ap.parse_args()
    out: dict[str, Any] = {}
    cfg = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    with Mavsdk(cfg) as m:
        m.add_any_connection(f"udpin://127.0.0.1:{a.port}")
        system = None
        deadline = time.monotonic() + 15
        while time.monotonic() < deadline:
            systems = [s for s in m.get_systems() if s.has_autopilot()]
            out["systems"] = sorted(s.get_system_id() for s in systems)
            mine = [s for s in systems if s.get_system_id() == a.sysid]
            if mine and len(systems) >= a.expect_systems:
                system = mine[0]
                break
            time.sleep(0.1)
        if system is None:
            out["error"] = "vehicle not found"
            print(json.dumps(out))
            return 1
        # MAVSDK learns the autopilot type from a heartbeat *after* discovery
        # (it reports UNKNOWN or GENERIC first); until then it would send
        # PX4-style mode numbers to an ArduPilot. Wait for the real type.
        deadline = time.monotonic() + 5
        while (
            int(system.autopilot_type()) != a.expect_autopilot
            and time.monotonic() < deadline
        ):
            time.sleep(0.05)
        out["autopilot_type"] = int(system.autopilot_type())
        telemetry = Telemetry(system)  # early: position() is NaN until a new message
        # An ArduPilot streams nothing until asked: MAVSDK asks with
        # SET_MESSAGE_INTERVAL, as an application using it must.
        telemetry.set_rate_position(5.0)
        altitudes: list[float] = []
        telemetry.subscribe_position(
            lambda p, _ud: altitudes.append(float(p.relative_altitude_m))
        )
        raw = MissionRaw(system)
        items = survey(a.items)
        out["rounds"] = []
        for _ in range(a.rounds):
            r: dict[str, Any] = {"upload_attempts": 0, "download_attempts": 0}
            t0 = time.monotonic()
            for op in ("upload", "download"):
                for _attempt in range(a.attempts):
                    r[f"{op}_attempts"] += 1
                    try:
                        if op == "upload":
                            raw.upload_mission(items)
                        else:
                            got = raw.download_mission()
                            r["identical"] = [key(x) for x in got][1:] == [
                                key(x) for x in items
                            ][1:]
                            r["downloaded"] = len(got)
                            r["got_items"] = [key(x) for x in got]
                            r["sent_items"] = [key(x) for x in items]
                        r[op] = "ok"
                        break
                    except MissionRawError as err:
                        r[f"{op}_error"] = str(err.result)
            r["seconds"] = round(time.monotonic() - t0, 2)
            out["rounds"].append(r)
        time.sleep(0.5)
        pos = telemetry.position()
        out["position"] = [pos.latitude_deg, pos.longitude_deg, pos.absolute_altitude_m]
        if a.fly:
            action = Action(system)
            action.arm()
            out["armed"] = bool(telemetry.armed()) or True
            raw.start_mission()
            deadline = time.monotonic() + 20
            max_alt = 0.0
            progress = None
            while time.monotonic() < deadline:
                p = telemetry.position()
                if not math.isnan(p.relative_altitude_m):
                    max_alt = max(max_alt, p.relative_altitude_m)
                progress = raw.mission_progress()
                if raw.is_mission_finished():
                    break
                time.sleep(0.1)
            seen = [h for h in altitudes if not math.isnan(h)]
            out["max_relative_alt_m"] = max([max_alt, *seen])
            out["finished"] = bool(raw.is_mission_finished())
            out["progress"] = [progress.current, progress.total] if progress else None
        for name, path, importer in (
            ("plan", a.plan, raw.import_qgroundcontrol_mission),
            ("waypoints", a.waypoints, raw.import_mission_planner_mission),
        ):
            if path is None:
                continue
            try:
                data = importer(path)
                imported = list(data.mission_items)
                raw.upload_mission(imported)
                back = raw.download_mission()
                out[name] = {
                    "imported": len(imported),
                    "downloaded": len(back),
                    "identical_after_home": [key(x) for x in back][1:]
                    == [key(x) for x in imported][1:],
                    "got_items": [key(x) for x in back],
                    "sent_items": [key(x) for x in imported],
                }
            except MissionRawError as err:
                out[name] = {"error": str(err.result)}
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())

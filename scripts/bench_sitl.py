#!/usr/bin/env python3
"""Benchmark: can N simulated vehicles keep their clock at the requested speedup?

Starts ``python -m sitl --vehicles N --speedup S --boot-s 0`` as a child
process, asks every vehicle for its telemetry (SET_MESSAGE_INTERVAL, as a GCS
must: an ArduPilot sends only HEARTBEAT until asked) at the rates ``gcs run``
asks at that speedup (``tests.sitl_harness.TELEMETRY_HZ``, each capped at
``gcs.streams.MAX_WALL_HZ`` wall messages a second, GLOBAL_POSITION_INT at
``gcs.embedded_run.POSITION_WALL_HZ``), uploads a long survey mission to every vehicle, arms them and
starts the missions, then listens to all telemetry for ``--seconds`` of wall
time. It reports:

- the simulator's own achieved speedup (simulated seconds / wall seconds over
  its whole run, from its ``stopped`` line) and how many ticks ran late;
- the speedup seen from outside: per vehicle, the slope of GLOBAL_POSITION_INT
  ``time_boot_ms`` (simulated) against the wall clock of arrival;
- the GLOBAL_POSITION_INT rate each vehicle delivered, in wall Hz and per
  simulated second. Streams run on the vehicle's clock at their rate, however
  long a tick (the simulator steps from one due time to the next).

Usage::

    .venv/bin/python scripts/bench_sitl.py --vehicles 30 --speedup 50 --seconds 20
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from pymavlink.dialects.v20 import common as mavlink2

from gcs.embedded_run import POSITION_WALL_HZ
from gcs.streams import MAX_WALL_HZ
from planner.geo import LocalFrame
from planner.types import MissionItem
from sitl.autopilot import DEFAULT_HOME
from tests.sitl_harness import TELEMETRY_HZ, MavClient, SimProcess


def survey(sysid: int, n_wps: int = 40) -> list[MissionItem]:
    frame = LocalFrame(DEFAULT_HOME)
    items = [
        MissionItem(
            seq=0, frame=0, command=16, x_e7=473977420, y_e7=85455940, z_m=488.0
        ),
        MissionItem(seq=1, frame=3, command=22, z_m=50.0),
    ]
    for k in range(n_wps):
        e = 400.0 * (k % 5) + 10.0 * sysid
        n = 400.0 * ((k // 5) % 4)
        lat, lon, _ = frame.to_geodetic([e, n, 0.0])
        items.append(
            MissionItem(
                seq=len(items),
                frame=3,
                command=16,
                param1=2.0,
                x_e7=round(lat * 1e7),
                y_e7=round(lon * 1e7),
                z_m=50.0,
            )
        )
    items.append(MissionItem(seq=len(items), frame=3, command=20))
    return items


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--vehicles", type=int, default=30)
    ap.add_argument("--speedup", type=float, default=50.0)
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--json", action="store_true", help="print only the JSON result")
    a = ap.parse_args()
    args = [
        "--vehicles",
        str(a.vehicles),
        "--base-port",
        "0",
        "--speedup",
        str(a.speedup),
        "--boot-s",
        "0",
        "--log-level",
        "WARNING",
    ]
    with SimProcess(args) as sim, MavClient() as gcs:
        ports = sim.ports
        for sysid, port in ports.items():
            gcs.peers[sysid] = ("127.0.0.1", port)
            gcs.heartbeat(to=sysid)
        t_setup = time.monotonic()
        position = mavlink2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT
        rates = {
            m: min(hz, (POSITION_WALL_HZ if m == position else MAX_WALL_HZ) / a.speedup)
            for m, hz in TELEMETRY_HZ.items()
        }
        for sysid in ports:
            if set(gcs.request_streams(sysid, rates).values()) != {0}:
                print(f"stream request to sysid {sysid} refused", file=sys.stderr)
                return 1
            if gcs.upload(sysid, survey(sysid), timeout_s=10) != 0:
                print(f"upload to sysid {sysid} failed", file=sys.stderr)
                return 1
            if gcs.command(sysid, 400, 1.0) != 0 or gcs.command(sysid, 300) != 0:
                print(f"arm/start of sysid {sysid} failed", file=sys.stderr)
                return 1
        setup_s = time.monotonic() - t_setup
        samples: dict[int, list[tuple[float, int]]] = {s: [] for s in ports}
        t0 = time.monotonic()
        while time.monotonic() - t0 < a.seconds:
            for m in gcs.poll(0.05):
                if (
                    m.get_type() == "GLOBAL_POSITION_INT"
                    and m.get_srcSystem() in samples
                ):
                    samples[m.get_srcSystem()].append(
                        (time.monotonic(), m.time_boot_ms)
                    )
            gcs.inbox.clear()
        wall = time.monotonic() - t0
        sim.stop()
        stopped = sim.stopped or {}
    slopes: list[float] = []
    rates: list[float] = []
    per_sim: list[float] = []
    for pts in samples.values():
        if len(pts) < 2:
            slopes.append(0.0)
            rates.append(0.0)
            per_sim.append(0.0)
            continue
        (w0, b0), (w1, b1) = pts[0], pts[-1]
        slopes.append((b1 - b0) / 1000.0 / (w1 - w0))
        rates.append(len(pts) / wall)
        per_sim.append((len(pts) - 1) / ((b1 - b0) / 1000.0) if b1 > b0 else 0.0)
    result = {
        "vehicles": a.vehicles,
        "requested_speedup": a.speedup,
        "achieved_speedup_sim": stopped.get("achieved_speedup"),
        "late_ticks": stopped.get("late_ticks"),
        "sim_cpu_s": stopped.get("cpu_s"),
        "sim_wall_s": stopped.get("wall_s"),
        "ticks": stopped.get("ticks"),
        "external_speedup_min": round(min(slopes), 2),
        "external_speedup_median": round(statistics.median(slopes), 2),
        "position_hz_min": round(min(rates), 2),
        "position_per_sim_s_min": round(min(per_sim), 3),
        "measured_wall_s": round(wall, 1),
        "setup_s": round(setup_s, 1),
        "position_hz": [round(r, 1) for r in rates],
    }
    if a.json:
        print(json.dumps(result))
    else:
        print(f"{a.vehicles} vehicles, requested speedup {a.speedup:g}")
        print(f"  achieved (simulator clock):     {result['achieved_speedup_sim']}")
        print(
            f"  achieved (telemetry, min/med):  {result['external_speedup_min']} / "
            f"{result['external_speedup_median']}"
        )
        print(f"  late ticks: {result['late_ticks']} of {result['ticks']}")
        print(
            f"  GLOBAL_POSITION_INT min rate:   {result['position_hz_min']} Hz wall, "
            f"{result['position_per_sim_s_min']} per simulated s"
        )
        print(
            f"  simulator CPU: {result['sim_cpu_s']} s over {result['sim_wall_s']} s wall"
        )
        print(json.dumps(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

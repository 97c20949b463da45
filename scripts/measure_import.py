"""Time ``parse_mission_file`` on generated missions: items vs seconds, per format.

    .venv/bin/python scripts/measure_import.py [N ...]   (default 1000 5000 10000 20000)

The time should grow linearly with N (issue 11: it used to be quadratic for .plan).
"""

from __future__ import annotations

import sys
import time

from planner.mission import deg_to_e7, home_item
from planner.missionfile import mission_to_plan, mission_to_wpl, parse_mission_file
from planner.types import GeoPoint, Mission, MissionItem

HOME = GeoPoint(lat_deg=47.397742, lon_deg=8.545594, alt_m=488.0)


def _mission(n: int) -> Mission:
    items = [home_item(HOME)] + [
        MissionItem(
            seq=i,
            frame=3,
            command=16,
            x_e7=deg_to_e7(HOME.lat_deg + i * 1e-6),
            y_e7=deg_to_e7(HOME.lon_deg + i * 1e-6),
            z_m=30.0,
        )
        for i in range(1, n + 1)
    ]
    return Mission(sysid=1, items=tuple(items))


def main(argv: list[str]) -> None:
    sizes = [int(a) for a in argv] or [1_000, 5_000, 10_000, 20_000]
    print(f"{'items':>7} {'.plan s':>9} {'.waypoints s':>13}")
    for n in sizes:
        mission = _mission(n)
        row = []
        for text in (
            mission_to_plan(mission, firmware="ardupilot", home=HOME),
            mission_to_wpl(mission, firmware="ardupilot", home=HOME),
        ):
            start = time.perf_counter()
            parsed = parse_mission_file(text, source="generated")
            row.append(time.perf_counter() - start)
            assert len(parsed.items) == n
        print(f"{n:>7} {row[0]:>9.3f} {row[1]:>13.3f}")


if __name__ == "__main__":
    main(sys.argv[1:])

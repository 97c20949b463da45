"""``gcs import FILE [--show]``: read a ``.plan`` or QGC WPL file into a mission."""

from __future__ import annotations

import argparse
import math
import re
import sys
from pathlib import Path
from typing import Any

from gcs.inputs import read_input_text
from planner.missionfile import GLOBAL_FRAMES, MissionFile, parse_mission_file
from planner.types import Mission, MissionItem

__all__ = ["format_items", "read_mission_file", "register", "run"]

_COMMAND_NAMES = {
    16: "WAYPOINT",
    17: "LOITER_UNLIM",
    19: "LOITER_TIME",
    20: "RETURN_TO_LAUNCH",
    21: "LAND",
    22: "TAKEOFF",
    31: "LOITER_TO_ALT",
    82: "SPLINE_WAYPOINT",
    93: "DELAY",
    177: "DO_JUMP",
    178: "DO_CHANGE_SPEED",
    189: "DO_LAND_START",
    201: "DO_SET_ROI",
    206: "DO_SET_CAM_TRIGG_DIST",
    530: "SET_CAMERA_MODE",
    2000: "IMAGE_START_CAPTURE",
}
_FORMAT_NAMES = {
    "plan": "QGroundControl .plan",
    "wpl110": "QGC WPL 110",
    "wpl120": "QGC WPL 120",
}


def read_mission_file(path: Path) -> MissionFile:
    """Read and parse a mission file; errors name the file (and line)."""
    return parse_mission_file(read_input_text(path), source=str(path))


def _sysid_from_name(path: Path) -> int:
    match = re.fullmatch(r"vehicle-(\d+)", path.stem)
    if match and 1 <= int(match.group(1)) <= 255:
        return int(match.group(1))
    return 1


def _num(value: float) -> str:
    return "nan" if math.isnan(value) else f"{value:g}"


def _xy(item: MissionItem, value: int) -> str:
    return f"{value / 1e7:.7f}" if item.frame in GLOBAL_FRAMES else str(value)


def format_items(mission: Mission) -> str:
    """The mission as a fixed-width table, one row per item."""
    head = (
        f"{'seq':>4} {'cur':>3} {'frame':>5} {'command':<24} "
        f"{'p1':>8} {'p2':>8} {'p3':>8} {'p4':>8} "
        f"{'lat/x':>12} {'lon/y':>13} {'alt':>9} {'auto':>4}"
    )
    rows = [head, "-" * len(head)]
    for it in mission.items:
        name = f"{it.command} {_COMMAND_NAMES.get(it.command, '')}".strip()
        rows.append(
            f"{it.seq:>4} {it.current:>3} {it.frame:>5} {name:<24} "
            f"{_num(it.param1):>8} {_num(it.param2):>8} {_num(it.param3):>8} "
            f"{_num(it.param4):>8} {_xy(it, it.x_e7):>12} {_xy(it, it.y_e7):>13} "
            f"{_num(it.z_m):>9} {it.autocontinue:>4}"
        )
    return "\n".join(rows)


def register(sub: Any) -> None:
    p: argparse.ArgumentParser = sub.add_parser(
        "import",
        help="read a QGroundControl .plan or a QGC WPL 110/120 .waypoints file",
        description=(
            "Read a mission file (told apart by content, not by name): a "
            "QGroundControl .plan (SimpleItems; complex items are skipped with a "
            "warning) or QGC WPL 110/120 text. Print a summary, or with --show "
            "the items as the vehicle would receive them. Exit 2 on a bad file, "
            "naming its line."
        ),
    )
    p.add_argument("file", type=Path, metavar="FILE", help="mission file")
    p.add_argument("--show", action="store_true", help="print the items as a table")
    p.add_argument(
        "--firmware",
        choices=("ardupilot", "px4"),
        default=None,
        help="number the items for this autopilot (default: the .plan's "
        "firmwareType, else ardupilot: seq 0 = home)",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    path: Path = args.file
    parsed = read_mission_file(path)
    for note in parsed.notes:
        print(f"gcs: warning: {path}: {note}", file=sys.stderr)
    mission = parsed.to_mission(sysid=_sysid_from_name(path), firmware=args.firmware)
    firmware = args.firmware or parsed.firmware or "ardupilot"
    home = (
        f"home {parsed.home.lat_deg:.7f}, {parsed.home.lon_deg:.7f}, "
        f"{parsed.home.alt_m:g} m AMSL"
        if parsed.home is not None
        else "no home position"
    )
    print(
        f"{path}: {_FORMAT_NAMES[parsed.format]}, {len(parsed.items)} items, {home}; "
        f"as a {firmware} mission for sysid {mission.sysid}: {len(mission.items)} items"
    )
    if args.show:
        print(format_items(mission))
    return 0

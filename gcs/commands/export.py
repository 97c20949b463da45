"""``gcs export OUT_DIR``: the files other tools read, from ``OUT_DIR/plan.json``.

The files follow plan.json's record: its firmware and hold times (``--sync``
included). ``--firmware`` or ``--sync`` asking for something else re-derive
the record (:func:`gcs.export.reexport`) and rewrite plan.json with
it, so ``gcs upload``/``gcs fly`` fly what the files show; that is refused
once the folder holds a flight (its samples were attributed through the old
waypoint map).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from gcs.commands.options import add_export_arguments, record_from_args
from gcs.errors import UsageError
from gcs.export import ALL_KINDS, OutputKind, render_record, write_outputs
from gcs.plan_files import PLAN_FILE, read_plan_file
from planner.planfile import dump_record

__all__ = ["register", "run"]

_FORMATS: dict[str, tuple[OutputKind, ...]] = {
    "plan": ("plan",),
    "waypoints": ("waypoints",),
    "geojson": ("geojson",),
    "map": ("map",),
    "report": ("report",),
    "all": ALL_KINDS,
}


def register(sub: Any) -> None:
    p: argparse.ArgumentParser = sub.add_parser(
        "export",
        help="write .plan / .waypoints / GeoJSON / map / report from OUT_DIR/plan.json",
        description=(
            "Read OUT_DIR/plan.json and write, per vehicle, vehicle-<sysid>.plan "
            "(QGroundControl) and vehicle-<sysid>.waypoints (QGC WPL 110, Mission "
            "Planner), plus routes.geojson, map.png and report.md, for the "
            "firmware and hold times plan.json records. Every file is "
            "rendered before the first is written, and each write is atomic. "
            "Exit 2 on a missing or bad plan.json."
        ),
    )
    p.add_argument(
        "out_dir", type=Path, metavar="OUT_DIR", help="folder with plan.json"
    )
    p.add_argument(
        "--format",
        choices=tuple(_FORMATS),
        default="all",
        help="what to write (default all)",
    )
    add_export_arguments(p, from_plan=True)
    p.set_defaults(func=run)


_FLIGHT_FILES = ("measurements.jsonl", "flight.tlog")


def run(args: argparse.Namespace) -> int:
    out: Path = args.out_dir
    recorded = read_plan_file(out)
    record = record_from_args(recorded, args)
    files = render_record(record, kinds=_FORMATS[args.format])
    if record is not recorded:
        flown = [name for name in _FLIGHT_FILES if (out / name).exists()]
        if flown:
            raise UsageError(
                f"{out / flown[0]}: a flight was recorded with plan.json's "
                f"{recorded.firmware} missions and hold times; export them as "
                "planned (without --firmware/--sync), or plan into a new folder"
            )
        files[PLAN_FILE] = dump_record(record).encode()
    for path in write_outputs(out, files):
        print(f"wrote {path}", file=sys.stderr)
    return 0

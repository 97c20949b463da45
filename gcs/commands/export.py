"""``gcs export OUT_DIR``: the files other tools read, from ``OUT_DIR/plan.json``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from gcs.errors import UsageError
from gcs.export import (
    ALL_KINDS,
    OutputKind,
    add_export_arguments,
    render_outputs,
    timing_from_args,
    write_outputs,
)
from planner.planfile import load_plan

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
            "Planner), plus routes.geojson, map.png and report.md. Every file is "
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
    add_export_arguments(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    out: Path = args.out_dir
    source = out / "plan.json"
    try:
        text = source.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise UsageError(
            f"{source}: no such file; run `gcs plan CSV --out {out}` first"
        ) from None
    except UnicodeDecodeError:
        raise UsageError(f"{source}: not UTF-8 text") from None
    except OSError as err:
        raise UsageError(f"{source}: cannot read ({err.strerror})") from None
    plan = load_plan(text, source=str(source))
    files = render_outputs(
        plan,
        firmware=args.firmware,
        timing=timing_from_args(plan, args),
        kinds=_FORMATS[args.format],
    )
    for path in write_outputs(out, files):
        print(f"wrote {path}", file=sys.stderr)
    return 0

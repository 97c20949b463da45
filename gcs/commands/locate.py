"""``gcs locate OUT_DIR``: trilaterate every target from the flight's RSSI samples.

Reads plan.json, the samples (measurements.jsonl or ``--tlog``) and world.json
when known; locates, writes the fixes and prints them (:mod:`gcs.localization`
says how). Exit 0 when every target is located, 1 if some are not, 2 on bad input.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from gcs.localization import (
    check_sigma_db,
    find_world,
    fix_table,
    locate_flight,
    radio_model,
    read_world_file,
    samples_from_journal,
    samples_from_tlog,
    truth_table,
    write_fixes,
)
from gcs.plan_files import read_plan_file
from planner.planfile import PlanRecord

__all__ = ["locate_out", "register", "run"]


def register(sub: Any) -> None:
    p: argparse.ArgumentParser = sub.add_parser(
        "locate",
        help="trilaterate the targets from the flight's RSSI samples",
        description=(
            "Read OUT_DIR/plan.json and the RSSI samples (OUT_DIR/measurements.jsonl, "
            "or --tlog FILE: any MAVLink .tlog with RSSI<N> NAMED_VALUE_FLOATs), "
            "average each measurement hover in dBm, invert eq. 1 and trilaterate "
            "(eq. 2, root below the UAVs), and write OUT_DIR/fixes.csv, "
            "fixes.geojson and fixes.png (a map). With world.json (--world, or in OUT_DIR) also "
            "print the error against the truth. Exit 1 if some target could not "
            "be located, 2 on bad input."
        ),
    )
    p.add_argument(
        "out_dir", type=Path, metavar="OUT_DIR", help="folder with plan.json"
    )
    p.add_argument(
        "--tlog",
        type=Path,
        metavar="FILE",
        help="read the samples from this telemetry log instead of the journal",
    )
    p.add_argument(
        "--world",
        type=Path,
        metavar="FILE",
        help="ground truth for the comparison (default OUT_DIR/world.json if present)",
    )
    p.add_argument(
        "--sigma-db",
        type=float,
        metavar="S",
        help="shadowing sigma per sample in dB (default: estimated from the "
        "scatter inside the hovers)",
    )
    p.add_argument(
        "--free-altitude",
        action="store_true",
        help="solve the targets' height too (below the UAVs) instead of taking "
        "the CSV alt",
    )
    p.add_argument("--p0-dbm", type=float, help="eq. 1 P0 (default world's, or -40)")
    p.add_argument("--d0-m", type=float, help="eq. 1 d0 (default world's, or 1)")
    p.add_argument(
        "--exponent", type=float, help="eq. 1 exponent (default world's, or 2)"
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    return locate_out(
        args.out_dir,
        tlog=args.tlog,
        world=args.world,
        sigma_db=args.sigma_db,
        free_altitude=args.free_altitude,
        p0_dbm=args.p0_dbm,
        d0_m=args.d0_m,
        exponent=args.exponent,
    )


def locate_out(
    out: Path,
    *,
    record: PlanRecord | None = None,
    tlog: Path | None = None,
    world: Path | None = None,
    sigma_db: float | None = None,
    free_altitude: bool = False,
    p0_dbm: float | None = None,
    d0_m: float | None = None,
    exponent: float | None = None,
) -> int:
    """``gcs locate OUT`` with its flags as arguments: locate, write, print.

    ``record`` is OUT/plan.json's when the caller holds it (``gcs run``),
    else it is read. Returns the exit code: 1 if some target is not located.
    """
    record = read_plan_file(out) if record is None else record
    world_path = find_world(out, world)
    truth = read_world_file(world_path) if world_path is not None else None
    check_sigma_db(sigma_db)
    if tlog is not None:
        read = samples_from_tlog(tlog, record)
    else:
        read = samples_from_journal(out / "measurements.jsonl")
    print(read.note, file=sys.stderr)
    radio = radio_model(truth, p0_dbm=p0_dbm, d0_m=d0_m, exponent=exponent)
    result = locate_flight(
        record,
        read.samples,
        radio=radio,
        world=truth,
        sigma_db=sigma_db,
        free_altitude=free_altitude,
    )
    csv_path, geojson_path, png_path = write_fixes(out, result)
    print(fix_table(result.targets))
    if truth is not None:
        home = record.plan.scenario.home
        print()
        print(f"truth ({world_path}):")
        print(truth_table(result.targets, truth, home, frame=record.frame))
    failed = result.failed
    print(
        f"wrote {csv_path}, {geojson_path} and {png_path}"
        + (f"; not located: {', '.join(failed)}" if failed else ""),
        file=sys.stderr,
    )
    return 1 if failed else 0

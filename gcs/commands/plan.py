"""``gcs plan CSV``: plan the fleet, print the per-vehicle table, write ``out/``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from gcs.atomic import check_folder
from gcs.commands.options import (
    add_export_arguments,
    add_plan_arguments,
    add_world_arguments,
    params_from_args,
    safety_from_args,
    timing_from_args,
    world_files_from_args,
)
from gcs.planning import (
    check_feasible,
    check_safe_energy,
    plan_outputs,
    plan_scenario,
    read_targets,
    refuse_flight_data,
    safe_record,
    safety_summary,
    write_plan_outputs,
)
from gcs.report import accuracy_summary, plan_table, predicted_bounds
from planner.accuracy import DEFAULT_MIN_ALTITUDE_M
from planner.planfile import PlanRecord

__all__ = ["plan_files", "register"]


def register(sub: Any) -> None:
    p: argparse.ArgumentParser = sub.add_parser(
        "plan",
        help="plan routes for every UAV from a targets CSV",
        description=(
            "Read a targets CSV (kind,name,lat,lon,alt), plan fair-energy routes "
            "for groups of three UAVs (default method fair: TDCA, then local "
            "search on the longest UAV route; tdca / tdca-rand are the paper's "
            "methods), print one row per vehicle and write OUT/: plan.json, "
            "vehicle-<sysid>.plan (QGroundControl), vehicle-<sysid>.waypoints "
            "(QGC WPL 110), routes.geojson, map.png and report.md. Each vehicle "
            "launches from its own point (CSV launch rows, or a grid around home), "
            "cruises on its own layer under --ceiling-m and takes off staggered so "
            "no two planned trajectories come closer than --min-separation-m; the "
            "closest planned approach is printed. Nothing is "
            "written unless every file renders. Anchors are checked first: on one "
            "line or at one point, or beyond --max-anchor-range from their "
            "target, is bad input. Exit 0 on success, 1 if the plan exceeds the "
            "battery or a target is beyond its reach (both written anyway with "
            "--allow-infeasible), two trajectories conflict (--allow-conflicts) "
            "or no geometry meets --accuracy-m, 2 on bad input (CSV, flags, anchors)."
        ),
    )
    p.add_argument(
        "csv", type=Path, metavar="CSV", help="targets file (see missions/README.md)"
    )
    p.add_argument(
        "--out",
        type=Path,
        default=Path("out"),
        help="output folder (default out/); files of an earlier plan there that "
        "this one does not write again (vehicle-*.plan/.waypoints, world.json, "
        "fixes.*, ...) are removed once every new file is written; an earlier "
        "flight's measurements.jsonl or flight.tlog there is refused unless "
        "--overwrite",
    )
    p.add_argument(
        "--overwrite",
        action="store_true",
        help="remove an earlier flight's measurements.jsonl and flight.tlog from "
        "OUT too (gcs run always does)",
    )
    p.add_argument(
        "--allow-infeasible",
        action="store_true",
        help="write the plan even if some UAV needs more than the battery e_eta "
        "or a target is beyond its reach (each such target named on stderr)",
    )
    add_plan_arguments(p)
    accuracy = p.add_argument_group(
        'accuracy (flags only, not --config keys; README, "What accuracy to expect")'
    )
    accuracy.add_argument(
        "--accuracy-m",
        type=float,
        default=None,
        metavar="A",
        help="choose --anchor-radius, --altitude and --hover-s (those not given "
        "on the command line or in --config) so that every target's predicted "
        "1-sigma error (the CRLB of its own three hovers, each at its "
        "vehicle's cruise layer, --radio realistic) is <= A metres, at the "
        "least max energy; e_p scales with the hover. The altitude stays "
        "between --min-altitude-m and the ceiling's limit. If no geometry "
        "meets A, the targets that cannot are named with the best error each "
        "can reach and the geometry that gives it, exit 1, nothing written",
    )
    accuracy.add_argument(
        "--min-altitude-m",
        type=float,
        default=None,
        metavar="M",
        help="lowest altitude above home --accuracy-m may choose (default "
        f"{DEFAULT_MIN_ALTITUDE_M:g}: clear of trees and most buildings; the "
        "planner knows no obstacles, so raise it where they are taller)",
    )
    add_export_arguments(p)
    add_world_arguments(p)
    p.set_defaults(func=run)


def plan_files(args: argparse.Namespace) -> tuple[PlanRecord, dict[str, bytes]]:
    """Plan, print the table, refuse an infeasible plan, render every output.

    Shared by ``gcs plan`` and ``gcs run``; nothing is written yet. The record
    is what plan.json holds (firmware, timing), so later steps need not read it.
    """
    check_folder(args.out, flag="--out")
    params, seed, home = params_from_args(args)
    scenario = read_targets(args.csv, home=home)
    choice = None
    if getattr(args, "accuracy_m", None) is not None:
        from gcs.accuracy import choose_params, given_geometry

        params, choice = choose_params(
            scenario,
            params,
            accuracy_m=args.accuracy_m,
            seed=seed,
            safety=safety_from_args(args),
            fixed=given_geometry(
                anchor_radius=args.anchor_radius,
                altitude=args.altitude,
                hover_s=args.hover_s,
                config=args.config,
            ),
            min_altitude_m=args.min_altitude_m,
            max_range_m=args.max_anchor_range,
        )
    result = plan_scenario(
        scenario,
        params,
        seed=seed,
        source=str(args.csv),
        max_anchor_range_m=args.max_anchor_range,
        allow_infeasible=args.allow_infeasible,
        warn=_warn,
    )
    record = safe_record(
        result,
        timing_from_args(result, args),
        safety_from_args(args),
        firmware=args.firmware,
        allow_conflicts=args.allow_conflicts,
        warn=_warn,
    )
    print(plan_table(result, timing=record.timing))
    bounds = predicted_bounds(result, record.hover_heights_m)  # computed once
    print(accuracy_summary(result, heights_m=record.hover_heights_m, bounds=bounds))
    if choice is not None:
        from gcs.accuracy import accuracy_lines

        print(accuracy_lines(record, choice, bounds))
    print(safety_summary(record))
    check_feasible(result, allow=args.allow_infeasible)
    check_safe_energy(record, allow=args.allow_infeasible)
    return record, plan_outputs(record, bounds=bounds)


def _say(text: str) -> None:
    print(text, file=sys.stderr)


def _warn(text: str) -> None:
    print(f"gcs: warning: {text}", file=sys.stderr)


def run(args: argparse.Namespace) -> int:
    if not args.overwrite:
        refuse_flight_data(args.out)  # before the search, not after it
    record, files = plan_files(args)
    world = world_files_from_args(record, args)
    paths = write_plan_outputs(
        args.out, {**files, **world}, overwrite=args.overwrite, say=_say
    )
    print(f"wrote {len(paths)} files to {args.out}/", file=sys.stderr)
    return 0

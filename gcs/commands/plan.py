"""``gcs plan CSV``: plan the fleet, print the per-vehicle table, write ``out/``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from gcs.errors import UsageError
from gcs.export import (
    add_export_arguments,
    render_outputs,
    timing_from_args,
    write_outputs,
)
from gcs.params import add_plan_arguments, params_from_args, time_limit_stop
from gcs.report import plan_table
from gcs.world_files import add_world_arguments, world_files
from planner.errors import InfeasiblePlanError
from planner.io import read_scenario
from planner.planfile import dump_plan
from planner.solve import check_reachable, over_budget, plan, smallest_feasible_groups
from planner.types import Plan

__all__ = ["register"]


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
            "(QGC WPL 110), routes.geojson, map.png and report.md. Nothing is "
            "written unless every file renders. Exit 0 on success, 1 if the plan "
            "exceeds the battery, 2 on bad input."
        ),
    )
    p.add_argument(
        "csv", type=Path, metavar="CSV", help="targets file (see missions/README.md)"
    )
    p.add_argument(
        "--out", type=Path, default=Path("out"), help="output folder (default out/)"
    )
    p.add_argument(
        "--allow-infeasible",
        action="store_true",
        help="write the plan even if some UAV needs more than the battery e_eta",
    )
    add_plan_arguments(p)
    add_export_arguments(p)
    add_world_arguments(p)
    p.set_defaults(func=run)


def read_csv(path: Path, home: Any = None) -> Any:
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise UsageError(f"{path}: no such file") from None
    except OSError as err:
        raise UsageError(f"{path}: cannot read ({err.strerror})") from None
    return read_scenario(data, source=str(path), home=home)


def make_plan(args: argparse.Namespace) -> Plan:
    """Read, validate and plan: shared by the commands that start from a CSV."""
    params, seed, home = params_from_args(args)
    scenario = read_csv(args.csv, home)
    check_reachable(scenario, params, source=str(args.csv))
    return plan(scenario, params, seed=seed, stop=time_limit_stop(params))


def refuse_if_infeasible(result: Plan, allow: bool) -> None:
    """Exit 1 with the facts when some UAV needs more than the battery."""
    over = over_budget(result)
    if not over or allow:
        return
    budget = result.params.energy.budget_j
    worst = sorted(over, key=lambda o: -o.energy_j)
    shown = ", ".join(
        f"sysid {o.sysid} needs {o.energy_j / 1000:.1f} kJ (+{o.excess_j / 1000:.1f} kJ)"
        for o in worst[:4]
    ) + (f" and {len(worst) - 4} more" if len(worst) > 4 else "")
    fits = smallest_feasible_groups(
        result.scenario,
        result.params,
        seed=result.seed,
        make_stop=lambda: time_limit_stop(result.params),
    )
    hint = (
        f"--uavs {3 * fits} ({fits} groups) fits"
        if fits is not None
        else "no group count fits: the farthest targets are out of reach"
    )
    raise InfeasiblePlanError(
        f"{len(over)} of {len(result.routes)} UAVs exceed the battery "
        f"({budget / 1000:.1f} kJ); the best plan needs "
        f"{result.max_energy_j / 1000:.1f} kJ ({100 * result.max_energy_j / budget:.0f} % "
        f"of the battery): {shown}; {hint}, or pass --allow-infeasible",
        over_budget=over,
        groups_that_fit=fits,
    )


def plan_files(args: argparse.Namespace) -> tuple[Plan, dict[str, bytes]]:
    """Plan, print the table, refuse an infeasible plan, render every output.

    Shared by ``gcs plan`` and ``gcs run``; nothing is written yet.
    """
    out: Path = args.out
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {out} exists and is not a folder")
    result = make_plan(args)
    timing = timing_from_args(result, args)
    print(plan_table(result, timing=timing))
    refuse_if_infeasible(result, args.allow_infeasible)
    return result, {
        "plan.json": dump_plan(result, firmware=args.firmware, timing=timing).encode(),
        **render_outputs(result, firmware=args.firmware, timing=timing),
    }


def run(args: argparse.Namespace) -> int:
    result, files = plan_files(args)
    paths = write_outputs(args.out, {**files, **world_files(result, args)})
    print(f"wrote {len(paths)} files to {args.out}/", file=sys.stderr)
    return 0

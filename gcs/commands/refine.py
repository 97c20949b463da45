"""``gcs refine OUT --out OUT2``: a second sortie for the targets located worse than asked.

Reads the first sortie (``OUT/plan.json``, ``OUT/fixes.csv``,
``OUT/measurements.jsonl``, ``OUT/world.json``), selects the targets whose
1-sigma error exceeds ``--accuracy-m`` (default: the first quartile of the fixes'),
plans a sortie for them alone with explicit anchors around their first fixes
(:mod:`gcs.refine`), plans it exactly as ``gcs plan`` does
(:func:`gcs.planning.plan_scenario`, :func:`gcs.planning.safe_record`, the
same checks), writes ``OUT2/`` with the first sortie's world (new launch
points, fresh per-sample noise), flies it on the embedded simulator like ``gcs
run`` (:func:`gcs.embedded_run.run_mission`), locates every target from both
sorties' samples and writes the merged fixes and ``refine.md`` /
``refine.json``.
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from gcs.atomic import atomic_write_files, check_folder
from gcs.commands.fly import add_fly_arguments, flight_options
from gcs.commands.run import fly_on_console
from gcs.embedded_run import (
    Phases,
    Simulator,
    energy_table,
    sitl_argv,
)
from gcs.errors import UsageError
from gcs.export import export_timing
from gcs.fleet_flight import JOURNAL, FlightOptions, energy_note, report
from gcs.flight import FlightPlan
from gcs.folder_lock import LOCK_FILE, hold_folder
from gcs.journal import Sample
from gcs.live_view import Console
from gcs.localization import (
    fix_table,
    radio_model,
    read_world_file,
    samples_from_journal,
    write_fixes,
)
from gcs.plan_files import PLAN_FILE, read_plan_file
from gcs.planning import (
    check_feasible,
    check_safe_energy,
    plan_outputs,
    plan_scenario,
    safe_record,
    safety_summary,
    write_plan_outputs,
)
from gcs.refine import (
    HOVER_FACTOR,
    REFINE_FILES,
    FirstFix,
    default_accuracy_m,
    locate_merged,
    read_first_fixes,
    refine_params,
    refine_scenario,
    refine_summary,
    render_refine_json,
    render_refine_report,
    select_targets,
    sortie_world,
)
from gcs.report import plan_table
from planner.planfile import PlanRecord
from planner.separation import SafetyParams
from planner.types import RADIO_RANGE_M, PlanParams, Scenario, World
from planner.worldfile import dump_world

__all__ = ["register", "run"]


def register(sub: Any) -> None:
    p: argparse.ArgumentParser = sub.add_parser(
        "refine",
        help="fly a second sortie for the targets located worse than asked",
        description=(
            "Read the first sortie in OUT (plan.json, fixes.csv from gcs locate "
            "or gcs run, measurements.jsonl, world.json) and fly a second one, on "
            "the embedded simulator and the same world (true beacons and radio), "
            "for the targets whose 1-sigma error (fixes.csv error_m) exceeds "
            "--accuracy-m, and for those not located: three measurement "
            "positions per target on a circle of the anchor radius around its "
            "first fix, turned to lie between its first ones. Every target is then "
            "located from all its samples of both sorties. Writes OUT2: the second "
            "plan (plan.json and its exports, as gcs plan), its flight "
            "(measurements.jsonl, flight.tlog), the merged fixes (fixes.csv, "
            "fixes.geojson, fixes.png) and refine.md / refine.json (per vehicle "
            "the second sortie's energy, per target the error before and after, "
            "against the truth too). Nothing above the threshold: says so, exit "
            "0, writes nothing. Exit 1 a vehicle failed, a target is not located "
            "or the plan is infeasible; 2 bad input."
        ),
    )
    p.add_argument(
        "first", type=Path, metavar="OUT", help="the first sortie's folder (gcs run)"
    )
    p.add_argument(
        "--out",
        type=Path,
        required=True,
        metavar="OUT2",
        help="folder for the second sortie; refused if it exists and holds "
        "files, unless --overwrite (never the first sortie's folder)",
    )
    p.add_argument(
        "--overwrite",
        action="store_true",
        help="replace what OUT2 holds (an earlier refine's plan, flight, fixes)",
    )
    p.add_argument(
        "--accuracy-m",
        type=float,
        default=None,
        metavar="A",
        help="fly again every target whose 1-sigma error radius exceeds A metres "
        "(default: the first quartile of the first fixes' radii, so the worse "
        "three quarters; "
        "see README, 'A second sortie')",
    )
    p.add_argument(
        "--world",
        type=Path,
        default=None,
        metavar="FILE",
        help="the simulator's world (default OUT/world.json, the first sortie's)",
    )
    plan = p.add_argument_group("the second plan (defaults: the first plan's)")
    plan.add_argument(
        "--uavs",
        type=int,
        default=None,
        metavar="N",
        help="UAVs of the second sortie, a multiple of 3 (default the first "
        "plan's, at most 3 per refined target)",
    )
    plan.add_argument(
        "--anchor-radius",
        type=float,
        default=None,
        metavar="M",
        help="radius of the new measurement circle around each first fix",
    )
    plan.add_argument(
        "--hover-s",
        type=float,
        default=None,
        metavar="S",
        help=f"hover time per measurement (default {HOVER_FACTOR:g} x the first "
        "plan's: more samples per position for little energy; e_p is scaled "
        "with it, so the hover power stays the first plan's)",
    )
    plan.add_argument("--time-limit", type=float, default=None, metavar="S",
                      help="planner wall-time cap (fair)")  # fmt: skip
    plan.add_argument(
        "--allow-infeasible",
        action="store_true",
        help="fly even if some UAV needs more than the battery",
    )
    sim = p.add_argument_group("simulator")
    sim.add_argument(
        "--speedup",
        type=float,
        default=50.0,
        help="simulated seconds per wall second (default 50)",
    )
    sim.add_argument(
        "--sitl-arg",
        action="append",
        default=[],
        metavar="ARG",
        help="extra flag passed to the simulator verbatim (repeatable)",
    )
    add_fly_arguments(p)
    p.set_defaults(func=run)


def _check_out2(first: Path, out2: Path, *, overwrite: bool) -> None:
    check_folder(out2, flag="--out")
    if out2.exists() and out2.resolve() == first.resolve():
        raise UsageError(
            f"--out {out2} is the first sortie's folder; the second sortie "
            "needs its own (the first's journal is one of its inputs)"
        )
    held = [p for p in out2.iterdir() if p.name != LOCK_FILE] if out2.is_dir() else []
    if held and not overwrite:
        raise UsageError(
            f"--out {out2} exists and holds {len(held)} file(s); choose another "
            "folder or pass --overwrite"
        )


def _say(text: str) -> None:
    print(text, file=sys.stderr)


def _warn(text: str) -> None:
    print(f"gcs: warning: {text}", file=sys.stderr)


@dataclass(frozen=True, slots=True, kw_only=True)
class _FirstSortie:
    """What the second sortie reads of the first (all read before anything is
    written)."""

    folder: Path
    record: PlanRecord
    fixes: tuple[FirstFix, ...]
    world_path: Path
    world: World
    samples: tuple[Sample, ...]


def _read_first(first: Path, world: Path | None) -> _FirstSortie:
    record = read_plan_file(first)
    if (first / REFINE_FILES[1]).is_file():
        raise UsageError(
            f"{first} is a second sortie (it holds {REFINE_FILES[1]}, and its "
            "plan.json has only the refined targets): refine the first sortie's "
            "folder again, with a smaller --accuracy-m"
        )
    fixes = read_first_fixes(first / "fixes.csv", record.plan.scenario)
    world_path = first / "world.json" if world is None else world
    if not world_path.is_file():
        raise UsageError(
            f"{world_path}: no world.json; the second sortie flies the embedded "
            "simulator on the first's world (gcs run writes it; or pass --world)"
        )
    return _FirstSortie(
        folder=first,
        record=record,
        fixes=fixes,
        world_path=world_path,
        world=read_world_file(world_path),
        samples=samples_from_journal(first / JOURNAL).samples,
    )


def run(args: argparse.Namespace) -> int:
    options = flight_options(args)
    out2: Path = args.out
    if args.accuracy_m is not None and (
        not math.isfinite(args.accuracy_m) or args.accuracy_m < 0
    ):
        raise UsageError(f"--accuracy-m must be a number >= 0, got {args.accuracy_m:g}")
    if not math.isfinite(args.speedup) or args.speedup <= 0:
        raise UsageError(f"--speedup must be > 0, got {args.speedup:g}")
    _check_out2(args.first, out2, overwrite=args.overwrite)
    first = _read_first(args.first, args.world)
    if args.accuracy_m is not None:
        accuracy, rule = float(args.accuracy_m), "--accuracy-m"
    else:
        quartile = default_accuracy_m(first.fixes)
        accuracy = 0.0 if quartile is None else quartile
        rule = "default: the first quartile of the first fixes' 1-sigma errors"
    chosen = select_targets(first.fixes, accuracy)
    if not chosen:
        print(
            f"refine: no target of {first.folder} has a 1-sigma error above "
            f"{accuracy:.2f} m ({rule}); no second sortie needed, nothing written"
        )
        return 0
    print(
        f"refine: {len(chosen)} of {len(first.fixes)} targets above "
        f"{accuracy:.2f} m ({rule}): {', '.join(chosen)}",
        file=sys.stderr,
    )
    params = refine_params(
        first.record.plan.params,
        targets=len(chosen),
        n_uavs=args.uavs,
        hover_s=args.hover_s,
        anchor_radius_m=args.anchor_radius,
        time_limit_s=args.time_limit,
    )
    scenario = refine_scenario(
        first.record,
        first.fixes,
        chosen,
        radius_m=params.anchor_radius_m,
        n_uavs=params.n_uavs,
    )
    with hold_folder(first.folder, flag=None), hold_folder(out2):
        console = Console()
        phases = Phases(say=console.say)
        record = _plan(args, first, scenario, params)
        plan = record.plan
        phases.done(
            "plan",
            f"({len(plan.routes)} vehicles, {len(plan.scenario.targets)} targets)",
        )
        return _fly_and_locate(
            args, options, first, record, chosen, accuracy, rule, console, phases
        )


def _plan(
    args: argparse.Namespace,
    first: _FirstSortie,
    scenario: Scenario,
    params: PlanParams,
) -> PlanRecord:
    """Plan the second sortie as ``gcs plan`` plans a targets file (the same
    checks, separation and refusals), print its table, write OUT2."""
    record1 = first.record
    plan = plan_scenario(
        scenario,
        params,
        seed=record1.plan.seed,
        source=f"{first.folder / 'fixes.csv'} (second sortie)",
        max_anchor_range_m=RADIO_RANGE_M,
        allow_infeasible=args.allow_infeasible,
        warn=_warn,
    )
    sf = record1.safety
    spread = record1.timing.max_spread_s  # the first plan's --sync, if any
    record = safe_record(
        plan,
        export_timing(plan, sync=spread is not None, max_spread_s=spread or 0.0),
        SafetyParams() if sf is None else sf.params,
        firmware=record1.firmware,
        warn=_warn,
    )
    print(plan_table(plan, timing=record.timing))
    print(safety_summary(record))
    check_feasible(plan, allow=args.allow_infeasible)
    check_safe_energy(record, allow=args.allow_infeasible)
    world = dump_world(sortie_world(first.world, record.launch_points))
    files = {**plan_outputs(record), "world.json": world.encode("utf-8")}
    # An earlier refine's report must not outlive its flight (--overwrite).
    for name in REFINE_FILES:
        (args.out / name).unlink(missing_ok=True)
    write_plan_outputs(args.out, files, overwrite=True, say=_say)
    return record


def _fly_and_locate(
    args: argparse.Namespace,
    options: FlightOptions,
    first: _FirstSortie,
    record: PlanRecord,
    chosen: tuple[str, ...],
    accuracy: float,
    rule: str,
    console: Console,
    phases: Phases,
) -> int:
    """Fly OUT2's plan on the embedded simulator (as ``gcs run``), locate every
    target from both sorties, write the merged fixes and the report."""
    out2: Path = args.out
    plan = record.plan
    fp = FlightPlan(path=out2 / PLAN_FILE, record=record)
    argv = sitl_argv(
        plan,
        firmware=record.firmware,
        speedup=args.speedup,
        world=out2 / "world.json",
        extra=tuple(args.sitl_arg),
    )
    vehicles = Simulator(argv, out2 / "sitl.log", speedup=args.speedup)
    flown = fly_on_console(fp, out2, vehicles, options, console, phases)
    second = samples_from_journal(out2 / JOURNAL)
    console.say(second.note)
    result = locate_merged(
        first.record,
        first.samples,
        record,
        second.samples,
        radio=radio_model(first.world),
        world=first.world,
    )
    write_fixes(out2, result)
    summary = refine_summary(
        first_dir=first.folder,
        record=first.record,
        fixes=first.fixes,
        refined=chosen,
        accuracy_m=accuracy,
        accuracy_rule=rule,
        after=result.targets,
        world=first.world,
        planned_j=record.planned_energy_j,
        flown_j=flown.vehicle_energy_j,
    )
    md, js = REFINE_FILES
    atomic_write_files(
        {
            out2 / md: render_refine_report(summary).encode("utf-8"),
            out2 / js: render_refine_json(summary).encode("utf-8"),
        }
    )
    phases.done("locate", f"({len(result.targets) - len(result.failed)} located)")
    print(fix_table(result.targets))
    print()
    print(phases.table())
    print()
    print(energy_table(fp, flown.flight, flown.vehicle_energy_j))
    console.say(energy_note(fp, flown.flight, out2))
    print()
    print(render_refine_report(summary, text=True))
    failed = result.failed
    console.say(
        f"refine: wrote {out2}/ (second plan and flight, merged fixes, {md}, {js})"
        + (f"; not located: {', '.join(failed)}" if failed else "")
    )
    return max(report(flown.flight, say=console.say), 1 if failed else 0)

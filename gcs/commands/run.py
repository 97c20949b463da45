"""``gcs run CSV --uavs N``: plan, simulate, upload, fly, locate, summarise.

The whole product against the embedded simulator: plan exactly as
``gcs plan`` does and write ``OUT/`` (plus ``world.json``, the simulator's
ground truth), keeping the plan's record in memory for the later steps (what
was written is what is flown and located; plan.json is not read back); then
:func:`gcs.embedded_run.run_mission` starts ``python -m sitl`` as a child
process on free loopback ports (gcs never imports sitl), or real ArduCopter
SITL with ``--autopilot``, uploads and verifies every mission and flies them;
then the targets are located (``gcs locate``) and a per-phase summary is
printed with the energy planned vs flown per vehicle. The vehicles are ended
by their PIDs in every exit path, Ctrl-C and SIGTERM included.
"""

from __future__ import annotations

import argparse
import math
import signal
import sys
from collections.abc import Callable
from pathlib import Path
from types import FrameType
from typing import Any

from gcs.ardupilot_sitl import ARDUCOPTER_CLIMB_M_S, ARDUCOPTER_DESCENT_M_S
from gcs.commands.fly import add_fly_arguments, flight_options
from gcs.commands.options import (
    add_export_arguments,
    add_plan_arguments,
    add_radio_argument,
)
from gcs.commands.plan import plan_files
from gcs.embedded_run import (
    ArduPilotFleet,
    Phases,
    RunResult,
    Simulator,
    Vehicles,
    energy_table,
    enter_autopilot_namespace,
    run_mission,
    sitl_argv,
)
from gcs.errors import GcsError, UsageError
from gcs.fleet_flight import FlightOptions, energy_note, report
from gcs.flight import FlightPlan
from gcs.folder_lock import hold_folder
from gcs.link import parse_signing_key
from gcs.live_view import Console
from gcs.plan_files import PLAN_FILE
from gcs.planning import write_plan_outputs
from gcs.session import quiet
from gcs.world_files import world_files
from planner.planfile import PlanRecord

__all__ = ["register", "run"]


def register(sub: Any) -> None:
    p: argparse.ArgumentParser = sub.add_parser(
        "run",
        help="plan, fly the fleet on the embedded simulator and locate the targets",
        description=(
            "Plan CSV like 'gcs plan', write OUT/ and OUT/world.json, start the "
            "simulator (python -m sitl) on free loopback ports, upload and "
            "verify, fly, locate, and print a per-phase summary (times, energy "
            "planned vs flown per vehicle, localization). Exit 0 success, 1 a "
            "vehicle or phase failed, or the plan is infeasible (over the battery, "
            "or a target beyond its reach), 2 bad input (CSV, flags, anchors)."
        ),
    )
    p.add_argument("csv", type=Path, metavar="CSV", help="targets file")
    p.add_argument(
        "--out",
        type=Path,
        default=Path("out"),
        help="output folder (default out/); an earlier plan's or run's files "
        "there (its flight's journal and tlog included) are replaced, and those "
        "this run does not write again are removed, each named on stderr",
    )
    p.add_argument(
        "--allow-infeasible",
        action="store_true",
        help="fly even if some UAV needs more than the battery or a target is "
        "beyond its reach",
    )
    sim = p.add_argument_group("simulator")
    sim.add_argument(
        "--speedup",
        type=float,
        default=50.0,
        help="simulated seconds per wall second (default 50)",
    )
    sim.add_argument(
        "--shadowing-db",
        type=float,
        default=0.0,
        metavar="SIGMA",
        help="log-normal shadowing of the simulated RSSI, dB (default 0: exact)",
    )
    add_radio_argument(sim)
    sim.add_argument(
        "--truth-offset-m",
        type=float,
        default=0.0,
        metavar="M",
        help="move each true beacon this far from its CSV position, in a seeded "
        "direction (default 0: the CSV positions are the truth)",
    )
    sim.add_argument(
        "--sitl-arg",
        action="append",
        default=[],
        metavar="ARG",
        help="extra flag passed to the simulator verbatim (repeatable), e.g. "
        "--sitl-arg=--loss=10",
    )
    sim.add_argument(
        "--autopilot",
        type=Path,
        default=None,
        metavar="PATH",
        help="fly real ArduCopter SITL instead of the embedded simulator: PATH "
        "is the arducopter SITL binary (copter.parm beside it); one instance "
        "per vehicle, each with the project's Lua RSSI payload, all in a "
        "private network namespace (needs root); --speedup applies (10 is a "
        "good value there); the plan's --climb-speed and --descent-speed "
        "default to ArduCopter's WPNAV_SPEED_UP and WPNAV_SPEED_DN (2.5, 1.5)",
    )
    sim.add_argument(
        "--signing-key",
        metavar="HEX",
        default=None,
        help="MAVLink 2 signing on both sides with this 32-byte key",
    )
    # --min-separation-m is the flight's flag (gcs fly), and plans too.
    add_plan_arguments(p, min_separation=False)
    add_export_arguments(p)
    add_fly_arguments(p)
    p.set_defaults(func=run, position_hz=None)


def _write_plan(
    args: argparse.Namespace, say: Callable[[str], None] = quiet
) -> tuple[PlanRecord, Path]:
    """Plan and write OUT/ like ``gcs plan --overwrite``, plus world.json; the
    plan's record (the same firmware and timing plan.json was written with) and
    world.json."""
    record, files = plan_files(args)
    files |= world_files(
        record.plan,
        world=True,
        truth_offset_m=args.truth_offset_m,
        shadowing_db=args.shadowing_db,
        world_seed=record.plan.seed,
        launch_points=record.launch_points,
        radio=args.radio,
    )
    # A re-run into the same OUT (`make run`) replaces the earlier flight's
    # journal and tlog, as `gcs fly` does; each removed file is named on stderr.
    write_plan_outputs(args.out, files, overwrite=True, say=say)
    return record, args.out / "world.json"


def _locate(out: Path, record: PlanRecord) -> tuple[int, str]:
    """Run ``gcs locate OUT`` in-process, on the plan's record."""
    from gcs.commands.locate import locate_out

    try:
        code = locate_out(out, record=record)
    except GcsError as err:
        print(f"gcs: locate: {err}", file=sys.stderr)
        return 1, f"failed: {err}"
    return code, "every target located" if code == 0 else "some targets not located"


def run(args: argparse.Namespace) -> int:
    options = flight_options(args)
    for flag, value in (
        ("--truth-offset-m", args.truth_offset_m),
        ("--shadowing-db", args.shadowing_db),
    ):
        if not math.isfinite(value) or value < 0:
            raise UsageError(f"{flag} must be a number >= 0, got {value:g}")
    key = parse_signing_key(args.signing_key)
    if args.autopilot is not None:
        # Plan the timeline with the speeds ArduCopter flies by default.
        if args.climb_speed is None:
            args.climb_speed = ARDUCOPTER_CLIMB_M_S
        if args.descent_speed is None:
            args.descent_speed = ARDUCOPTER_DESCENT_M_S
        enter_autopilot_namespace(
            args.autopilot, firmware=args.firmware, signing=bool(args.signing_key)
        )
    # One job per folder: a second gcs run (or fly) into it is refused before
    # it replaces the plan under a flight in progress.
    with hold_folder(args.out):
        return _run_locked(args, options, key)


def fly_on_console(
    fp: FlightPlan,
    out: Path,
    vehicles: Vehicles,
    options: FlightOptions,
    console: Console,
    phases: Phases,
) -> RunResult:
    """:func:`gcs.embedded_run.run_mission` with its output on ``console``; a
    SIGTERM ends it as Ctrl-C does (the vehicles stopped, the files closed)."""

    def on_term(signum: int, frame: FrameType | None) -> None:
        raise KeyboardInterrupt

    old = signal.signal(signal.SIGTERM, on_term)
    try:
        return run_mission(
            fp,
            out,
            vehicles,
            options,
            phases=phases,
            say=console.say,
            show=console.show,
            progress=console.transfers,
        )
    finally:
        signal.signal(signal.SIGTERM, old)


def _run_locked(
    args: argparse.Namespace, options: FlightOptions, key: bytes | None
) -> int:
    console = Console()
    phases = Phases(say=console.say)
    record, world = _write_plan(args, console.say)
    plan = record.plan
    phases.done(
        "plan", f"({len(plan.routes)} vehicles, {len(plan.scenario.targets)} targets)"
    )
    out: Path = args.out
    fp = FlightPlan(path=out / PLAN_FILE, record=record)
    vehicles: Vehicles
    if args.autopilot is not None:
        vehicles = ArduPilotFleet(
            args.autopilot, plan, world, out / "ardupilot", args.speedup
        )
    else:
        argv = sitl_argv(
            plan,
            firmware=args.firmware,
            speedup=args.speedup,
            world=world,
            signing_key=key,
            extra=tuple(args.sitl_arg),
        )
        vehicles = Simulator(
            argv, out / "sitl.log", speedup=args.speedup, signing_key=key
        )

    flown = fly_on_console(fp, out, vehicles, options, console, phases)
    located, note = _locate(out, record)
    phases.done("locate", f"({note})")
    print()
    print(phases.table())
    print()
    print(energy_table(fp, flown.flight, flown.vehicle_energy_j))
    console.say(energy_note(fp, flown.flight, out))
    return max(report(flown.flight, say=console.say), located)

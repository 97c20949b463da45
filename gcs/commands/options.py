"""Argument groups shared by the commands, and their reading into typed values.

Not a command: the flags that several commands take (mission parameters,
export flags, world flags) are declared here once, and read here from the
parsed :class:`argparse.Namespace` into the library's typed calls, so no
Namespace reaches the library.

- :func:`add_plan_arguments` / :func:`params_from_args`: the mission
  parameters (:data:`gcs.params.SETTINGS`) and ``--config`` / ``--home``,
  merged by :func:`gcs.params.resolve_params`;
- :func:`add_export_arguments` / :func:`timing_from_args` /
  :func:`record_from_args`: ``--firmware``, ``--sync``, ``--max-spread-s``
  (:func:`gcs.export.export_timing`, :func:`gcs.export.reexport`);
- :func:`add_world_arguments` / :func:`world_files_from_args`: ``gcs plan
  --world`` (:func:`gcs.world_files.world_files`);
- :func:`safety_from_args`: ``--min-separation-m``, ``--ceiling-m``,
  ``--launch-spacing-m``, ``--max-takeoff-delay-s`` (declared with the
  mission parameters) into a :class:`planner.separation.SafetyParams`.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from gcs.export import export_timing, reexport
from gcs.params import SETTINGS, resolve_params
from gcs.world_files import world_files
from planner.mission import FIRMWARES
from planner.planfile import PlanRecord
from planner.separation import SafetyParams
from planner.timing import Timing
from planner.types import (
    ANCHOR_MODES,
    METHODS,
    RADIO_RANGE_M,
    GeoPoint,
    Plan,
    PlanParams,
)
from planner.world import RADIO_PRESETS

__all__ = [
    "add_export_arguments",
    "add_plan_arguments",
    "add_world_arguments",
    "params_from_args",
    "record_from_args",
    "safety_from_args",
    "timing_from_args",
    "world_files_from_args",
]


# -- mission parameters -------------------------------------------------------


def add_plan_arguments(
    parser: argparse.ArgumentParser, *, min_separation: bool = True
) -> None:
    """The mission-parameter flags shared by the commands that plan.

    Their defaults stay None so a config file can fill what the command line
    left out (:func:`params_from_args`). ``min_separation`` False leaves
    ``--min-separation-m`` to another group (``gcs run``: the flight's, one
    flag for both, read by :func:`safety_from_args` when given).
    """
    group = parser.add_argument_group("mission parameters (flags override --config)")
    group.add_argument(
        "--config", type=Path, metavar="TOML", help="mission.toml with the same names"
    )
    group.add_argument(
        "--home",
        metavar="LAT,LON[,ALT]",
        help="home station, overriding the CSV's home row (ALT m AMSL, default 0)",
    )
    for name, (kind, text) in SETTINGS.items():
        choices = (
            METHODS if name == "method" else ANCHOR_MODES if name == "anchors" else None
        )
        group.add_argument(
            f"--{name}", type=kind, default=None, help=text, choices=choices
        )
    group.add_argument(
        "--max-anchor-range",
        type=float,
        default=RADIO_RANGE_M,
        metavar="M",
        help="refuse (exit 2) a measurement position farther than M metres from "
        "its target, 3-D from the flight altitude: given anchors, or the "
        "farthest --anchor-radius may place (default "
        f"{RADIO_RANGE_M:g}, the simulator's radio range; a flag only, not a "
        "--config key). Anchors on one line or at one point are refused too",
    )
    safety = parser.add_argument_group(
        "separation (flags only, not --config keys; docs/separation.md)"
    )
    defaults = SafetyParams()
    if min_separation:
        safety.add_argument(
            "--min-separation-m",
            type=float,
            default=None,
            metavar="M",
            help="no two planned trajectories closer than M metres while both "
            f"fly (default {defaults.min_separation_m:g})",
        )
    safety.add_argument(
        "--ceiling-m",
        type=float,
        default=defaults.ceiling_m,
        metavar="M",
        help="highest cruise layer, metres above home (default "
        f"{defaults.ceiling_m:g}); layers are --altitude plus multiples of "
        "--min-separation-m",
    )
    safety.add_argument(
        "--launch-spacing-m",
        type=float,
        default=defaults.launch_spacing_m,
        metavar="M",
        help="spacing of the launch grid around home when the CSV has no "
        f"launch rows (default {defaults.launch_spacing_m:g})",
    )
    safety.add_argument(
        "--max-takeoff-delay-s",
        type=float,
        default=None,
        metavar="S",
        help="longest takeoff stagger per vehicle (default: unbounded, so "
        "staggering always separates the fleet)",
    )
    safety.add_argument(
        "--takeoff-tolerance-s",
        type=float,
        default=defaults.takeoff_tolerance_s,
        metavar="S",
        help="keep the minimum separation even when a vehicle takes off up to S "
        "seconds earlier or later than planned relative to another (default "
        f"{defaults.takeoff_tolerance_s:g}: arming and mode changes take that "
        "long; the embedded simulator starts a vehicle on its next tick, up to "
        "0.02 x --speedup s late)",
    )
    safety.add_argument(
        "--allow-conflicts",
        action="store_true",
        help="write the plan even if two planned trajectories come closer than "
        "--min-separation-m (each pair named on stderr)",
    )


def params_from_args(
    args: argparse.Namespace,
) -> tuple[PlanParams, int, GeoPoint | None]:
    """Merge flags, config and defaults into ``(params, seed, home override)``
    (:func:`gcs.params.resolve_params`)."""
    given = {
        name: getattr(args, name.replace("-", "_")) for name in (*SETTINGS, "home")
    }
    return resolve_params(given, config=args.config)


def safety_from_args(args: argparse.Namespace) -> SafetyParams:
    """The separation flags as :class:`planner.separation.SafetyParams`."""
    given = getattr(args, "min_separation_m", None)
    return SafetyParams(
        min_separation_m=SafetyParams().min_separation_m if given is None else given,
        ceiling_m=args.ceiling_m,
        launch_spacing_m=args.launch_spacing_m,
        max_delay_s=args.max_takeoff_delay_s,
        takeoff_tolerance_s=args.takeoff_tolerance_s,
    )


# -- export flags -------------------------------------------------------------


def add_export_arguments(
    parser: argparse.ArgumentParser, *, from_plan: bool = False
) -> None:
    """``--firmware``, ``--sync`` and ``--max-spread-s``, shared with ``gcs plan``.

    ``from_plan`` (``gcs export``): the defaults are None, meaning "as plan.json
    records it" (:func:`record_from_args`).
    """
    group = parser.add_argument_group("missions")
    firmware_help = (
        "autopilot the missions are for: ardupilot adds the seq-0 home "
        "placeholder and writes firmwareType 3; px4 writes 12"
    )
    group.add_argument(
        "--firmware",
        choices=FIRMWARES,
        default=None if from_plan else "ardupilot",
        help=firmware_help
        + (
            " (default: plan.json's; another one re-derives the missions and "
            "rewrites plan.json's waypoint map, refused once OUT_DIR holds a "
            "flight's measurements.jsonl or flight.tlog)"
            if from_plan
            else " (default ardupilot)"
        ),
    )
    group.add_argument(
        "--sync",
        action="store_true",
        default=None if from_plan else False,
        help="lengthen hover times so the three UAVs of a group finish each "
        "target's measurements within --max-spread-s of each other"
        + (
            " (default: plan.json's hold times; new ones are written to "
            "plan.json too, as for --firmware)"
            if from_plan
            else ""
        ),
    )
    group.add_argument(
        "--max-spread-s",
        type=float,
        default=None if from_plan else 0.0,
        metavar="S",
        help="largest allowed measurement spread per target with --sync, s "
        "(default 0: all three at once)",
    )


def timing_from_args(plan: Plan, args: argparse.Namespace) -> Timing:
    """The plan's timing, padded by ``--sync`` when asked
    (:func:`gcs.export.export_timing`)."""
    return export_timing(plan, sync=bool(args.sync), max_spread_s=args.max_spread_s)


def record_from_args(record: PlanRecord, args: argparse.Namespace) -> PlanRecord:
    """``gcs export``'s record: :func:`gcs.export.reexport` with its flags
    (:func:`add_export_arguments` with ``from_plan``)."""
    return reexport(
        record,
        firmware=args.firmware,
        sync=args.sync,
        max_spread_s=args.max_spread_s,
    )


# -- world flags --------------------------------------------------------------


def add_world_arguments(p: argparse.ArgumentParser) -> None:
    """The ``--world`` flags of ``gcs plan``."""
    g = p.add_argument_group("simulator ground truth (world.json)")
    g.add_argument(
        "--world",
        action="store_true",
        help="also write OUT/world.json: true beacon positions and radio noise "
        "for `gcs sitl --world` (docs/sitl.md)",
    )
    g.add_argument(
        "--truth-offset-m",
        type=float,
        default=0.0,
        metavar="M",
        help="move every true beacon M metres from its CSV position, in a "
        "seeded random direction (default 0)",
    )
    g.add_argument(
        "--shadowing-db",
        type=float,
        default=0.0,
        metavar="S",
        help="log-normal shadowing sigma in dB added to each RSSI sample "
        "(default 0: exact eq. 1)",
    )
    add_radio_argument(g)
    g.add_argument(
        "--world-seed",
        type=int,
        default=0,
        metavar="N",
        help="seed of the offsets and of the simulator's noise (default 0)",
    )


def add_radio_argument(g: argparse._ActionsContainer) -> None:
    """``--radio exact|realistic``: the simulated radio's preset (docs/sitl.md)."""
    g.add_argument(
        "--radio",
        choices=tuple(RADIO_PRESETS),
        default="exact",
        help="simulated radio: exact (eq. 1, default) or realistic (correlated "
        "shadowing 1 dB over 30 m, 2 dB fading, 1 dB steps, -115 dBm floor, "
        "beacon P0 and exponent off by 1 dB and 0.05; --shadowing-db "
        "replaces its shadowing sigma; docs/sitl.md)",
    )


def world_files_from_args(
    record: PlanRecord, args: argparse.Namespace
) -> dict[str, bytes]:
    """``{"world.json": ...}`` when ``--world`` was given, else ``{}``
    (:func:`gcs.world_files.world_files`), with the record's launch points."""
    return world_files(
        record.plan,
        launch_points=record.launch_points,
        world=args.world,
        truth_offset_m=args.truth_offset_m,
        shadowing_db=args.shadowing_db,
        world_seed=args.world_seed,
        radio=args.radio,
    )

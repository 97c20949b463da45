"""``gcs plan --world``: write the simulator's ground truth (``world.json``).

The schema is the one ``sitl --world`` reads (docs/sitl.md), produced by
:func:`planner.world.dump_world`.
"""

from __future__ import annotations

import argparse
import math

from gcs.errors import UsageError
from planner.types import Plan
from planner.world import dump_world, world_from_scenario

__all__ = ["add_world_arguments", "world_files"]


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
    g.add_argument(
        "--world-seed",
        type=int,
        default=0,
        metavar="N",
        help="seed of the offsets and of the simulator's noise (default 0)",
    )


def world_files(plan: Plan, args: argparse.Namespace) -> dict[str, bytes]:
    """``{"world.json": ...}`` when ``--world`` was given, else ``{}``."""
    if not getattr(args, "world", False):
        if args.truth_offset_m or args.shadowing_db:
            raise UsageError(
                "--truth-offset-m and --shadowing-db describe world.json; add --world"
            )
        return {}
    if not math.isfinite(args.shadowing_db) or args.shadowing_db < 0:
        raise UsageError(f"--shadowing-db must be >= 0 dB, got {args.shadowing_db}")
    world = world_from_scenario(
        plan.scenario,
        displacement_m=args.truth_offset_m,
        seed=args.world_seed,
        shadowing_sigma_db=args.shadowing_db,
    )
    return {"world.json": dump_world(world).encode("utf-8")}

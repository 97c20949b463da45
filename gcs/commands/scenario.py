"""``gcs scenario``: write a paper-style random targets CSV."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from gcs.atomic import atomic_write_text
from gcs.params import parse_home
from planner.io import write_scenario
from planner.scenario_gen import DEFAULT_HOME, paper_scenario

__all__ = ["register"]


def register(sub: Any) -> None:
    p: argparse.ArgumentParser = sub.add_parser(
        "scenario",
        help="write a paper-style random targets CSV",
        description=(
            "Targets uniform in a square (5 km) with home at its south-west corner, "
            "three coarse positions per target uniform in a disk (100 m) around it, "
            "as in the paper's Sec. VII-A. Same --targets and --seed give the same file."
        ),
    )
    p.add_argument(
        "--targets", type=int, required=True, metavar="M", help="number of targets"
    )
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument(
        "--side", type=float, default=5000.0, help="square side, m (default 5000)"
    )
    p.add_argument(
        "--disk", type=float, default=100.0, help="anchor disk radius, m (default 100)"
    )
    p.add_argument(
        "--no-anchors",
        action="store_true",
        help="write only target rows (the planner then places the anchors)",
    )
    p.add_argument(
        "--home",
        metavar="LAT,LON[,ALT]",
        help=f"home (default {DEFAULT_HOME.lat_deg},{DEFAULT_HOME.lon_deg},{DEFAULT_HOME.alt_m:g})",
    )
    p.add_argument(
        "-o", "--output", type=Path, help="write here instead of standard output"
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    home = parse_home(args.home) if args.home else DEFAULT_HOME
    scenario = paper_scenario(
        args.targets,
        seed=args.seed,
        side_m=args.side,
        disk_m=args.disk,
        home=home,
        with_anchors=not args.no_anchors,
        # Every written scenario plans: a thin triangle is drawn again.
        locatable=True,
    )
    text = write_scenario(
        scenario,
        comment=(
            f"paper-style scenario: gcs scenario --targets {args.targets} --seed {args.seed}"
            f" --side {args.side:g} --disk {args.disk:g}"
            + (" --no-anchors" if args.no_anchors else "")
        ),
    )
    if args.output is None:
        sys.stdout.write(text)
    else:
        atomic_write_text(args.output, text)
    return 0

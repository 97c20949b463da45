"""The ``gcs`` command line: parse, call the library, map errors to exit codes.

Exit codes (DESIGN.md): 0 success; 1 the mission failed at run time (including
an infeasible plan); 2 bad input or usage. Tracebacks only with ``--debug``.

Each subcommand lives in ``gcs/commands/<name>.py`` and exposes
``register(subparsers)``, which adds its parser and sets ``func`` to a
``run(args) -> int``.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from importlib import import_module

from gcs.errors import GcsError
from planner.errors import InfeasiblePlanError, InvalidScenarioError

__all__ = ["main"]

# Subcommand -> (module under gcs.commands, one-line help), in --help order.
# Only the chosen command's module is imported: the others would load
# pymavlink, scipy.optimize or Dask for nothing.
COMMANDS: dict[str, tuple[str, str]] = {
    "plan": ("plan", "plan routes for every UAV from a targets CSV"),
    "scenario": ("scenario", "write a paper-style random targets CSV"),
    "export": (
        "export",
        "write .plan / .waypoints / GeoJSON / map / report from OUT_DIR/plan.json",
    ),
    "import": (
        "import_",
        "read a QGroundControl .plan or a QGC WPL 110/120 .waypoints file",
    ),
    "sitl": ("sitl", "run simulated MAVLink vehicles on loopback UDP"),
    "upload": ("upload", "upload each vehicle's mission and verify it by downloading"),
    "fly": ("fly", "arm, start and monitor every vehicle; collect RSSI"),
    "rtl": ("rtl", "abort: command every vehicle home now (or --land in place)"),
    "locate": ("locate", "trilaterate the targets from the flight's RSSI samples"),
    "calibrate": (
        "calibrate",
        "fit the energy model (e_mo, e_p, climb, battery) to flown flights",
    ),
    "run": (
        "run",
        "plan, fly the fleet on the embedded simulator and locate the targets",
    ),
    "refine": (
        "refine",
        "fly a second sortie for the targets located worse than asked",
    ),
    "bench": ("bench", "reproduce the paper's evaluation; scale runs; sweeps on Dask"),
}


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # type: ignore[override]
        self.print_usage(sys.stderr)
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser(argv: Sequence[str] | None = None) -> argparse.ArgumentParser:
    """The parser; only the command named in ``argv`` is complete.

    With ``argv`` None every command is complete (tests, documentation). With
    an ``argv`` that names no command (``gcs --help``, a typo) none is: each
    command is then only its name and one-line help, so no command module,
    and none of the planner, scipy or networkx behind them, is imported.
    """
    parser = _Parser(
        prog="gcs",
        description=(
            "Plan, fly and evaluate cooperative multi-UAV RSSI trilateration "
            "missions: fair-energy routes for groups of three UAVs, MAVLink "
            "missions, QGC exports, a simulator and target localization."
        ),
    )
    parser.add_argument(
        "--debug", action="store_true", help="show tracebacks on errors"
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    chosen = None if argv is None else next((a for a in argv if a in COMMANDS), "")
    for name, (module, text) in COMMANDS.items():
        if chosen is None or name == chosen:
            import_module(f"gcs.commands.{module}").register(sub)
        else:
            sub.add_parser(name, help=text)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args_list = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser(args_list)
    args = parser.parse_args(args_list)
    try:
        code: int = args.func(args)
    except InvalidScenarioError as err:
        if args.debug:
            raise
        print(f"gcs: error: {err}", file=sys.stderr)
        return 2
    except InfeasiblePlanError as err:
        if args.debug:
            raise
        print(f"gcs: infeasible: {err}", file=sys.stderr)
        return 1
    except GcsError as err:
        if args.debug:
            raise
        print(f"gcs: error: {err}", file=sys.stderr)
        return err.exit_code
    except KeyboardInterrupt:
        print("gcs: interrupted", file=sys.stderr)
        return 130
    return code

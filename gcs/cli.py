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

# Subcommand modules under gcs.commands, in --help order.
COMMANDS: tuple[str, ...] = (
    "plan",
    "scenario",
    "export",
    "import_",
    "sitl",
    "locate",
)


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # type: ignore[override]
        self.print_usage(sys.stderr)
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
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
    for name in COMMANDS:
        import_module(f"gcs.commands.{name}").register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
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

"""The command table: every command registers itself; only the chosen one loads."""

from __future__ import annotations

import argparse
import subprocess
import sys

from gcs.cli import COMMANDS, build_parser


def _subcommands(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    raise AssertionError("no subcommands")


def test_every_command_module_registers_its_name() -> None:
    full = _subcommands(build_parser())
    assert list(full) == list(COMMANDS)
    for name, parser in full.items():
        # a command either runs itself or has subcommands that do (bench)
        has_subs = any(
            isinstance(a, argparse._SubParsersAction) for a in parser._actions
        )
        assert has_subs or parser.get_default("func") is not None, name


def test_only_the_chosen_command_is_complete() -> None:
    subs = _subcommands(build_parser(["plan", "x.csv"]))
    assert subs["plan"].get_default("func") is not None
    assert subs["fly"].get_default("func") is None


def test_planning_does_not_load_mavlink_or_dask() -> None:
    code = (
        "import sys\n"
        "from gcs.cli import build_parser\n"
        "build_parser(['plan', 'missions/small.csv'])\n"
        "print(','.join(m for m in ('pymavlink', 'dask', 'scipy.optimize') if m in sys.modules))\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=60
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == ""

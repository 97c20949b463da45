"""``gcs --help`` and every ``gcs COMMAND --help`` stay light.

One fresh interpreter loads what most commands share and may load (numpy,
pyproj, pymavlink's dialect, ``gcs.export``), then forks one child per command
line; each child reports which heavy modules it loaded: the planner's solver,
scipy, networkx and matplotlib take 0.2 to 1 s each to import and no help
text needs them. A default ``gcs plan`` needs no scipy either.
``scripts/measure_startup.py`` measures the times.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import TypedDict

import pytest

from gcs.cli import COMMANDS

# Top-level packages, and the planner modules behind `planner.solve.plan`.
FORBIDDEN = (
    "scipy",
    "networkx",
    "matplotlib",
    "planner.solve",
    "planner.tdca",
    "planner.fair",
    "planner.bounds",
    "planner.routing",
    "planner.rebalance",
    "planner.exact_allocation",
)


class Report(TypedDict):
    """What one command line did: its exit code, the modules it loaded."""

    exit: int | str | None
    forbidden: list[str]
    commands: list[str]


_CHILD = """
import contextlib, io, json, os, sys
runs, forbidden = json.loads(sys.argv[1]), json.loads(sys.argv[2])

def heavy():
    return sorted(
        m for m in sys.modules
        if any(m == f or m.startswith(f + ".") for f in forbidden)
    )

# Allowed, and shared by most commands: loaded once, before forking (a
# forbidden module they pulled in would show in `base`).
import numpy, pyproj, pymavlink.dialects.v20.common
import gcs.cli, gcs.export, gcs.params
base = heavy()
children = []
for argv in runs:
    r, w = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: run one command line, report, exit
        os.close(r)
        try:
            with contextlib.redirect_stdout(io.StringIO()), \\
                    contextlib.redirect_stderr(io.StringIO()):
                try:
                    code = gcs.cli.main(argv)
                except SystemExit as done:
                    code = done.code
            report = {
                "exit": code,
                "forbidden": heavy(),
                "commands": sorted(
                    m for m in sys.modules if m.startswith("gcs.commands.")
                ),
            }
        except BaseException as err:
            report = {"exit": repr(err), "forbidden": [], "commands": []}
        with os.fdopen(w, "w") as f:
            json.dump(report, f)
        os._exit(0)
    os.close(w)
    children.append((" ".join(argv), pid, r))
out = {"": {"exit": 0, "forbidden": base, "commands": []}}
for key, pid, r in children:
    with os.fdopen(r) as f:
        out[key] = json.load(f)
    os.waitpid(pid, 0)
print(json.dumps(out))
"""

CASES = [pytest.param([name, "--help"], id=name) for name in COMMANDS]


SMALL = Path(__file__).resolve().parents[2] / "missions" / "small.csv"


@pytest.fixture(scope="module")
def loaded(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Report]:
    """What each command line loaded, keyed by its argv joined with spaces."""
    out_dir = tmp_path_factory.mktemp("plan")
    runs = [
        ["--help"],
        *([name, "--help"] for name in COMMANDS),
        ["plan", str(SMALL), "--uavs", "6", "--out", str(out_dir)],
    ]
    done = subprocess.run(
        [sys.executable, "-c", _CHILD, json.dumps(runs), json.dumps(FORBIDDEN)],
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, "OPENBLAS_NUM_THREADS": "1"},  # no BLAS threads to fork
        check=False,
    )
    assert done.returncode == 0, done.stderr
    out: dict[str, Report] = json.loads(done.stdout)
    assert out.pop("") == {"exit": 0, "forbidden": [], "commands": []}
    for key, report in out.items():
        assert report["exit"] in (0, None), f"gcs {key}: {report['exit']}"
    return out


def test_top_level_help_loads_no_command_module(
    loaded: dict[str, Report],
) -> None:
    assert loaded["--help"]["forbidden"] == []
    assert loaded["--help"]["commands"] == []


@pytest.mark.parametrize("argv", CASES)
def test_command_help_loads_no_solver_scipy_networkx_or_matplotlib(
    loaded: dict[str, Report], argv: list[str]
) -> None:
    assert loaded[" ".join(argv)]["forbidden"] == []


def _plan_loaded(loaded: dict[str, Report]) -> list[str]:
    (key,) = (k for k in loaded if k.startswith("plan ") and "--help" not in k)
    return loaded[key]["forbidden"]


def test_a_default_plan_loads_no_scipy(loaded: dict[str, Report]) -> None:
    # Its spanning trees skip Delaunay (planner.tdca.minimum_spanning_tree).
    assert [m for m in _plan_loaded(loaded) if m.split(".")[0] == "scipy"] == []


def test_a_default_plan_loads_no_matplotlib(
    loaded: dict[str, Report],
) -> None:
    assert [m for m in _plan_loaded(loaded) if m.split(".")[0] == "matplotlib"] == []

"""Package boundaries that import-linter cannot see at run time."""

from __future__ import annotations

import inspect
import subprocess
import sys

import planner


def test_import_planner_loads_no_mavlink_or_plotting() -> None:
    # Sockets and asyncio are kept out of planner's own code by import-linter;
    # pyproj's dependencies load the socket module, so it is not checked here.
    code = (
        "import sys, planner, planner.solve, planner.planfile, planner.io\n"
        "bad = [m for m in ('pymavlink', 'mavsdk', 'matplotlib', 'gcs', 'sitl')"
        " if m in sys.modules]\n"
        "print(','.join(bad))\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=60
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == ""


def test_public_api_matches_all() -> None:
    assert planner.__all__ == sorted(planner.__all__)
    for name in planner.__all__:
        value = getattr(planner, name)
        assert not inspect.ismodule(value), name
        assert getattr(value, "__module__", "").startswith("planner."), name


def test_planner_types_loads_no_scipy_or_networkx() -> None:
    """The simulator imports planner.types; that must stay light."""
    code = (
        "import sys, planner.types, planner.geo\n"
        "print(','.join(m for m in ('scipy', 'networkx', 'planner.solve') if m in sys.modules))\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=60
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == ""

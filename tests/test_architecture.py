"""Package boundaries that import-linter cannot see at run time."""

from __future__ import annotations

import inspect
import pkgutil
import subprocess
import sys
import tomllib
from pathlib import Path
from typing import Any

import planner

PYPROJECT = Path(__file__).resolve().parents[1] / "pyproject.toml"

SITL_MAY_IMPORT = frozenset(
    {
        "planner.types",
        "planner.geo",
        "planner.errors",
        "planner.jsontext",
        "planner.worldfile",
    }
)
"""The planner modules the simulator may import; every other one is forbidden
by the sitl contract in pyproject.toml (planner.localize above all)."""


def _pyproject() -> dict[str, Any]:
    with PYPROJECT.open("rb") as f:
        return tomllib.load(f)


def _contracts() -> list[dict[str, Any]]:
    contracts: list[dict[str, Any]] = _pyproject()["tool"]["importlinter"]["contracts"]
    return contracts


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


def test_gcs_public_api_matches_all() -> None:
    """gcs's curated API: sorted, every name resolves to a gcs class or
    function (no module, nothing re-exported from elsewhere), and the CLI's
    command modules are not part of it."""
    import gcs

    assert gcs.__all__ == sorted(gcs.__all__)
    assert set(dir(gcs)) >= set(gcs.__all__)
    for name in gcs.__all__:
        value = getattr(gcs, name)
        assert not inspect.ismodule(value), name
        module = getattr(value, "__module__", "")
        assert module.startswith("gcs."), (name, module)
        assert not module.startswith(("gcs.commands", "gcs.cli")), (name, module)


def test_import_gcs_loads_nothing_heavy() -> None:
    """`import gcs` is the lazy table only: no MAVLink dialect, numpy or solver
    until a name is used."""
    code = (
        "import sys, gcs\n"
        "bad = [m for m in ('pymavlink', 'numpy', 'scipy', 'networkx', 'planner.solve',"
        " 'gcs.link') if m in sys.modules]\n"
        "print(','.join(bad))\n"
        "gcs.Fleet\n"
        "print('gcs.link' in sys.modules)\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=60
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.splitlines() == ["", "True"]  # nothing heavy, then gcs.link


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


def test_sitl_contract_classifies_every_planner_module() -> None:
    """A new planner module is forbidden to sitl, or allowed here on purpose."""
    modules = {f"planner.{m.name}" for m in pkgutil.iter_modules(planner.__path__)}
    (sitl,) = [
        c
        for c in _contracts()
        if c["type"] == "forbidden" and c["source_modules"] == ["sitl"]
    ]
    forbidden = {m for m in sitl["forbidden_modules"] if m.startswith("planner.")}
    assert not forbidden & SITL_MAY_IMPORT
    assert modules >= SITL_MAY_IMPORT, "SITL_MAY_IMPORT names a module that is gone"
    assert forbidden <= modules, (
        f"the sitl contract lists modules that are gone: {sorted(forbidden - modules)}"
    )
    new = sorted(modules - forbidden - SITL_MAY_IMPORT)
    assert not new, (
        f"{', '.join(new)}: add to the sitl contract's forbidden_modules in "
        "pyproject.toml, or to SITL_MAY_IMPORT here if the simulator needs it"
    )


def test_every_package_has_a_place_in_the_layers() -> None:
    tool = _pyproject()["tool"]
    packages = set(tool["setuptools"]["packages"])
    assert set(tool["importlinter"]["root_packages"]) == packages
    (layers,) = [c for c in _contracts() if c["type"] == "layers"]
    placed = {p.strip() for layer in layers["layers"] for p in layer.split("|")}
    assert placed == packages


def test_bench_cli_loads_only_the_standard_library() -> None:
    """`gcs --help` registers bench's parser: that must not load the planner."""
    code = (
        "import sys, bench.cli\n"
        "print(','.join(m for m in ('gcs', 'planner', 'numpy', 'dask') if m in sys.modules))\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=60
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == ""

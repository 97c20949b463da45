"""The acceptance sweeps and the reference sweeps: small grids beside the paper's.

- ``ortools30``: N' = 4 groups, 60 and 120 targets, 10 seeds; ``fair`` (its
  1 s limit), TDCA-MinMax, and the OR-Tools reference given exactly 30 s per
  plan at both sizes (``CellOptions(ortools_scaled=False)``; the paper sweep
  scales a shorter limit with the target count);
- ``large``: 1 000 targets, 10 groups, 5 seeds; ``fair`` with a 10 s
  ``--time-limit`` (the acceptance is 10 s for the whole plan; the stop
  criterion fires 5 % early, and after its last poll the plan still needs
  about 0.14 s at this size), and TDCA-MinMax;
- ``pyvrp30``: the PyVRP reference (:mod:`bench.pyvrp_ref`) given 30 s per
  plan at the points and seeds of ``ortools30``: a second min-max yardstick
  beside OR-Tools (not one of the acceptance criteria). ``fair`` is compared from
  ``ortools30``: beside two 30 s searches on a loaded 2-core machine, its 1 s
  of wall time buys too little CPU to say what it finds;
- ``bestknown``: ``pyvrp-triples``, PyVRP on ``fair``'s own distances with
  ``fair``'s allocation, given 120 s per plan at the points and seeds of
  ``ortools30``: the best plans known for these scenarios, an upper
  reference beside the lower bounds (how far ``fair``'s 1 s plans are from
  what a long search finds).

All run on the paper sweeps' machinery (:func:`bench.sweep.run_sweep`: Dask
or serial, a resumable journal, cells of :mod:`bench.cells`).
:func:`write_outputs` writes ``<name>.csv`` (one row per cell: the columns of
``paper.csv`` plus fair's search rounds and stop reason) and
``<name>-meta.json`` (the grid and the command that ran it);
:mod:`bench.report` turns them into the acceptance table of
``docs/benchmarks.md``.
"""

from __future__ import annotations

import json
import re
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from bench.cells import PYVRPS, REFERENCE, Cell, CellOptions, Row
from bench.files import replace_text
from bench.paper import ROW_FIELDS, write_rows

__all__ = [
    "CHECKS",
    "CSV_FIELDS",
    "CheckGrid",
    "grid_from_meta",
    "write_outputs",
]

CSV_FIELDS: tuple[str, ...] = (
    *(f for f in ROW_FIELDS if f != "key"),
    "search_rounds",
    "stopped_by",
    "peak_rss_mib",
    "key",
)
"""Columns of ``<name>.csv``; ``time_s`` is the wall time of the whole plan."""

_NAME = re.compile(r"[a-z0-9][a-z0-9_-]*")


@dataclass(frozen=True, slots=True, kw_only=True)
class CheckGrid:
    """Targets x groups x seeds x methods under one set of options."""

    name: str
    targets: tuple[int, ...]
    groups: tuple[int, ...]
    seeds: int
    methods: tuple[str, ...]
    options: CellOptions

    def __post_init__(self) -> None:
        if not _NAME.fullmatch(self.name):
            raise ValueError(f"check name {self.name!r}: use a-z, 0-9, '-', '_'")
        if not (self.targets and self.groups and self.methods) or self.seeds < 1:
            raise ValueError(f"empty check grid {self}")

    def cells(self) -> list[Cell]:
        """Every cell, the longest expected first (keeps the workers busy)."""
        cells = [
            Cell(n_targets=m, n_groups=g, seed=s, method=method, options=self.options)
            for m in self.targets
            for g in self.groups
            for s in range(self.seeds)
            for method in self.methods
        ]
        return sorted(cells, key=lambda c: (-_expected_s(c), c.key))

    def meta(self) -> dict[str, Any]:
        """The grid as JSON-able fields (:func:`grid_from_meta` reads them back)."""
        return {
            "name": self.name,
            "targets": list(self.targets),
            "groups": list(self.groups),
            "seeds": self.seeds,
            "methods": list(self.methods),
            "options": asdict(self.options),
        }


def _expected_s(cell: Cell) -> float:
    """A rough guess of a cell's seconds, only to order the work."""
    routing = 0.005 * cell.n_targets  # a TDCA plan: ~5 s at 1 000 targets
    if cell.method == REFERENCE:
        return cell.options.ortools_limit_for(cell.n_targets) + routing
    if cell.method in PYVRPS:
        return cell.options.pyvrp_time_limit_s + routing
    if cell.method == "fair":
        return cell.options.fair_time_limit_s
    return routing


def grid_from_meta(meta: dict[str, Any]) -> CheckGrid:
    return CheckGrid(
        name=str(meta["name"]),
        targets=tuple(meta["targets"]),
        groups=tuple(meta["groups"]),
        seeds=int(meta["seeds"]),
        methods=tuple(meta["methods"]),
        options=CellOptions(**meta["options"]),
    )


CHECKS: dict[str, CheckGrid] = {
    "ortools30": CheckGrid(
        name="ortools30",
        targets=(60, 120),
        groups=(4,),
        seeds=10,
        methods=("fair", "tdca", "ortools"),
        options=CellOptions(
            ortools_time_limit_s=30.0, fair_time_limit_s=1.0, ortools_scaled=False
        ),
    ),
    "large": CheckGrid(
        name="large",
        targets=(1000,),
        groups=(10,),
        seeds=5,
        methods=("fair", "tdca"),
        options=CellOptions(
            ortools_time_limit_s=30.0, fair_time_limit_s=10.0, ortools_scaled=False
        ),
    ),
    "pyvrp30": CheckGrid(
        name="pyvrp30",
        targets=(60, 120),
        groups=(4,),
        seeds=10,
        methods=("pyvrp",),
        options=CellOptions(
            pyvrp_time_limit_s=30.0, fair_time_limit_s=1.0, ortools_scaled=False
        ),
    ),
    "bestknown": CheckGrid(
        name="bestknown",
        targets=(60, 120),
        groups=(4,),
        seeds=10,
        methods=("pyvrp-triples",),
        options=CellOptions(
            pyvrp_time_limit_s=120.0, fair_time_limit_s=1.0, ortools_scaled=False
        ),
    ),
    "xlarge": CheckGrid(
        name="xlarge",
        targets=(10000,),
        groups=(80,),
        seeds=2,
        methods=("fair", "tdca"),
        options=CellOptions(
            ortools_time_limit_s=30.0, fair_time_limit_s=60.0, ortools_scaled=False
        ),
    ),
}
"""The acceptance grids, by name (``gcs bench acceptance NAME``); ``xlarge``
is ``fair`` at 10 000 targets (on-demand distances, granular search);
``pyvrp30`` the PyVRP reference at the points of ``ortools30``, ``bestknown``
PyVRP on ``fair``'s distances there, given 120 s."""


def write_outputs(
    grid: CheckGrid, rows: Sequence[Row], run: dict[str, Any], out_dir: Path
) -> list[Path]:
    """``<name>.csv`` and ``<name>-meta.json``: the grid plus ``run`` (command...)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    csv_path = write_rows(out_dir / f"{grid.name}.csv", rows, CSV_FIELDS)
    meta_path = out_dir / f"{grid.name}-meta.json"
    replace_text(meta_path, json.dumps({**run, **grid.meta()}, indent=2) + "\n")
    return [csv_path, meta_path]

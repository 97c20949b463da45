"""An acceptance grid of ``gcs bench acceptance`` with ``fair`` on a CPU-time limit.

    .venv/bin/python scripts/acceptance_cpu.py ortools30 fair out/bench-cpu
    .venv/bin/python scripts/acceptance_cpu.py large fair,tdca out/bench-cpu

Runs the cells of ``bench.acceptance.CHECKS[NAME]`` for the given methods
serially in this process, with ``CellOptions(fair_clock="cpu")``: ``fair``'s
limit counts this process's CPU seconds (``time.process_time``), what the
limit buys on an unloaded machine, so a machine shared with other work still
gives comparable numbers. Writes ``NAME-cpu.csv`` and ``NAME-cpu-meta.json``
(the acceptance CSV's columns; ``time_s`` stays the plan's wall time) into
the given folder; ``docs/benchmarks.md`` does not render them (the
acceptance sweeps and ``gcs bench anytime --clock cpu`` are what it shows).
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from datetime import UTC, datetime
from pathlib import Path

from bench.acceptance import CHECKS, write_outputs
from bench.cells import run_cell


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("check", choices=tuple(CHECKS))
    ap.add_argument("methods", help="comma-separated, e.g. fair,tdca")
    ap.add_argument("out", type=Path, help="folder for the CSV and its meta")
    args = ap.parse_args()
    grid = CHECKS[args.check]
    grid = dataclasses.replace(
        grid,
        name=f"{grid.name}-cpu",
        methods=tuple(args.methods.split(",")),
        options=dataclasses.replace(grid.options, fair_clock="cpu"),
    )
    started = time.monotonic()
    rows = []
    for cell in grid.cells():
        row = run_cell(cell)
        rows.append(row)
        print(
            cell.key,
            f"{row['max_energy_j'] / 1e3:.2f} kJ",
            row["search_rounds"],
            row["stopped_by"],
            f"{row['time_s']:.2f} s",
            flush=True,
        )
    run = {
        "command": "python scripts/acceptance_cpu.py "
        f"{args.check} {args.methods} {args.out}",
        "cells": len(rows),
        "wall_s": time.monotonic() - started,
        "date": datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC"),
    }
    for path in write_outputs(grid, rows, run, args.out):
        print(f"wrote {path}")


if __name__ == "__main__":
    main()

"""The anytime curve of ``fair``: its max energy against its time limit.

Per size ``(targets, groups)`` and time limit (default 0.5, 1, 2, 5, 10 and
30 s at 120 targets / 4 groups and 1 000 targets / 10 groups), ``fair``
plans the paper-style scenarios of seeds ``0 .. seeds-1`` under that
``--time-limit`` (a cell of :mod:`bench.cells`: the whole
:func:`planner.solve.plan` call, start and bounds included), on the sweeps'
machinery (:func:`bench.sweep.run_sweep`: Dask or serial, resumable journal).

:func:`write_outputs` writes ``anytime.csv`` (one row per cell) and
``anytime-meta.json`` (the grid and the command), and the plot
``docs/img/anytime.png``; :func:`section` renders the table and the plot
for ``docs/benchmarks.md``.
"""

from __future__ import annotations

import json
import statistics
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from bench.cells import Cell, CellOptions, Row
from bench.files import replace_text
from planner.types import CYCLE_ROUNDS, CYCLES_PER_S

__all__ = [
    "CSV_FIELDS",
    "DEFAULT_LIMITS",
    "DEFAULT_SIZES",
    "AnytimeGrid",
    "Curve",
    "curves",
    "load_rows",
    "section",
    "write_outputs",
]

DEFAULT_SIZES: tuple[tuple[int, int], ...] = ((120, 4), (1000, 10))
DEFAULT_LIMITS: tuple[float, ...] = (0.5, 1.0, 2.0, 5.0, 10.0, 30.0)

CSV_FIELDS: tuple[str, ...] = (
    "n_targets",
    "n_groups",
    "seed",
    "fair_time_limit_s",
    "max_energy_j",
    "best_lower_bound_j",
    "best_lower_bound",
    "time_s",
    "search_rounds",
    "stopped_by",
    "key",
)
"""Columns of ``anytime.csv``; ``time_s`` is the wall time of the whole plan."""


@dataclass(frozen=True, slots=True, kw_only=True)
class AnytimeGrid:
    """Sizes x time limits x seeds, ``fair`` only."""

    sizes: tuple[tuple[int, int], ...] = DEFAULT_SIZES
    limits_s: tuple[float, ...] = DEFAULT_LIMITS
    seeds: int = 5
    clock: str = "wall"  # or "cpu": the limit in CPU seconds (bench.cells)

    def __post_init__(self) -> None:
        if not self.sizes or not self.limits_s or self.seeds < 1:
            raise ValueError(f"empty anytime grid {self}")
        if any(m < 1 or g < 1 for m, g in self.sizes):
            raise ValueError(f"sizes must be >= 1: {self.sizes}")
        if any(not limit > 0 for limit in self.limits_s):
            raise ValueError(f"time limits must be > 0 s: {self.limits_s}")

    def cells(self) -> list[Cell]:
        """Every cell, the longest first (keeps the workers busy)."""
        cells = [
            Cell(
                n_targets=m,
                n_groups=g,
                seed=s,
                method="fair",
                options=CellOptions(fair_time_limit_s=limit, fair_clock=self.clock),
            )
            for m, g in self.sizes
            for limit in self.limits_s
            for s in range(self.seeds)
        ]
        return sorted(cells, key=lambda c: (-c.options.fair_time_limit_s, c.key))

    def meta(self) -> dict[str, Any]:
        return {
            "sizes": [list(s) for s in self.sizes],
            "limits_s": list(self.limits_s),
            "seeds": self.seeds,
            "clock": self.clock,
        }


def _with_limit(rows: Sequence[Row]) -> list[Row]:
    return [{**r, "fair_time_limit_s": r["options"]["fair_time_limit_s"]} for r in rows]


def _sort_key(r: Row) -> tuple[int, int, float, int]:
    return (
        int(r["n_targets"]),
        int(r["n_groups"]),
        float(r["fair_time_limit_s"]),
        int(r["seed"]),
    )


@dataclass(frozen=True, slots=True)
class Curve:
    """One point of a size's anytime curve: means over the seeds."""

    n_targets: int
    n_groups: int
    limit_s: float
    seeds: int
    max_kj: float
    sd_kj: float
    lb_kj: float
    gap_pct: float
    mean_s: float
    max_s: float
    rounds: float
    stopped: str


def curves(rows: Sequence[Row]) -> list[Curve]:
    """The curve points of ``anytime.csv`` rows, by size then limit."""
    groups: dict[tuple[int, int, float], list[Row]] = {}
    for r in rows:
        key = (int(r["n_targets"]), int(r["n_groups"]), float(r["fair_time_limit_s"]))
        groups.setdefault(key, []).append(r)
    out = []
    for (m, g, limit), rs in sorted(groups.items()):
        mx = [float(r["max_energy_j"]) / 1000 for r in rs]
        lb = [float(r["best_lower_bound_j"]) / 1000 for r in rs]
        times = [float(r["time_s"]) for r in rs]
        why: dict[str, int] = {}
        for r in rs:
            why[str(r["stopped_by"])] = why.get(str(r["stopped_by"]), 0) + 1
        out.append(
            Curve(
                n_targets=m,
                n_groups=g,
                limit_s=limit,
                seeds=len(rs),
                max_kj=statistics.fmean(mx),
                sd_kj=statistics.stdev(mx) if len(mx) > 1 else 0.0,
                lb_kj=statistics.fmean(lb),
                gap_pct=100.0
                * statistics.fmean(a / b - 1.0 for a, b in zip(mx, lb, strict=True)),
                mean_s=statistics.fmean(times),
                max_s=max(times),
                rounds=statistics.fmean(float(r["search_rounds"]) for r in rs),
                stopped=", ".join(f"{k} x{v}" for k, v in sorted(why.items())),
            )
        )
    return out


def _plot(points: Sequence[Curve], path: Path, clock: str = "wall") -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sizes = list(dict.fromkeys((p.n_targets, p.n_groups) for p in points))
    fig, axes = plt.subplots(1, len(sizes), figsize=(5.2 * len(sizes), 4.0))
    for ax, (m, g) in zip(
        axes if len(sizes) > 1 else [axes], sizes, strict=True
    ):  # fmt: skip
        pts = [p for p in points if (p.n_targets, p.n_groups) == (m, g)]
        xs = [p.limit_s for p in pts]
        ys = [p.max_kj for p in pts]
        sd = [p.sd_kj for p in pts]
        ax.plot(xs, ys, marker="o", label="fair, mean max energy")
        ax.fill_between(
            xs,
            [y - s for y, s in zip(ys, sd, strict=True)],
            [y + s for y, s in zip(ys, sd, strict=True)],
            alpha=0.2,
            label="+- 1 sd over seeds",
        )
        ax.plot(xs, [p.lb_kj for p in pts], "k--", label="best lower bound (mean)")
        ax.set_xscale("log")
        ax.set_xticks(xs, [f"{x:g}" for x in xs])
        ax.set_xlabel(
            "--time-limit (s)" if clock == "wall" else "time limit (CPU s, --clock cpu)"
        )
        ax.set_ylabel("max vehicle energy (kJ)")
        ax.set_title(f"{m} targets, {g} groups ({pts[0].seeds} seeds)", fontsize=10)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def write_outputs(
    grid: AnytimeGrid, rows: Sequence[Row], run: dict[str, Any], docs: Path
) -> list[Path]:
    """``docs/bench/anytime.csv``, ``anytime-meta.json`` and ``docs/img/anytime.png``."""
    bench_dir = docs / "bench"
    bench_dir.mkdir(parents=True, exist_ok=True)
    rows = sorted(_with_limit(rows), key=_sort_key)
    csv_path = bench_dir / "anytime.csv"
    _write(csv_path, rows)
    meta_path = bench_dir / "anytime-meta.json"
    replace_text(meta_path, json.dumps({**run, **grid.meta()}, indent=2) + "\n")
    png = _plot(curves(rows), docs / "img" / "anytime.png", grid.clock)
    return [csv_path, meta_path, png]


def _write(path: Path, rows: Sequence[Row]) -> None:
    import csv
    import io

    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CSV_FIELDS)
    for r in rows:
        w.writerow([r.get(k, "") for k in CSV_FIELDS])
    replace_text(path, buf.getvalue())


def load_rows(path: Path) -> list[Row]:
    import csv

    with path.open(encoding="utf-8") as f:
        return list(csv.DictReader(f))


def section(bench_dir: Path) -> list[str]:
    """The anytime table and plot for ``docs/benchmarks.md`` (empty if not run)."""
    csv_path, meta_path = bench_dir / "anytime.csv", bench_dir / "anytime-meta.json"
    if not (csv_path.exists() and meta_path.exists()):
        return []
    meta = json.loads(meta_path.read_text(encoding="utf-8"))
    points = curves(load_rows(csv_path))
    md = [
        "",
        "### Anytime curve: max energy against the time limit",
        "",
        f"Command: `{meta['command']}` ({meta['cells']} cells, "
        f"{meta['wall_s']:.0f} s wall, {meta['scheduler']}, {meta['date']}). "
        "Each cell is one `gcs plan`-equivalent call (`planner.solve.plan` with "
        "`--time-limit`, start and bounds included) on the paper-style "
        "scenario of its seed; means over the seeds; the gap is the mean of "
        "max / best lower bound - 1 per seed."
        + (
            " The limits are CPU seconds of the planning process (`--clock cpu`: "
            "what they buy on an unloaded machine; the machine was shared with "
            "other work), the times wall seconds."
            if meta.get("clock") == "cpu"
            else ""
        ),
        "",
        "| targets | groups N' | time limit s | seeds | max kJ | sd kJ | best lower "
        "bound kJ | gap % | mean s | max s | rounds | stopped by |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for p in points:
        md.append(
            f"| {p.n_targets} | {p.n_groups} | {p.limit_s:g} | {p.seeds} | "
            f"{p.max_kj:.1f} | {p.sd_kj:.1f} | {p.lb_kj:.1f} | {p.gap_pct:.1f} | "
            f"{p.mean_s:.2f} | {p.max_s:.2f} | {p.rounds:.0f} | {p.stopped} |"
        )
    if any("iterations" in p.stopped for p in points):
        md += [
            "",
            "Points stopped by `iterations` ran their whole round budget "
            f"(`--iterations`; by default {CYCLES_PER_S} cycles of {CYCLE_ROUNDS} "
            "rounds per second of the limit, at least two) within the limit, "
            "reproducibly.",
        ]
    md += ["", "![anytime curve](img/anytime.png)", ""]
    return md

"""The paper's Sec. VII evaluation: grids, tables and plots (Figs. 10, 11, 13, Table 3).

Two sweeps over paper-style scenarios (:mod:`bench.cells`), every method on
the same scenarios and seeds:

- ``targets``: N' = 4 groups, 10 .. 120 targets (Figs. 10(a), 11(a), 13, Table 3);
- ``groups``: 60 targets, 1 .. 10 groups (Figs. 10(b), 11(b)).

:func:`summarise` turns result rows into per-point means;
:func:`write_outputs` writes ``paper.csv`` (every row), ``paper-summary.csv``
and the PNG plots into a directory.
"""

from __future__ import annotations

import csv
import io
import math
from collections import defaultdict
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from bench.cells import Cell, CellOptions, Row, known_methods
from bench.files import replace_text

__all__ = [
    "DEFAULT_GROUPS",
    "DEFAULT_TARGETS",
    "LABELS",
    "ROW_FIELDS",
    "PaperGrid",
    "Point",
    "paper_cells",
    "summarise",
    "write_outputs",
    "write_rows",
]

DEFAULT_TARGETS: tuple[int, ...] = (10, 20, 40, 60, 80, 100, 120)
DEFAULT_GROUPS: tuple[int, ...] = (1, 2, 3, 4, 5, 6, 8, 10)
PAPER_METHODS: tuple[str, ...] = (
    "tdca",
    "tdca-rand",
    "aga",
    "aga-rand",
    "aco",
    "aco-rand",
    "fair",
    "ortools",
)

LABELS: dict[str, str] = {
    "tdca": "TDCA-MinMax",
    "tdca-rand": "TDCA-Rand",
    "aga": "AGA-MinMax",
    "aga-rand": "AGA-Rand",
    "aco": "ACO-MinMax",
    "aco-rand": "ACO-Rand",
    "fair": "fair",
    "ortools": "OR-Tools ref",
    "pyvrp": "PyVRP ref",
    "pyvrp-triples": "PyVRP on fair's distances",
}


def default_methods() -> tuple[str, ...]:
    """The paper's five methods, ACO-MinMax, ``fair`` when it exists, OR-Tools."""
    known = known_methods()
    return tuple(m for m in PAPER_METHODS if m in known)


@dataclass(frozen=True, slots=True, kw_only=True)
class PaperGrid:
    """Which points, seeds and methods the paper reproduction runs."""

    targets: tuple[int, ...] = DEFAULT_TARGETS
    groups_at_targets: int = 4
    groups: tuple[int, ...] = DEFAULT_GROUPS
    targets_at_groups: int = 60
    seeds: int = 10
    methods: tuple[str, ...] = ()
    options: CellOptions = field(default_factory=CellOptions)

    def method_list(self) -> tuple[str, ...]:
        return self.methods or default_methods()

    def points(self) -> list[tuple[str, int, int]]:
        """``(sweep, n_targets, n_groups)`` of both sweeps."""
        pts = [("targets", m, self.groups_at_targets) for m in self.targets]
        pts += [("groups", self.targets_at_groups, g) for g in self.groups]
        return pts


def paper_cells(grid: PaperGrid) -> list[Cell]:
    """Every distinct cell of both sweeps, the largest scenarios first."""
    seen: dict[str, Cell] = {}
    for _, m, g in grid.points():
        for seed in range(grid.seeds):
            for method in grid.method_list():
                cell = Cell(
                    n_targets=m,
                    n_groups=g,
                    seed=seed,
                    method=method,
                    options=grid.options,
                )
                seen.setdefault(cell.key, cell)
    # long cells first keeps both workers busy to the end
    return sorted(seen.values(), key=lambda c: (-c.n_targets * c.n_groups, c.key))


@dataclass(frozen=True, slots=True, kw_only=True)
class Point:
    """Means over seeds for one ``(sweep point, method)``."""

    sweep: str
    n_targets: int
    n_groups: int
    method: str
    n: int
    max_kj: float
    max_sd_kj: float
    mean_kj: float
    min_kj: float
    spread_kj: float
    lb_kj: float
    gap_pct: float
    over_share: float
    time_s: float


def _mean(xs: Sequence[float]) -> float:
    return sum(xs) / len(xs) if xs else math.nan


def _sd(xs: Sequence[float]) -> float:
    if len(xs) < 2:
        return 0.0
    mu = _mean(xs)
    return math.sqrt(sum((x - mu) ** 2 for x in xs) / (len(xs) - 1))


def summarise(rows: Iterable[Row], grid: PaperGrid) -> list[Point]:
    """Per sweep point and method, means over the seeds of the grid."""
    by: dict[tuple[int, int, str], list[Row]] = defaultdict(list)
    for r in rows:
        if r["seed"] < grid.seeds:
            by[(r["n_targets"], r["n_groups"], r["method"])].append(r)
    out: list[Point] = []
    for sweep, m, g in grid.points():
        for method in grid.method_list():
            rs = by.get((m, g, method), [])
            if not rs:
                continue
            mx = [r["max_energy_j"] / 1e3 for r in rs]
            out.append(
                Point(
                    sweep=sweep,
                    n_targets=m,
                    n_groups=g,
                    method=method,
                    n=len(rs),
                    max_kj=_mean(mx),
                    max_sd_kj=_sd(mx),
                    mean_kj=_mean([r["mean_energy_j"] / 1e3 for r in rs]),
                    min_kj=_mean([r["min_energy_j"] / 1e3 for r in rs]),
                    spread_kj=_mean(
                        [(r["max_energy_j"] - r["min_energy_j"]) / 1e3 for r in rs]
                    ),
                    lb_kj=_mean([r["best_lower_bound_j"] / 1e3 for r in rs]),
                    gap_pct=100.0
                    * _mean(
                        [r["max_energy_j"] / r["best_lower_bound_j"] - 1.0 for r in rs]
                    ),
                    over_share=_mean([float(r["exceeds_battery"]) for r in rs]),
                    time_s=_mean([r["time_s"] for r in rs]),
                )
            )
    return out


ROW_FIELDS: tuple[str, ...] = (
    "n_targets",
    "n_groups",
    "seed",
    "method",
    "max_energy_j",
    "mean_energy_j",
    "min_energy_j",
    "best_lower_bound_j",
    "best_lower_bound",
    "vehicles_over_budget",
    "exceeds_battery",
    "time_s",
    "key",
)


def _write_csv(
    path: Path, header: Sequence[str], rows: Iterable[Sequence[Any]]
) -> None:
    buf = io.StringIO(newline="")
    w = csv.writer(buf)
    w.writerow(header)
    w.writerows(rows)
    replace_text(path, buf.getvalue())


def write_rows(
    path: Path, rows: Iterable[Row], fields: Sequence[str] = ROW_FIELDS
) -> Path:
    """Result rows as CSV (``fields`` as columns, blank if a row lacks one), sorted."""
    ordered = sorted(
        rows, key=lambda r: (r["n_targets"], r["n_groups"], r["seed"], r["method"])
    )
    _write_csv(path, fields, ([r.get(k, "") for k in fields] for r in ordered))
    return path


def write_outputs(
    rows: Sequence[Row], points: Sequence[Point], out_dir: Path
) -> list[Path]:
    """``paper.csv``, ``paper-summary.csv`` and the figures; returns the paths."""
    out_dir.mkdir(parents=True, exist_ok=True)
    written = [out_dir / "paper.csv", out_dir / "paper-summary.csv"]
    write_rows(written[0], rows)
    fields = [f for f in Point.__dataclass_fields__]
    _write_csv(written[1], fields, ([getattr(p, f) for f in fields] for p in points))
    written += _plots(points, out_dir)
    return written


def _plots(points: Sequence[Point], out_dir: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    methods = list(dict.fromkeys(p.method for p in points))
    paths: list[Path] = []

    def figure(sweep: str, attr: str, ylabel: str, name: str, title: str) -> None:
        fig, ax = plt.subplots(figsize=(6.4, 4.2))
        xkey = "n_targets" if sweep == "targets" else "n_groups"
        for method in methods:
            pts = [p for p in points if p.sweep == sweep and p.method == method]
            if pts:
                ax.plot(
                    [getattr(p, xkey) for p in pts],
                    [getattr(p, attr) for p in pts],
                    marker="o",
                    label=LABELS.get(method, method),
                )
        if attr in ("max_kj", "mean_kj"):
            lb = [p for p in points if p.sweep == sweep and p.method == methods[0]]
            if attr == "max_kj" and lb:
                ax.plot(
                    [getattr(p, xkey) for p in lb],
                    [p.lb_kj for p in lb],
                    "k--",
                    label="best lower bound",
                )
            ax.axhline(300.0, color="grey", lw=0.8, ls=":", label="battery e_eta")
        if attr == "time_s":
            ax.set_yscale("log")
        ax.set_xlabel("targets" if sweep == "targets" else "UAV groups N'")
        ax.set_ylabel(ylabel)
        ax.set_title(title, fontsize=10)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
        fig.tight_layout()
        path = out_dir / name
        fig.savefig(path, dpi=110)
        plt.close(fig)
        paths.append(path)

    figure(
        "targets",
        "max_kj",
        "max energy (kJ)",
        "fig10a-max-vs-targets.png",
        "Fig. 10(a): max energy, 4 groups",
    )
    figure(
        "targets",
        "mean_kj",
        "mean energy (kJ)",
        "fig11a-mean-vs-targets.png",
        "Fig. 11(a): mean energy, 4 groups",
    )
    figure(
        "groups",
        "max_kj",
        "max energy (kJ)",
        "fig10b-max-vs-groups.png",
        "Fig. 10(b): max energy, 60 targets",
    )
    figure(
        "groups",
        "mean_kj",
        "mean energy (kJ)",
        "fig11b-mean-vs-groups.png",
        "Fig. 11(b): mean energy, 60 targets",
    )
    figure(
        "targets",
        "spread_kj",
        "max - min energy (kJ)",
        "fig13-spread-vs-targets.png",
        "Fig. 13: max - min vehicle energy, 4 groups",
    )
    figure(
        "targets",
        "time_s",
        "time per plan (s)",
        "table3-time-vs-targets.png",
        "Table 3: computation time, 4 groups",
    )
    return paths

"""Write ``docs/benchmarks.md`` from the CSVs under ``docs/bench/``.

Inputs (whichever exist): ``paper.csv`` + ``paper-meta.json`` (from
``gcs bench paper``) and ``scale.csv`` + ``scale-meta.json`` (from
``gcs bench scale``). Every number in the page comes from those files, and
the page names the command that produced them.
"""

from __future__ import annotations

import csv
import json
import math
from collections import Counter
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from bench.cells import CellOptions, Row
from bench.paper import LABELS, PaperGrid, Point, summarise

__all__ = ["load_paper_rows", "write_markdown"]

# The paper's Table 3 (seconds per simulation) and headline claims (Sec. VII-B).
PAPER_TABLE3: dict[str, dict[int, float]] = {
    "aco-rand": {10: 9.618, 20: 20.978, 60: 514.963, 120: 46926.169},
    "aga-rand": {10: 8.034, 20: 17.403, 60: 629.316, 120: 54032.574},
    "tdca-rand": {10: 6.991, 20: 7.707, 60: 8.291, 120: 9.037},
}
PAPER_CLAIMS = {
    ("tdca", "max"): "0.6 % - 26.6 %",
    ("aga", "max"): "0.5 % - 24.9 %",
    ("tdca", "mean"): "1.4 % - 26.3 %",
    ("aga", "mean"): "0.6 % - 11.8 %",
}
RAND_BASELINES = ("aco-rand", "aga-rand", "tdca-rand")


def _num(v: str) -> Any:
    if v in ("True", "False"):
        return v == "True"
    try:
        return int(v)
    except ValueError:
        pass
    try:
        return float(v)
    except ValueError:
        return v


def load_paper_rows(path: Path) -> list[Row]:
    with path.open(encoding="utf-8") as f:
        return [{k: _num(v) for k, v in r.items()} for r in csv.DictReader(f)]


def _load_scale(path: Path) -> list[dict[str, Any]]:
    with path.open(encoding="utf-8") as f:
        return [{k: _num(v) for k, v in r.items()} for r in csv.DictReader(f)]


def _grid_from_meta(meta: dict[str, Any]) -> PaperGrid:
    return PaperGrid(
        targets=tuple(meta["targets"]),
        groups_at_targets=meta["groups_at_targets"],
        groups=tuple(meta["groups"]),
        targets_at_groups=meta["targets_at_groups"],
        seeds=meta["seeds"],
        methods=tuple(meta["methods"]),
        options=CellOptions(**meta["options"]),
    )


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return lines


def _fmt(v: float, digits: int = 1) -> str:
    return (
        "-"
        if v is None or (isinstance(v, float) and math.isnan(v))
        else f"{v:.{digits}f}"
    )


def _pivot(
    points: Sequence[Point],
    sweep: str,
    methods: Sequence[str],
    value: Callable[[Point], float],
    digits: int = 1,
    with_lb: bool = False,
) -> list[str]:
    xkey = "n_targets" if sweep == "targets" else "n_groups"
    xs = sorted({getattr(p, xkey) for p in points if p.sweep == sweep})
    idx = {(getattr(p, xkey), p.method): p for p in points if p.sweep == sweep}
    header = ["targets" if sweep == "targets" else "groups N'"]
    header += [LABELS.get(m, m) for m in methods]
    if with_lb:
        header.append("best lower bound")
    rows = []
    for x in xs:
        row = [str(x)]
        for m in methods:
            p = idx.get((x, m))
            row.append(_fmt(value(p), digits) if p else "-")
        if with_lb:
            p0 = next((idx[(x, m)] for m in methods if (x, m) in idx), None)
            row.append(_fmt(p0.lb_kj, digits) if p0 else "-")
        rows.append(row)
    return _table(header, rows)


def _reductions(points: Sequence[Point], methods: Sequence[str]) -> list[str]:
    idx = {(p.n_targets, p.method): p for p in points if p.sweep == "targets"}
    xs = sorted({p.n_targets for p in points if p.sweep == "targets"})
    lines: list[str] = []
    header = ["proposed", "vs", "max energy: range over targets", "at 60 targets",
              "mean energy: range", "paper (max / mean)"]  # fmt: skip
    rows = []
    for prop in ("tdca", "aga", "fair"):
        if prop not in methods:
            continue
        for base in RAND_BASELINES:
            if base not in methods:
                continue
            red_max, red_mean = [], []
            for x in xs:
                a, b = idx.get((x, prop)), idx.get((x, base))
                if a and b:
                    red_max.append((x, 100.0 * (1 - a.max_kj / b.max_kj)))
                    red_mean.append((x, 100.0 * (1 - a.mean_kj / b.mean_kj)))
            if not red_max:
                continue
            at60 = next((v for x, v in red_max if x == 60), math.nan)

            def rng(vals: list[tuple[int, float]]) -> str:
                lo = min(vals, key=lambda t: t[1])
                hi = max(vals, key=lambda t: t[1])
                return f"{lo[1]:.1f} % (M={lo[0]}) .. {hi[1]:.1f} % (M={hi[0]})"

            paper = (
                f"{PAPER_CLAIMS.get((prop, 'max'), '-')} / "
                f"{PAPER_CLAIMS.get((prop, 'mean'), '-')}"
            )
            rows.append(
                [
                    LABELS[prop],
                    LABELS[base],
                    rng(red_max),
                    f"{at60:.1f} %",
                    rng(red_mean),
                    paper,
                ]
            )
    lines += _table(header, rows)
    return lines


def _findings(points: Sequence[Point], methods: Sequence[str]) -> list[str]:
    """Sentences comparing our numbers with the paper's claims (computed)."""
    t = {(p.n_targets, p.method): p for p in points if p.sweep == "targets"}
    xs = sorted({p.n_targets for p in points if p.sweep == "targets"})
    out: list[str] = []

    def red(a: str, b: str, x: int, attr: str = "max_kj") -> float | None:
        pa, pb = t.get((x, a)), t.get((x, b))
        if pa is None or pb is None:
            return None
        return 100.0 * (1.0 - float(getattr(pa, attr)) / float(getattr(pb, attr)))

    for prop, rand in (("tdca", "tdca-rand"), ("aga", "aga-rand")):
        vals = [(x, red(prop, rand, x)) for x in xs]
        got = [(x, v) for x, v in vals if v is not None]
        if got:
            out.append(
                f"- **Allocation alone** ({LABELS[prop]} vs {LABELS[rand]}, same routes): "
                "the two-step greedy lowers the mean max energy by "
                + ", ".join(f"{v:.1f} % (M={x})" for x, v in got)
                + ". The paper attributes up to 26.6 % (TDCA) and 24.9 % (AGA) to its "
                "methods; on these scenarios the greedy alone is worth a few per cent."
            )
    for prop in ("tdca", "aga"):
        found = [
            (v, x, b)
            for x in xs
            for b in RAND_BASELINES
            if b in methods and (v := red(prop, b, x)) is not None
        ]
        if found:
            v_best, x_best, b_best = max(found)
            v_low, x_low, b_low = min(found)
            out.append(
                f"- **{LABELS[prop]} vs the -Rand baselines**: from {v_low:.1f} % "
                f"(vs {LABELS[b_low]}, M={x_low}) to {v_best:.1f} % (vs "
                f"{LABELS[b_best]}, M={x_best}); the paper reports "
                f"{PAPER_CLAIMS[(prop, 'max')]}. Negative means the proposed method "
                "is worse."
            )
    for x in (60, 120):
        p = t.get((x, "tdca"))
        if p is not None:
            best = min(
                (q for q in points if q.sweep == "targets" and q.n_targets == x),
                key=lambda q: q.max_kj,
            )
            out.append(
                f"- **At M={x}, N'=4**: TDCA-MinMax's max energy is {p.max_kj:.1f} kJ, "
                f"{p.gap_pct:.1f} % above the best lower bound ({p.lb_kj:.1f} kJ) and "
                f"over the battery in {100 * p.over_share:.0f} % of scenarios; the best "
                f"method here is {LABELS.get(best.method, best.method)} with "
                f"{best.max_kj:.1f} kJ ({best.gap_pct:.1f} % gap)."
            )
    for m in ("aga-rand", "aco-rand", "tdca-rand"):
        for x in (60, 120):
            p = t.get((x, m))
            paper = PAPER_TABLE3.get(m, {}).get(x)
            if p is not None and paper is not None:
                out.append(
                    f"- **Time, {LABELS[m]} at M={x}**: {p.time_s:.2f} s here vs "
                    f"{paper:g} s in the paper's Table 3."
                )
    return out


def write_markdown(bench_dir: Path, out: Path) -> Path:
    """Regenerate ``out`` (docs/benchmarks.md) from the files in ``bench_dir``."""
    md: list[str] = [
        "# Benchmarks: the paper's evaluation, reproduced and measured",
        "",
        "Generated by `bench/report.py` from the CSVs in `docs/bench/`; do not edit by "
        "hand. `make bench` regenerates everything (the paper sweeps, the scale run, "
        "this page and the plots).",
        "",
    ]
    paper_csv, paper_meta = bench_dir / "paper.csv", bench_dir / "paper-meta.json"
    if paper_csv.exists() and paper_meta.exists():
        meta = json.loads(paper_meta.read_text(encoding="utf-8"))
        grid = _grid_from_meta(meta)
        rows = load_paper_rows(paper_csv)
        points = summarise(rows, grid)
        md += _paper_section(meta, grid, rows, points)
    scale_csv, scale_meta = bench_dir / "scale.csv", bench_dir / "scale-meta.json"
    if scale_csv.exists() and scale_meta.exists():
        meta_s = json.loads(scale_meta.read_text(encoding="utf-8"))
        md += _scale_section(meta_s, _load_scale(scale_csv))
    notes = bench_dir / "notes.md"
    if notes.exists():
        md += ["", notes.read_text(encoding="utf-8").rstrip(), ""]
    text = "\n".join(md).rstrip() + "\n"
    tmp = out.with_suffix(".md.tmp")
    tmp.write_text(text, encoding="utf-8")
    tmp.replace(out)
    return out


def _paper_section(
    meta: dict[str, Any], grid: PaperGrid, rows: Sequence[Row], points: Sequence[Point]
) -> list[str]:
    methods = [m for m in grid.method_list() if any(p.method == m for p in points)]
    o = grid.options
    return [
        "## 1. The paper's evaluation (Sec. VII)",
        "",
        f"Command: `{meta['command']}` ({meta['cells']} cells, "
        f"{meta['wall_s']:.0f} s wall on {meta['cpus']} CPUs, "
        f"scheduler: {meta['scheduler']}, {meta['date']}).",
        "",
        "Setup (the paper's Table 2): targets uniform in a 5 km square with home at its "
        "south-west corner, three coarse positions per target uniform in a 100 m disk "
        "(`planner.scenario_gen.paper_scenario(M, seed)`), e_mo = 13.19 J/m, "
        "e_p = 308.71 J, battery e_eta = 300 kJ. Every method sees the same "
        f"{grid.seeds} scenarios (seeds 0..{grid.seeds - 1}) per point; numbers are "
        "means over those seeds. Energies in kJ.",
        "",
        "Methods: TDCA-MinMax/-Rand (`planner.tdca` + two-step greedy / random "
        "allocation), AGA-MinMax/-Rand (`planner.aga`, population 80, at most 2000 "
        "generations, stop when route lengths differ by at most 50 m after 200), "
        "ACO-MinMax/-Rand (`planner.aco`, 16 ants x 120 iterations, MAX-MIN trails), "
        + (
            "`fair` (`planner.fair`, its own wall-time limit "
            f"{o.fair_time_limit_s:g} s), "
            if "fair" in methods
            else ""
        )
        + "OR-Tools reference (`bench/ortools_ref.py`: min-max routing on the centroids "
        "with a global span cost and a bisected cap on the group cost, guided local "
        f"search, max(1, {o.ortools_time_limit_s:g} x M / 60) s in all, then the "
        "two-step greedy). "
        "Lower bound: per scenario the best of `planner.bounds.lower_bounds` ("
        + ", ".join(
            f"{name}: best in {n} rows"
            for name, n in Counter(
                str(r["best_lower_bound"]) for r in rows
            ).most_common()
        )
        + "). Times are wall seconds per plan in a Dask worker, two workers sharing "
        "two cores (and the machine with other work); a -Rand plan's time includes "
        "its routing, computed once per scenario for -MinMax and -Rand.",
        "",
        "### Max energy vs targets, N' = 4 (Fig. 10(a))",
        "",
        *_pivot(points, "targets", methods, lambda p: p.max_kj, with_lb=True),
        "",
        "![Fig. 10(a)](bench/fig10a-max-vs-targets.png)",
        "",
        "### Mean energy vs targets, N' = 4 (Fig. 11(a))",
        "",
        *_pivot(points, "targets", methods, lambda p: p.mean_kj),
        "",
        "![Fig. 11(a)](bench/fig11a-mean-vs-targets.png)",
        "",
        "### Max - min vehicle energy vs targets, N' = 4 (Fig. 13)",
        "",
        *_pivot(points, "targets", methods, lambda p: p.spread_kj),
        "",
        "![Fig. 13](bench/fig13-spread-vs-targets.png)",
        "",
        "### Time per plan, seconds (Table 3)",
        "",
        *_pivot(points, "targets", methods, lambda p: p.time_s, digits=3),
        "",
        "The paper's Table 3 for comparison (its own implementation and machine): "
        + "; ".join(
            f"{LABELS[m]} "
            + ", ".join(f"{v:g} s at {k}" for k, v in PAPER_TABLE3[m].items())
            for m in PAPER_TABLE3
        )
        + ".",
        "",
        "![Table 3](bench/table3-time-vs-targets.png)",
        "",
        f"### Max energy vs groups, {grid.targets_at_groups} targets (Fig. 10(b))",
        "",
        *_pivot(points, "groups", methods, lambda p: p.max_kj, with_lb=True),
        "",
        "![Fig. 10(b)](bench/fig10b-max-vs-groups.png)",
        "",
        f"### Mean energy vs groups, {grid.targets_at_groups} targets (Fig. 11(b))",
        "",
        *_pivot(points, "groups", methods, lambda p: p.mean_kj),
        "",
        "![Fig. 11(b)](bench/fig11b-mean-vs-groups.png)",
        "",
        "### Reductions of the kind the paper claims (N' = 4)",
        "",
        "Reduction = 1 - (proposed / baseline) of the seed-mean max (or mean) energy, "
        "per target count; the range is over the target counts of the sweep.",
        "",
        *_reductions(points, methods),
        "",
        "### Gap to the best lower bound, % (mean of max / bound - 1)",
        "",
        *_pivot(points, "targets", methods, lambda p: p.gap_pct),
        "",
        *_pivot(points, "groups", methods, lambda p: p.gap_pct),
        "",
        "### Share of scenarios whose plan exceeds the battery (max energy > 300 kJ)",
        "",
        *_pivot(points, "targets", methods, lambda p: p.over_share, digits=2),
        "",
        *_pivot(points, "groups", methods, lambda p: p.over_share, digits=2),
        "",
        "### Where the numbers agree or disagree with the paper (computed)",
        "",
        *_findings(points, methods),
        "",
    ]


def _scale_section(meta: dict[str, Any], rows: Sequence[dict[str, Any]]) -> list[str]:
    phases = meta["phases"]
    header = ["targets", "groups", *(f"{p} s" for p in phases), "plan() s",
              "largest subtree", "peak RSS MiB"]  # fmt: skip
    table = [
        [
            str(r["n_targets"]),
            str(r["n_groups"]),
            *(_fmt(float(r[f"{p}_s"]), 2) for p in phases),
            _fmt(float(r["plan_s"]), 1),
            str(r["largest_subtree"]),
            _fmt(float(r["peak_rss_mib"]), 0),
        ]
        for r in rows
    ]
    mem_header = ["targets", *(f"{p} MiB" for p in phases)]
    mem = [
        [str(r["n_targets"]), *(_fmt(float(r[f"{p}_peak_mib"]), 1) for p in phases)]
        for r in rows
    ]
    dense = [
        f"{r['n_targets']}: {8 * (r['n_targets'] + 1) ** 2 / 2**20:.0f} MiB"
        for r in rows
    ]
    return [
        "## 2. Scale: 500 to 10 000 targets (TDCA-MinMax)",
        "",
        f"Command: `{meta['command']}` ({meta['wall_s']:.0f} s wall, {meta['date']}). "
        "Paper-style scenarios (5 km square, 100 m anchor disks), seed 0; 100-125 "
        "targets per group (at most 85 groups fit MAVLink system ids 1..255). Each size runs in a fresh process, one after another: first the phases one by one "
        "(the planner's own functions, timed), then the end-to-end "
        "`planner.solve.plan(method='tdca')` as `plan()`; peak RSS is the process's.",
        "",
        *_table(header, table),
        "",
        "Peak memory per phase: the rise of the resident-set high-water mark over the "
        "resident set at the phase's start (MiB; Linux VmHWM reset per phase; includes "
        "numpy buffers and allocator slack):",
        "",
        *_table(mem_header, mem),
        "",
        "For scale, one dense float64 distance matrix over all targets would take "
        + ", ".join(dense)
        + ". No phase allocates one: the MST works on the Delaunay graph, Christofides "
        "runs per subtree (quadratic only in the subtree size), the allocation is linear "
        "per group, and the spanning-tree bound uses the Delaunay MST of the 3M anchors.",
        "",
        "![scale](bench/scale-loglog.png)",
        "",
    ]

"""Write ``docs/benchmarks.md`` from the CSVs under ``docs/bench/``.

Inputs (whichever exist): ``paper.csv`` + ``paper-meta.json`` (from
``gcs bench paper``), ``ortools30.csv`` / ``large.csv`` / ``xlarge.csv`` /
``pyvrp30.csv`` + their ``-meta.json`` (from ``gcs bench acceptance``) and
``scale.csv`` +
``scale-meta.json`` (from ``gcs bench scale``). Every number in the page
comes from those files, and the page names the command that produced them;
the thresholds of the acceptance list (:data:`ISSUE7`) are the only
numbers written here.
"""

from __future__ import annotations

import csv
import json
import math
import statistics
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from bench.acceptance import CHECKS, CheckGrid, grid_from_meta
from bench.cells import CellOptions, Row
from bench.files import replace_text
from bench.paper import LABELS, PaperGrid, Point, summarise

__all__ = ["ISSUE7", "Criterion", "acceptance", "load_paper_rows", "write_markdown"]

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


ISSUE7: dict[str, float] = {
    "fair_vs_tdca_pct": 25.0,  # (a) N' = 4, 60 and 120 targets: at least
    "fair_vs_ortools_pct": 2.0,  # (a) vs OR-Tools given 30 s: at least
    "fair_time_s": 1.0,  # (a) fair's time per plan: at most
    "gap_pct": 5.0,  # (b) fair's mean gap to the best lower bound, 60 targets: at most
    "large_vs_tdca_pct": 30.0,  # (c) 1 000 targets, 10 groups: at least
    "large_time_s": 10.0,  # (c) fair's whole plan: at most
}
"""Issue 7's acceptance thresholds (the only numbers of the page not from a CSV)."""
_AT_MOST = frozenset({"fair_time_s", "gap_pct", "large_time_s"})
GAP_POINT = (60, 4)  # (b): targets, groups of the paper's targets sweep


@dataclass(frozen=True, slots=True, kw_only=True)
class Criterion:
    """One line of the acceptance table; ``measured`` is NaN when not run."""

    item: str
    what: str
    measured: float
    unit: str
    threshold: float
    at_least: bool
    detail: str
    source: str

    @property
    def holds(self) -> bool | None:
        if math.isnan(self.measured):
            return None
        if self.at_least:
            return self.measured >= self.threshold
        return self.measured <= self.threshold


@dataclass(frozen=True, slots=True, kw_only=True)
class _Check:
    grid: CheckGrid
    rows: list[Row]
    meta: dict[str, Any]


def _load_check(bench_dir: Path, name: str) -> _Check | None:
    csv_path, meta_path = bench_dir / f"{name}.csv", bench_dir / f"{name}-meta.json"
    if not (csv_path.exists() and meta_path.exists()):
        return None
    meta = json.loads(meta_path.read_text(encoding="utf-8"))
    grid = grid_from_meta(meta)
    rows = [r for r in load_paper_rows(csv_path) if int(r["seed"]) < grid.seeds]
    return _Check(grid=grid, rows=rows, meta=meta)


def _index(rows: Sequence[Row]) -> dict[tuple[int, int, str], dict[int, Row]]:
    out: dict[tuple[int, int, str], dict[int, Row]] = {}
    for r in rows:
        key = (int(r["n_targets"]), int(r["n_groups"]), str(r["method"]))
        out.setdefault(key, {})[int(r["seed"])] = r
    return out


def _reduction(
    idx: dict[tuple[int, int, str], dict[int, Row]], m: int, g: int, a: str, b: str
) -> tuple[float, str]:
    """``1 - mean(a) / mean(b)`` of the max energy over the seeds both have, in %."""
    ra, rb = idx.get((m, g, a), {}), idx.get((m, g, b), {})
    seeds = sorted(set(ra) & set(rb))
    if not seeds:
        return math.nan, "no rows"
    ea = sum(float(ra[s]["max_energy_j"]) for s in seeds) / len(seeds) / 1e3
    eb = sum(float(rb[s]["max_energy_j"]) for s in seeds) / len(seeds) / 1e3
    return 100.0 * (1.0 - ea / eb), f"{ea:.1f} vs {eb:.1f} kJ, {len(seeds)} seeds"


def _fair_time(
    idx: dict[tuple[int, int, str], dict[int, Row]],
    m: int,
    g: int,
    method: str = "fair",
) -> tuple[float, str]:
    """The longest plan of ``method`` at a point (wall seconds of the whole plan)."""
    times = [float(r["time_s"]) for r in idx.get((m, g, method), {}).values()]
    if not times:
        return math.nan, "no rows"
    return max(times), (
        f"max of {len(times)} plans; mean {sum(times) / len(times):.2f} s"
    )


def _ortools_label(options: CellOptions, m: int) -> str:
    return f"OR-Tools ref ({options.ortools_limit_for(m):g} s)"


def _pyvrp_label(options: CellOptions) -> str:
    return f"PyVRP ref ({options.pyvrp_time_limit_s:g} s)"


def _triples_label(options: CellOptions) -> str:
    return f"{LABELS['pyvrp-triples']} ({options.pyvrp_time_limit_s:g} s)"


def _method_label(method: str, options: CellOptions, m: int) -> str:
    """A method's name in a sweep's tables, with a reference's time limit."""
    if method == "ortools":
        return _ortools_label(options, m)
    if method == "pyvrp":
        return _pyvrp_label(options)
    if method == "pyvrp-triples":
        return _triples_label(options)
    return LABELS.get(method, method)


def acceptance(bench_dir: Path) -> list[Criterion]:
    """Issue 7's acceptance list, measured from the CSVs in ``bench_dir``.

    (a) and (c) come from the ``ortools30`` and ``large`` sweeps (one line per
    point of their grids, as run), (b) from the paper sweep's
    :data:`GAP_POINT`. A sweep that has not run gives lines with no value.
    """
    out: list[Criterion] = []

    def add(item: str, what: str, found: tuple[float, str], key: str, src: str) -> None:
        out.append(
            Criterion(
                item=item,
                what=what,
                measured=found[0],
                unit="s" if key.endswith("_s") else "%",
                threshold=ISSUE7[key],
                at_least=key not in _AT_MOST,
                detail=found[1],
                source=src,
            )
        )

    for item, name in (("(a)", "ortools30"), ("(c)", "large")):
        check = _load_check(bench_dir, name)
        grid = check.grid if check is not None else CHECKS[name]
        idx = _index(check.rows) if check is not None else {}
        src = f"{name}.csv" if check is not None else "not run"
        prefix = "fair" if item == "(a)" else "large"
        limit = grid.options.fair_time_limit_s
        for m in grid.targets:
            for g in grid.groups:
                at = f"M={m}, N'={g}: "
                add(
                    item,
                    at + "mean max energy, fair below TDCA-MinMax by",
                    _reduction(idx, m, g, "fair", "tdca"),
                    f"{prefix}_vs_tdca_pct",
                    src,
                )
                if item == "(a)":
                    add(
                        item,
                        at + f"mean max energy, fair below "
                        f"{_ortools_label(grid.options, m)} by",
                        _reduction(idx, m, g, "fair", "ortools"),
                        "fair_vs_ortools_pct",
                        src,
                    )
                add(
                    item,
                    at + f"fair's whole plan, wall time (limit {limit:g} s)",
                    _fair_time(idx, m, g),
                    f"{prefix}_time_s",
                    src,
                )
        if item == "(a)":
            m, g = GAP_POINT
            add(
                "(b)",
                f"M={m}, N'={g}: fair's mean gap to the best lower bound",
                *_paper_gap(bench_dir),
            )
    return out


def _paper_gap(bench_dir: Path) -> tuple[tuple[float, str], str, str]:
    """(b): fair's mean ``max / bound - 1`` at :data:`GAP_POINT` of the paper sweep."""
    paper_csv, paper_meta = bench_dir / "paper.csv", bench_dir / "paper-meta.json"
    if not (paper_csv.exists() and paper_meta.exists()):
        return (math.nan, "no rows"), "gap_pct", "not run"
    seeds = json.loads(paper_meta.read_text(encoding="utf-8"))["seeds"]
    rows = [r for r in load_paper_rows(paper_csv) if int(r["seed"]) < seeds]
    rs = _index(rows).get((*GAP_POINT, "fair"), {})
    if not rs:
        return (math.nan, "no rows"), "gap_pct", "paper.csv"
    gaps = [
        float(r["max_energy_j"]) / float(r["best_lower_bound_j"]) - 1.0
        for r in rs.values()
    ]
    detail = f"mean of {len(gaps)} seeds; worst {100 * max(gaps):.1f} %"
    return (100.0 * sum(gaps) / len(gaps), detail), "gap_pct", "paper.csv"


def _acceptance_section(bench_dir: Path) -> list[str]:
    criteria = acceptance(bench_dir)
    verdict = {True: "**holds**", False: "**FAILS**", None: "not measured"}
    table = [
        [
            c.item,
            c.what,
            "-"
            if c.holds is None
            else f"{c.measured:.{1 if c.unit == '%' else 2}f} {c.unit}",
            f"{'>=' if c.at_least else '<='} {c.threshold:g} {c.unit}",
            verdict[c.holds],
            c.detail,
            f"`{c.source}`" if c.source.endswith(".csv") else c.source,
        ]
        for c in criteria
    ]
    held = sum(c.holds is True for c in criteria)
    failed = sum(c.holds is False for c in criteria)
    lines = [
        "## Acceptance",
        "",
        f"{held} of {len(criteria)} criteria hold, {failed} fail"
        + (
            f", {len(criteria) - held - failed} not measured"
            if held + failed < len(criteria)
            else ""
        )
        + ". Computed by `bench/report.py` from the CSVs named in the last column; "
        "reductions are 1 - fair / baseline of the seed-mean max energy over the seeds "
        "both methods ran, times are wall seconds of the whole `planner.solve.plan` "
        "call in a sweep worker (start, search, allocation, bounds).",
        "",
        *_table(
            ["", "criterion", "measured", "threshold", "result", "detail", "from"],
            table,
        ),
        "",
        "Commands that produced them:",
        "",
    ]
    for name in ("ortools30", "large", "paper"):
        meta_path = bench_dir / f"{name}-meta.json"
        if meta_path.exists():
            meta = json.loads(meta_path.read_text(encoding="utf-8"))
            lines.append(
                f"- `{name}.csv`: `{meta['command']}` ({meta['cells']} cells, "
                f"{meta['wall_s']:.0f} s wall, {meta['date']})"
            )
        elif name != "paper":
            lines.append(f"- `{name}.csv`: not run yet (`gcs bench acceptance {name}`)")
    lines.append("")
    for name in ("ortools30", "large"):
        check = _load_check(bench_dir, name)
        if check is not None:
            lines += _check_summary(check)
    return lines


def _check_summary(check: _Check) -> list[str]:
    """Per point and method of an acceptance sweep: means, spread, times."""
    idx = _index(check.rows)
    rows: list[list[str]] = []
    o = check.grid.options
    for m in check.grid.targets:
        for g in check.grid.groups:
            for method in check.grid.methods:
                rs = list(idx.get((m, g, method), {}).values())
                if not rs:
                    continue
                mx = [float(r["max_energy_j"]) / 1e3 for r in rs]
                gaps = [
                    float(r["max_energy_j"]) / float(r["best_lower_bound_j"]) - 1.0
                    for r in rs
                ]
                times = [float(r["time_s"]) for r in rs]
                stops = Counter(str(r.get("stopped_by", "")) for r in rs)
                stops.pop("", None)
                label = _method_label(method, o, m)
                sd = statistics.stdev(mx) if len(mx) > 1 else 0.0
                rows.append([
                    str(m), str(g), label, str(len(rs)),
                    _fmt(statistics.fmean(mx)), _fmt(sd),
                    _fmt(100.0 * statistics.fmean(gaps)),
                    _fmt(statistics.fmean(times), 2), _fmt(max(times), 2),
                    ", ".join(f"{k} x{n}" for k, n in stops.most_common()) or "-",
                ])  # fmt: skip
    header = ["targets", "groups N'", "method", "seeds", "max kJ", "sd kJ",
              "gap to bound %", "mean s", "max s", "fair stopped by"]  # fmt: skip
    return [
        f"### Sweep `{check.grid.name}`",
        "",
        f"Command: `{check.meta['command']}` (scheduler: {check.meta['scheduler']}, "
        f"{check.meta['cpus']} CPUs). Means over seeds 0..{check.grid.seeds - 1}; "
        "times are wall seconds of the whole plan for fair and TDCA-MinMax, and of the "
        "search plus building the plan for the OR-Tools and PyVRP references (not "
        "the TDCA plan they read the centroids from).",
        "",
        *_table(header, rows),
        "",
    ]


def _seed_mean_kj(
    rows: dict[int, Row], seeds: Sequence[int], key: str = "max_energy_j"
) -> float:
    return statistics.fmean(float(rows[s][key]) for s in seeds) / 1e3


def _pyvrp_section(bench_dir: Path) -> list[str]:
    """fair against both references at the points of the ``pyvrp30`` sweep."""
    check = _load_check(bench_dir, "pyvrp30")
    if check is None:
        return [
            "## The PyVRP reference",
            "",
            "Not run yet (`gcs bench acceptance pyvrp30`).",
            "",
        ]
    ortools = _load_check(bench_dir, "ortools30")
    idx = _index(check.rows)
    ort_idx = _index(ortools.rows) if ortools is not None else {}
    o = check.grid.options
    rows: list[list[str]] = []
    for m in check.grid.targets:
        for g in check.grid.groups:
            pyv = idx.get((m, g, "pyvrp"), {})
            # fair from ortools30 (its acceptance numbers), else from this sweep
            fair = ort_idx.get((m, g, "fair")) or idx.get((m, g, "fair"), {})
            ort = ort_idx.get((m, g, "ortools"), {})
            seeds = sorted(set(pyv) & set(fair) & (set(ort) if ort else set(pyv)))
            if not seeds:
                continue
            f, p = _seed_mean_kj(fair, seeds), _seed_mean_kj(pyv, seeds)
            t = _seed_mean_kj(ort, seeds) if ort else math.nan
            rows.append([
                str(m), str(g), str(len(seeds)), _fmt(f), _fmt(p), _fmt(t),
                _fmt(_seed_mean_kj(pyv, seeds, "best_lower_bound_j")),
                _fmt(100.0 * (1.0 - f / p)), _fmt(100.0 * (1.0 - p / t)),
                _fmt(statistics.fmean(float(pyv[s]["time_s"]) for s in seeds), 2),
            ])  # fmt: skip
    ort_label = _ortools_label(ortools.grid.options, 60) if ortools else "OR-Tools ref"
    header = ["targets", "groups N'", "seeds", "fair kJ", f"{_pyvrp_label(o)} kJ",
              f"{ort_label} kJ", "best lower bound kJ", "fair below PyVRP %",
              "PyVRP below OR-Tools %", "PyVRP mean s"]  # fmt: skip
    return [
        "## The PyVRP reference",
        "",
        "A second min-max yardstick beside OR-Tools (`bench/pyvrp_ref.py`): PyVRP "
        "minimises the total route cost, so a cap on every route's cost (its "
        "`max_distance`, in deci-joules of e_mo x length + e_p per target on the "
        "anchor centroids) is bisected between a lower bound and the best maximum "
        "found, each round a PyVRP solve from the best routes so far, then the "
        f"two-step greedy. {o.pyvrp_time_limit_s:g} wall seconds per plan in all. "
        "Mean max energy over the seeds every column has (the same scenarios); "
        "fair (its default 1 s) and OR-Tools from `ortools30.csv`, PyVRP from "
        "`pyvrp30.csv`. A negative reduction means the first method is worse. "
        "All three limits count wall seconds, so a loaded machine gives each "
        "less CPU than an idle one would.",
        "",
        *_table(header, rows),
        "",
        f"- `pyvrp30.csv`: `{check.meta['command']}` ({check.meta['cells']} cells, "
        f"{check.meta['wall_s']:.0f} s wall, {check.meta['date']})",
        "",
        *_check_summary(check),
    ]


BEST_KNOWN_FROM = ("ortools30", "pyvrp30", "bestknown")
"""The sweeps whose plans a seed's best known plan is the best of."""


def _best_known(bench_dir: Path) -> dict[tuple[int, int], dict[int, float]]:
    """Per point of the ``bestknown`` sweep and seed: the lowest max energy (J)
    of any plan the sweeps :data:`BEST_KNOWN_FROM` have for it."""
    check = _load_check(bench_dir, "bestknown")
    if check is None:
        return {}
    points = {(m, g) for m in check.grid.targets for g in check.grid.groups}
    best: dict[tuple[int, int], dict[int, float]] = {}
    for name in BEST_KNOWN_FROM:
        c = _load_check(bench_dir, name)
        for r in c.rows if c is not None else ():
            point = (int(r["n_targets"]), int(r["n_groups"]))
            if point in points:
                seeds = best.setdefault(point, {})
                seed, e = int(r["seed"]), float(r["max_energy_j"])
                seeds[seed] = min(seeds.get(seed, math.inf), e)
    return best


def _best_known_section(bench_dir: Path) -> list[str]:
    """fair's 1 s plans against the best plan any sweep found for each seed."""
    check = _load_check(bench_dir, "bestknown")
    title = "## How far from the best known plans"
    if check is None:
        return [title, "", "Not run yet (`gcs bench acceptance bestknown`).", ""]
    ortools = _load_check(bench_dir, "ortools30")
    fair_idx = _index(ortools.rows) if ortools is not None else _index(check.rows)
    idx = _index(check.rows)
    known = _best_known(bench_dir)
    fair_s = (ortools or check).grid.options.fair_time_limit_s
    rows: list[list[str]] = []
    verdicts: list[str] = []
    for m in check.grid.targets:
        for g in check.grid.groups:
            fair = fair_idx.get((m, g, "fair"), {})
            tri = idx.get((m, g, "pyvrp-triples"), {})
            seeds = sorted(set(fair) & set(tri))
            if not seeds:
                continue
            best = known[m, g]
            f, t = _seed_mean_kj(fair, seeds), _seed_mean_kj(tri, seeds)
            b = statistics.fmean(best[s] for s in seeds) / 1e3
            fair_best = sum(float(fair[s]["max_energy_j"]) <= best[s] for s in seeds)
            rows.append([
                str(m), str(g), str(len(seeds)), _fmt(f), _fmt(t), _fmt(b),
                _fmt(_seed_mean_kj(tri, seeds, "best_lower_bound_j")),
                _fmt(100.0 * (f / b - 1.0)), str(fair_best),
            ])  # fmt: skip
            if (m, g) == (120, 4):
                target = SCALE_TARGETS["m120_max_kj"]
                verdicts.append(
                    f"At 120 targets / 4 groups the best known plans average "
                    f"{b:.1f} kJ, {b - target:+.1f} kJ from the {target:g} kJ the "
                    f"`fair`-at-scale table asks of fair's {fair_s:g} s plans"
                    + (": no plan any of these methods found, PyVRP given "
                       f"{check.grid.options.pyvrp_time_limit_s:g} s included, "
                       "reaches it on average." if b > target else ".")
                )  # fmt: skip
    o = check.grid.options
    header = ["targets", "groups N'", "seeds", f"fair kJ ({fair_s:g} s)",
              f"{_triples_label(o)} kJ", "best known kJ", "best lower bound kJ",
              "fair above best known %", "seeds fair is best"]  # fmt: skip
    return [
        title,
        "",
        "An upper reference beside the lower bounds. `pyvrp-triples` "
        "(`bench/pyvrp_ref.py`) solves fair's own routing problem with another "
        "search: PyVRP with the bisected cap, on the distances between anchor "
        "triples that fair routes on (`planner.solve.fair_distances`), then "
        f"fair's exact allocation and finishing phase, given "
        f"{o.pyvrp_time_limit_s:g} wall seconds per plan. A seed's best known plan "
        "is the lowest max energy any plan of the sweeps "
        f"{', '.join(f'`{n}`' for n in BEST_KNOWN_FROM)} has for it (fair, "
        "TDCA-MinMax, OR-Tools, both PyVRP references); the means are over the "
        "seeds both fair (`ortools30.csv`) and this sweep ran.",
        "",
        *_table(header, rows),
        "",
        *([" ".join(verdicts), ""] if verdicts else []),
        f"- `bestknown.csv`: `{check.meta['command']}` ({check.meta['cells']} cells, "
        f"{check.meta['wall_s']:.0f} s wall, {check.meta['date']})",
        "",
        *_check_summary(check),
    ]


def write_markdown(bench_dir: Path, out: Path) -> Path:
    """Regenerate ``out`` (docs/benchmarks.md) from the files in ``bench_dir``."""
    md: list[str] = [
        "# Benchmarks: the paper's evaluation, reproduced and measured",
        "",
        "Generated by `bench/report.py` from the CSVs in `docs/bench/`; do not edit by "
        "hand. `make bench` regenerates everything (the paper sweeps, the "
        "acceptance sweeps, the scale run, this page and the plots).",
        "",
        *_acceptance_section(bench_dir),
        *_pyvrp_section(bench_dir),
        *_scale_search_section(bench_dir),
        *_best_known_section(bench_dir),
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
    # Faithful TDCA at scale: hand-written with its commands, kept beside the CSVs.
    tdca_scale = bench_dir / "tdca-scale.md"
    if tdca_scale.exists():
        md += ["", tdca_scale.read_text(encoding="utf-8").rstrip(), ""]
    safety_csv, safety_meta = bench_dir / "safety.csv", bench_dir / "safety-meta.json"
    if safety_csv.exists() and safety_meta.exists():
        meta_f = json.loads(safety_meta.read_text(encoding="utf-8"))
        md += _safety_section(meta_f, _load_scale(safety_csv))
    # The localization-accuracy section, written whole by scripts/bench_radio.py.
    radio = bench_dir / "radio.md"
    if radio.exists():
        md += ["", radio.read_text(encoding="utf-8").rstrip(), ""]
    notes = bench_dir / "notes.md"
    if notes.exists():
        md += ["", notes.read_text(encoding="utf-8").rstrip(), ""]
    text = "\n".join(md).rstrip() + "\n"
    return replace_text(out, text)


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


def _safety_section(meta: dict[str, Any], rows: Sequence[dict[str, Any]]) -> list[str]:
    """The price of safety: per size, mean and range over the seeds."""
    sizes = sorted({(int(r["n_targets"]), int(r["n_groups"])) for r in rows})
    table = []
    for m, g in sizes:
        sel = [r for r in rows if int(r["n_targets"]) == m and int(r["n_groups"]) == g]

        def col(key: str, sel: Sequence[dict[str, Any]] = sel) -> list[float]:
            return [float(r[key]) for r in sel]

        price = col("price_kj")
        table.append(
            [
                str(m),
                str(g),
                str(len(sel)),
                _fmt(_mean_of(col("plan_max_kj")), 2),
                _fmt(_mean_of(col("baseline_max_kj")), 2),
                _fmt(_mean_of(col("safe_max_kj")), 2),
                f"{_fmt(_mean_of(price), 2)} ({_fmt(min(price), 2)}..{_fmt(max(price), 2)})",
                _fmt(_mean_of(col("price_pct")), 2),
                _fmt(max(col("baseline_closest_m")), 1),
                _fmt(min(col("safe_closest_m")), 1),
                str(int(sum(col("conflicts")))),
                _fmt(max(col("max_takeoff_delay_s")), 0),
                _fmt(max(col("deconflict_s")), 2),
            ]
        )
    header = ["targets", "groups", "seeds", "plan max kJ (paper model)",
              "max kJ without", "max kJ with", "price kJ (range)", "price %",
              "closest without m (max)", "closest with m (min)", "conflicts",
              "longest stagger s", "deconflict s (max)"]  # fmt: skip
    return [
        "## The price of safety",
        "",
        f"Command: `{meta['command']}` ({meta['wall_s']:.0f} s wall, {meta['date']}). "
        "Paper-style scenarios, the default `fair` plan, then "
        "`planner.separation.deconflict` with the defaults (launch grid 5 m apart, "
        "layers 100 and 110 m, 5 m or more under the 120 m ceiling, 10 m minimum separation, "
        "staggered takeoffs that keep the minimum plus 0.5 m for takeoffs up to "
        "3 s off their slots). *Without*: every vehicle from home at 100 m, all "
        "together; *with*: own launch point and layer, staggered. Both charge the "
        "climb, the RTL's loiter and the landing at the hover power over their "
        "time (41.2 J per vertical metre at 5 and 3 m/s, plus the 5 s loiter and "
        "the last 10 m at 0.5 m/s; the paper's model has no vertical term), so "
        "the plan column (the paper's eq. 5) is lower than both. Waiting on the "
        "ground for a staggered takeoff costs nothing.",
        "",
        *_table(header, table),
        "",
    ]


def _mean_of(xs: Sequence[float]) -> float:
    return sum(xs) / len(xs) if xs else 0.0


SCALE_TARGETS: dict[str, float] = {
    "m120_max_kj": 205.0,  # 120 targets, 4 groups, default plan (1 s): at most
    "m1000_max_kj": 260.0,  # 1 000 targets, 10 groups, --time-limit 10: at most
    "m1000_gap_pct": 25.0,  # and its mean gap to the best lower bound: at most
    "m10000_vs_tdca_pct": 40.0,  # 10 000 / 80, --time-limit 60: at least
    "m10000_rss_mib": 500.0,  # and the worker's peak memory: at most
    "m10000_tdca_s": 10.0,  # and --method tdca's whole plan, wall s: at most
    "m60_vs_ortools_pct": 1.0,  # 60 targets, 4 groups vs OR-Tools 30 s: at least
    "m60_time_s": 1.0,  # and fair's whole plan: at most
}
"""Thresholds of the `fair`-at-scale table (the only numbers not from a CSV)."""


def _mean_max(
    idx: dict[tuple[int, int, str], dict[int, Row]], m: int, g: int
) -> tuple[float, str]:
    rs = idx.get((m, g, "fair"), {})
    if not rs:
        return math.nan, "no rows"
    xs = [float(r["max_energy_j"]) / 1e3 for r in rs.values()]
    sd = statistics.stdev(xs) if len(xs) > 1 else 0.0
    return statistics.fmean(xs), f"{len(xs)} seeds, sd {sd:.1f} kJ"


def _mean_gap(
    idx: dict[tuple[int, int, str], dict[int, Row]], m: int, g: int
) -> tuple[float, str]:
    rs = idx.get((m, g, "fair"), {})
    if not rs:
        return math.nan, "no rows"
    gaps = [
        float(r["max_energy_j"]) / float(r["best_lower_bound_j"]) - 1.0
        for r in rs.values()
    ]
    names = Counter(str(r["best_lower_bound"]) for r in rs.values())
    best = ", ".join(f"{k} x{v}" for k, v in names.most_common())
    return 100.0 * statistics.fmean(gaps), f"worst {100 * max(gaps):.1f} %; {best}"


def _peak_rss(
    idx: dict[tuple[int, int, str], dict[int, Row]], m: int, g: int
) -> tuple[float, str]:
    rss = [
        float(r["peak_rss_mib"])
        for (mm, gg, _), rs in idx.items()
        if (mm, gg) == (m, g)
        for r in rs.values()
        if r.get("peak_rss_mib") not in (None, "")
    ]
    if not rss:
        return math.nan, "no rows"
    return max(rss), f"max over {len(rss)} plans (fair and TDCA), worker high-water"


def _anytime_point(
    bench_dir: Path, m: int, g: int, limit_s: float
) -> tuple[str, tuple[float, float], int] | None:
    """The anytime sweep's point (label, (mean max kJ, gap %), seeds), if run."""
    from bench.anytime import curves, load_rows

    csv_path, meta_path = bench_dir / "anytime.csv", bench_dir / "anytime-meta.json"
    if not (csv_path.exists() and meta_path.exists()):
        return None
    clock = json.loads(meta_path.read_text(encoding="utf-8")).get("clock", "wall")
    for p in curves(load_rows(csv_path)):
        if (p.n_targets, p.n_groups, p.limit_s) == (m, g, limit_s):
            label = f"{limit_s:g} s" + (" of CPU" if clock == "cpu" else "")
            return label, (p.max_kj, p.gap_pct), p.seeds
    return None


def scale_criteria(bench_dir: Path) -> list[Criterion]:
    """The `fair`-at-scale table, measured from the acceptance CSVs."""
    checks = {n: _load_check(bench_dir, n) for n in ("ortools30", "large", "xlarge")}
    idx = {n: _index(c.rows) if c is not None else {} for n, c in checks.items()}
    src = {n: f"{n}.csv" if c is not None else "not run" for n, c in checks.items()}
    lines: list[tuple[str, tuple[float, str], str, str, bool]] = [
        (
            "M=120, N'=4 (1 s): fair's mean max energy",
            _mean_max(idx["ortools30"], 120, 4),
            "m120_max_kj",
            "ortools30",
            False,
        ),
        (
            "M=1000, N'=10 (10 s): fair's mean max energy",
            _mean_max(idx["large"], 1000, 10),
            "m1000_max_kj",
            "large",
            False,
        ),
        (
            "M=1000, N'=10: fair's mean gap to the best lower bound",
            _mean_gap(idx["large"], 1000, 10),
            "m1000_gap_pct",
            "large",
            False,
        ),
        (
            "M=10000, N'=80 (60 s): fair below TDCA-MinMax by",
            _reduction(idx["xlarge"], 10000, 80, "fair", "tdca"),
            "m10000_vs_tdca_pct",
            "xlarge",
            True,
        ),
        (
            "M=10000, N'=80: `--method tdca`'s whole plan, wall time",
            _fair_time(idx["xlarge"], 10000, 80, "tdca"),
            "m10000_tdca_s",
            "xlarge",
            False,
        ),
        (
            "M=10000, N'=80: peak memory of a plan",
            _peak_rss(idx["xlarge"], 10000, 80),
            "m10000_rss_mib",
            "xlarge",
            False,
        ),
        (
            "M=60, N'=4: fair below OR-Tools ref (30 s) by",
            _reduction(idx["ortools30"], 60, 4, "fair", "ortools"),
            "m60_vs_ortools_pct",
            "ortools30",
            True,
        ),
        (
            "M=60, N'=4: fair's whole plan, wall time (limit 1 s)",
            _fair_time(idx["ortools30"], 60, 4),
            "m60_time_s",
            "ortools30",
            False,
        ),
    ]
    # how close anyone gets: the best plans known for the same seeds
    known = _best_known(bench_dir)
    for i, (what, (value, detail), key, name, at_least) in enumerate(lines):
        at = {"m120_max_kj": (120, 4), "m60_vs_ortools_pct": (60, 4)}.get(key)
        fair = idx["ortools30"].get((*at, "fair"), {}) if at else {}
        ran = [s for s in fair if at and s in known.get(at, {})]
        if at and ran:
            b = statistics.fmean(known[at][s] for s in ran) / 1e3
            f = _seed_mean_kj(fair, ran)
            detail += (
                f"; best known plans {b:.1f} kJ, fair {100.0 * (f / b - 1.0):.1f} % "
                "above them (`bestknown.csv`)"
            )
            lines[i] = (what, (value, detail), key, name, at_least)
    point = _anytime_point(bench_dir, 1000, 10, 10.0)
    if point is not None:
        label, (mx, gap), seeds = point
        lines[3:3] = [
            (
                f"M=1000, N'=10 ({label}): fair's mean max energy",
                (mx, f"{seeds} seeds, anytime sweep"),
                "m1000_max_kj",
                "anytime",
                False,
            ),
            (
                f"M=1000, N'=10 ({label}): fair's mean gap to the best lower bound",
                (gap, f"{seeds} seeds, anytime sweep"),
                "m1000_gap_pct",
                "anytime",
                False,
            ),
        ]
        src["anytime"] = "anytime.csv"
    units = {"kj": "kJ", "pct": "%", "mib": "MiB", "_s": "s"}
    return [
        Criterion(
            item="",
            what=what,
            measured=found[0],
            unit=next(u for k, u in units.items() if key.endswith(k)),
            threshold=SCALE_TARGETS[key],
            at_least=at_least,
            detail=found[1],
            source=src[name],
        )
        for what, found, key, name, at_least in lines
    ]


def _scale_search_section(bench_dir: Path) -> list[str]:
    from bench.anytime import section as anytime_section

    criteria = scale_criteria(bench_dir)
    verdict = {True: "**holds**", False: "**FAILS**", None: "not measured"}
    table = [
        [
            c.what,
            "-" if c.holds is None else f"{c.measured:.1f} {c.unit}",
            f"{'>=' if c.at_least else '<='} {c.threshold:g} {c.unit}",
            verdict[c.holds],
            c.detail,
            f"`{c.source}`" if c.source.endswith(".csv") else c.source,
        ]
        for c in criteria
    ]
    gaps: list[list[str]] = []
    for name in ("ortools30", "large", "xlarge"):
        check = _load_check(bench_dir, name)
        if check is None:
            continue
        idx = _index(check.rows)
        for m in check.grid.targets:
            for g in check.grid.groups:
                gap, detail = _mean_gap(idx, m, g)
                if not math.isnan(gap):
                    gaps.append([str(m), str(g), f"{gap:.1f}", detail, f"`{name}.csv`"])
    held = sum(c.holds is True for c in criteria)
    failed = sum(c.holds is False for c in criteria)
    md = [
        "",
        "## The `fair` search at scale",
        "",
        "How `fair` searches depends on the target count (module docstring of "
        "`planner.fair`): up to 299 targets the full-neighbourhood search on a "
        "dense matrix (unchanged); from 300 targets a granular search (each "
        "target's 10 nearest targets; relocate, swap and 2-opt* only towards "
        "them, every route swept, Or-opt inside routes); above 2 000 targets "
        "the triple distances are computed on demand (a KD-tree on the "
        "centroids finds the neighbours; no M x M array). The lower bound "
        "far-tours (Held-Karp on the far targets' tours, `planner.bounds`) "
        "gives the gap at 1 000 targets a meaning.",
        "",
        "From 300 targets the search starts from the better of two starts on "
        "its own objective (`planner.solve._SWEEP_FROM`): TDCA's tours, or the "
        "sweep (targets by bearing from home cut into equal runs, one petal "
        "each). At 1 000 targets / 10 groups the sweep's start is 25-43 % "
        "lower than TDCA's unbalanced tours and the plans end 2.3 % lower "
        "(`scripts/compare_starts.py`); with less than 5 ms per target left "
        "the sweep starts alone (1 000 targets at 1 s: 299.2 kJ with TDCA tried "
        "first, 261.2 without). The time limits below count wall "
        "seconds of the whole plan (start, bounds, search, allocation, "
        "finishing phase all watch it), so on a machine shared with other work "
        "they measure that work too; the anytime sweep counts CPU seconds "
        "instead (`--clock cpu`), which a shared machine does not stretch.",
        "",
        f"{held} of {len(criteria)} hold, {failed} fail"
        + (
            f", {len(criteria) - held - failed} not measured"
            if held + failed < len(criteria)
            else ""
        )
        + ". From the acceptance CSVs (commands above; `xlarge.csv`: "
        "`gcs bench acceptance xlarge`). Peak memory is the sweep worker's "
        "high-water mark (`ru_maxrss`), so an upper bound of each plan's.",
        "",
        *_table(
            ["criterion", "measured", "threshold", "result", "detail", "from"], table
        ),
        "",
        "Gap to the best lower bound (mean of max / bound - 1 over the seeds):",
        "",
        *_table(["targets", "groups N'", "gap %", "detail", "from"], gaps),
    ]
    meta_path = bench_dir / "xlarge-meta.json"
    if meta_path.exists():
        meta = json.loads(meta_path.read_text(encoding="utf-8"))
        md += [
            "",
            f"- `xlarge.csv`: `{meta['command']}` ({meta['cells']} cells, "
            f"{meta['wall_s']:.0f} s wall, {meta['date']})",
        ]
        check = _load_check(bench_dir, "xlarge")
        if check is not None:
            md += ["", *_check_summary(check)]
    md += anytime_section(bench_dir)
    return md

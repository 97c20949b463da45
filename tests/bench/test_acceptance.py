"""Issue 7's acceptance sweeps and table: exact OR-Tools limits, CSVs, resume, verdicts."""

from __future__ import annotations

import json
import math
import shlex
from pathlib import Path
from typing import Any

import pytest

import bench.sweep
from bench.acceptance import CHECKS, CSV_FIELDS, CheckGrid, grid_from_meta
from bench.cells import Cell, CellOptions, Row
from bench.cli import _CHECKS, build_parser
from bench.paper import write_rows
from bench.report import ISSUE7, acceptance, load_paper_rows, write_markdown
from gcs.cli import main

ROOT = Path(__file__).resolve().parents[2]


def test_a_fixed_ortools_limit_is_exact_and_marked_in_the_key() -> None:
    scaled = CellOptions(ortools_time_limit_s=30.0)
    fixed = CellOptions(ortools_time_limit_s=30.0, ortools_scaled=False)
    assert [scaled.ortools_limit_for(m) for m in (60, 120)] == [30.0, 60.0]
    assert [fixed.ortools_limit_for(m) for m in (6, 60, 120, 1000)] == [30.0] * 4
    cell = Cell(n_targets=60, n_groups=4, seed=0, method="ortools")
    # the paper sweep's keys (and so its journals) are unchanged
    assert cell.key == "m=60|g=4|s=0|ortools|ort=2|fair=1"
    other = Cell(n_targets=60, n_groups=4, seed=0, method="ortools", options=fixed)
    assert other.key.endswith("|ort-fixed")
    with pytest.raises(ValueError, match="> 0"):
        CellOptions(fair_time_limit_s=0.0)


def test_presets_are_issue_7s_grids_and_the_cli_lists_them() -> None:
    o30, large = CHECKS["ortools30"], CHECKS["large"]
    assert (o30.targets, o30.groups, o30.seeds) == ((60, 120), (4,), 10)
    assert set(o30.methods) == {"fair", "tdca", "ortools"}
    assert o30.options.ortools_limit_for(120) == 30.0
    assert o30.options.fair_time_limit_s == 1.0
    assert (large.targets, large.groups, set(large.methods)) == (
        (1000,),
        (10,),
        {"fair", "tdca"},
    )
    # 10 s for the whole plan: planner.stop.time_limit_stop stops 5 % early
    assert large.options.fair_time_limit_s == 10.0
    # OR-Tools cells (the long ones) are handed out first
    assert {c.method for c in o30.cells()[:20]} == {"ortools"}
    assert grid_from_meta(json.loads(json.dumps(o30.meta()))) == o30
    # the --help text of `gcs bench acceptance` shows each sweep's grid
    assert set(_CHECKS) == set(CHECKS)
    for name, flags in _CHECKS.items():
        args = build_parser().parse_args(["acceptance", name, *shlex.split(flags)])
        grid = CHECKS[name]
        assert args.targets == grid.targets
        assert args.groups == grid.groups
        assert args.seeds == grid.seeds
        assert tuple(args.methods.split(",")) == grid.methods
        assert args.fair_time_limit == grid.options.fair_time_limit_s
        if "ortools" in grid.methods:
            assert args.ortools_time_limit == grid.options.ortools_time_limit_s
    make = (ROOT / "Makefile").read_text(encoding="utf-8")
    for name in CHECKS:
        assert f"gcs bench acceptance {name} --fresh" in make


class _Recomputed(AssertionError):
    pass


def _no_recompute(cells: Any) -> list[Row]:
    raise _Recomputed(f"recomputed {cells}")


def test_acceptance_sweeps_end_to_end_and_resume(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    pytest.importorskip("ortools")
    docs = tmp_path / "docs"
    journal = tmp_path / "o.jsonl"
    args = ["bench", "acceptance", "ortools30", "--scheduler", "serial",
            "--no-progress", "--targets", "8", "--groups", "2", "--seeds", "1",
            "--methods", "fair,ortools", "--ortools-time-limit", "0.2",
            "--fair-time-limit", "0.2", "--journal", str(journal),
            "--docs", str(docs)]  # fmt: skip
    assert main(args) == 0
    rows = load_paper_rows(docs / "bench" / "ortools30.csv")
    assert [r["method"] for r in rows] == ["fair", "ortools"]
    ort = next(r for r in rows if r["method"] == "ortools")
    # a fixed 0.2 s (scaled with M it would be max(1, 0.2 * 8 / 60) = 1 s); the
    # key says which limit ran, not a wall time that load can stretch
    assert "|ort=0.2|" in str(ort["key"])
    assert str(ort["key"]).endswith("|ort-fixed")
    fair = next(r for r in rows if r["method"] == "fair")
    assert fair["stopped_by"] in ("converged", "iterations", "stop")
    assert isinstance(fair["search_rounds"], int)
    meta = json.loads((docs / "bench" / "ortools30-meta.json").read_text("utf-8"))
    assert meta["command"].startswith("gcs bench acceptance ortools30 --targets 8 ")
    assert "--ortools-time-limit 0.2" in meta["command"]
    csv_before = (docs / "bench" / "ortools30.csv").read_text(encoding="utf-8")

    # a rerun finds every cell in the journal and recomputes none
    monkeypatch.setattr(bench.sweep, "run_family", _no_recompute)
    assert main(args) == 0
    assert (docs / "bench" / "ortools30.csv").read_text("utf-8") == csv_before
    with pytest.raises(_Recomputed):
        main([*args, "--fresh"])
    monkeypatch.undo()

    assert main(["bench", "acceptance", "large", "--scheduler", "serial",
                 "--no-progress", "--targets", "10", "--groups", "2", "--seeds", "1",
                 "--fair-time-limit", "0.2", "--journal", str(tmp_path / "l.jsonl"),
                 "--docs", str(docs)]) == 0  # fmt: skip
    md = (docs / "benchmarks.md").read_text(encoding="utf-8")
    assert "## Acceptance" in md
    assert "OR-Tools ref (0.2 s)" in md
    assert "### Sweep `large`" in md
    measured = {c.what: c.measured for c in acceptance(docs / "bench")}
    # what ran is measured from the CSVs; fair vs TDCA at M=8 had no TDCA cells
    assert math.isnan(measured["M=8, N'=2: mean max energy, fair below TDCA-MinMax by"])
    ran = [
        "M=8, N'=2: mean max energy, fair below OR-Tools ref (0.2 s) by",
        "M=8, N'=2: fair's whole plan, wall time (limit 0.2 s)",
        "M=10, N'=2: mean max energy, fair below TDCA-MinMax by",
        "M=10, N'=2: fair's whole plan, wall time (limit 0.2 s)",
    ]
    assert all(math.isfinite(measured[what]) for what in ran)
    assert measured["M=10, N'=2: fair's whole plan, wall time (limit 0.2 s)"] > 0.0


def _row(m: int, g: int, seed: int, method: str, max_kj: float, t: float) -> Row:
    return {
        "n_targets": m, "n_groups": g, "seed": seed, "method": method,
        "max_energy_j": 1e3 * max_kj, "mean_energy_j": 900.0 * max_kj,
        "min_energy_j": 800.0 * max_kj, "best_lower_bound_j": 1e5,
        "best_lower_bound": "farthest-anchor", "vehicles_over_budget": 0,
        "exceeds_battery": False, "time_s": t, "search_rounds": 3,
        "stopped_by": "stop" if method == "fair" else None,
        "key": f"m={m}|g={g}|s={seed}|{method}",
    }  # fmt: skip


def _write_check(bench_dir: Path, grid: CheckGrid, rows: list[Row]) -> None:
    write_rows(bench_dir / f"{grid.name}.csv", rows, CSV_FIELDS)
    meta = {"command": f"gcs bench acceptance {grid.name} --test", "cells": len(rows),
            "wall_s": 1.0, "cpus": 2, "scheduler": "serial", "date": "today",
            **grid.meta()}  # fmt: skip
    (bench_dir / f"{grid.name}-meta.json").write_text(json.dumps(meta), "utf-8")


def test_acceptance_table_from_synthetic_csvs(tmp_path: Path) -> None:
    bench_dir = tmp_path / "bench"
    bench_dir.mkdir()
    empty = acceptance(bench_dir)
    assert len(empty) == 2 * 3 + 1 + 2
    assert all(c.holds is None for c in empty)

    o30 = CHECKS["ortools30"]
    rows = []
    for s in range(2):
        # M=60: fair 100 kJ vs TDCA 140 (28.6 % lower) vs OR-Tools 101 (1.0 %)
        rows += [_row(60, 4, s, "fair", 100.0, 0.9 + 0.05 * s),
                 _row(60, 4, s, "tdca", 140.0, 0.1),
                 _row(60, 4, s, "ortools", 101.0, 30.0),
                 # M=120: fair 100 vs 120 (16.7 %) vs 110 (9.1 %); 1.2 s: too slow
                 _row(120, 4, s, "fair", 100.0, 1.2),
                 _row(120, 4, s, "tdca", 120.0, 0.2),
                 _row(120, 4, s, "ortools", 110.0, 30.0)]  # fmt: skip
    rows.append(_row(60, 4, 5, "tdca", 1000.0, 0.1))  # no fair row: not paired
    rows.append(_row(60, 4, 12, "fair", 1.0, 0.1))  # beyond the grid's seeds
    _write_check(bench_dir, o30, rows)
    large = CHECKS["large"]
    _write_check(
        bench_dir,
        large,
        [_row(1000, 10, 0, "fair", 300.0, 9.5), _row(1000, 10, 0, "tdca", 500.0, 5.0)],
    )
    paper_rows = [_row(60, 4, s, "fair", 103.0 + 2 * s, 1.0) for s in range(2)]
    paper_rows.append(_row(60, 4, 2, "fair", 200.0, 1.0))  # beyond the paper's seeds
    write_rows(bench_dir / "paper.csv", paper_rows)
    paper_meta = {"command": "gcs bench paper --test", "cells": 3, "wall_s": 1.0,
                  "cpus": 2, "scheduler": "serial", "date": "today", "targets": [60],
                  "groups_at_targets": 4, "groups": [4], "targets_at_groups": 60,
                  "seeds": 2, "methods": ["fair"],
                  "options": {"ortools_time_limit_s": 2.0}}  # fmt: skip
    (bench_dir / "paper-meta.json").write_text(json.dumps(paper_meta), "utf-8")

    criteria = acceptance(bench_dir)
    got = {(c.item, c.what.split(":")[0], c.unit, c.threshold): c for c in criteria}
    a = ISSUE7

    def check(item: str, at: str, unit: str, key: str, value: float, ok: bool) -> None:
        c = got[(item, at, unit, a[key])]
        assert c.measured == pytest.approx(value, abs=1e-9), c
        assert c.holds is ok, c

    check("(a)", "M=60, N'=4", "%", "fair_vs_tdca_pct", 100 * (1 - 100 / 140), True)
    check("(a)", "M=60, N'=4", "%", "fair_vs_ortools_pct", 100 * (1 - 100 / 101), False)
    check("(a)", "M=60, N'=4", "s", "fair_time_s", 0.95, True)
    check("(a)", "M=120, N'=4", "%", "fair_vs_tdca_pct", 100 * (1 - 100 / 120), False)
    check("(a)", "M=120, N'=4", "%", "fair_vs_ortools_pct", 100 * (1 - 100 / 110), True)
    check("(a)", "M=120, N'=4", "s", "fair_time_s", 1.2, False)
    check("(b)", "M=60, N'=4", "%", "gap_pct", 4.0, True)  # 3 % and 5 %
    check("(c)", "M=1000, N'=10", "%", "large_vs_tdca_pct", 40.0, True)
    check("(c)", "M=1000, N'=10", "s", "large_time_s", 9.5, True)
    assert "OR-Tools ref (30 s)" in got[("(a)", "M=120, N'=4", "%", 2.0)].what

    out = write_markdown(bench_dir, tmp_path / "benchmarks.md")
    md = out.read_text(encoding="utf-8")
    table = md[md.index("## Acceptance") : md.index("### Sweep `ortools30`")]
    assert "6 of 9 criteria hold, 3 fail" in table
    assert table.count("**FAILS**") == 3
    assert table.count("**holds**") == 6
    assert "| 28.6 % | >= 25 % | **holds** |" in table
    assert "`gcs bench acceptance ortools30 --test`" in table
    assert "`gcs bench paper --test`" in table
    assert md.index("## Acceptance") < md.index("## 1. The paper")


def test_progress_is_a_bar_on_a_terminal_and_plain_lines_elsewhere() -> None:
    import io

    from bench.sweep import Progress

    log = io.StringIO()
    p = Progress(100, stream=log)
    for _ in range(100):
        p.step("cell")
    lines = log.getvalue().splitlines()
    assert "\r" not in log.getvalue()
    assert len(lines) == 20  # one per 5 %
    assert lines[-1].startswith("100/100 cells")

    class Tty(io.StringIO):
        def isatty(self) -> bool:
            return True

    tty = Tty()
    bar = Progress(3, stream=tty)
    for _ in range(3):
        bar.step()
    assert tty.getvalue().count("\r") == 3
    assert tty.getvalue().endswith("\n")


@pytest.mark.parametrize(
    ("flags", "says"),
    [
        (["--workers", "0"], "--workers: expected a number >= 1"),
        (["--fair-time-limit", "0"], "--fair-time-limit must be a number > 0 s"),
        (["--ortools-time-limit", "nan"], "--ortools-time-limit must be a number > 0"),
        (["--seeds", "0"], "--seeds must be >= 1"),
    ],
)
def test_bad_acceptance_flags_exit_2_and_write_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], flags: list[str], says: str
) -> None:
    docs = tmp_path / "docs"
    args = ["bench", "acceptance", "large", "--scheduler", "serial", "--no-progress",
            "--journal", str(tmp_path / "j.jsonl"), "--docs", str(docs), *flags]  # fmt: skip
    try:
        code = main(args)
    except SystemExit as exit_:  # argparse rejects the flag itself
        code = int(exit_.code or 0)
    assert code == 2
    assert says in capsys.readouterr().err
    assert not docs.exists()
    assert not (tmp_path / "j.jsonl").exists()

"""``gcs bench`` (and ``python -m bench``) in-process on tiny grids: CSV, plots and docs/benchmarks.md appear."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from bench.cells import Cell, run_cell
from bench.cli import main as bench_main
from gcs.cli import main
from planner.types import PlanParams


def test_bench_paper_writes_tables_plots_and_markdown(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    docs = tmp_path / "docs"
    code = main(
        [
            "bench", "paper", "--scheduler", "serial", "--no-progress",
            "--targets", "6,9", "--groups", "1-2", "--targets-at", "9", "--seeds", "2",
            "--methods", "tdca,tdca-rand,aco-rand",
            "--journal", str(tmp_path / "j.jsonl"), "--docs", str(docs),
        ]
    )  # fmt: skip
    assert code == 0
    md = (docs / "benchmarks.md").read_text(encoding="utf-8")
    assert "TDCA-MinMax" in md
    assert "ACO-Rand" in md
    assert "gap to the best lower bound" in md.lower()
    assert "gcs bench paper" in md
    for name in ("paper.csv", "paper-summary.csv", "fig10a-max-vs-targets.png",
                 "fig10b-max-vs-groups.png", "fig13-spread-vs-targets.png"):  # fmt: skip
        assert (docs / "bench" / name).stat().st_size > 0
    rows = (docs / "bench" / "paper.csv").read_text(encoding="utf-8").splitlines()
    # (6, 4), (9, 4), (9, 1), (9, 2) x 2 seeds x 3 methods, and a header
    assert len(rows) == 1 + 4 * 2 * 3


def test_bench_sweep_prints_csv_and_rejects_unknown_methods(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = ["bench", "sweep", "--scheduler", "serial", "--no-progress",
            "--targets", "5", "--groups", "1,2", "--seeds", "1", "--methods", "tdca",
            "--journal", str(tmp_path / "s.jsonl")]  # fmt: skip
    assert main(args) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith("n_targets,n_groups,seed,method")
    assert len(out) == 3
    assert main([*args[:-4], "--methods", "nope"]) == 2
    assert "gcs bench: error: unknown method(s) nope" in capsys.readouterr().err


def test_python_m_bench_is_the_same_command(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = ["sweep", "--scheduler", "serial", "--no-progress", "--targets", "5",
            "--groups", "1", "--seeds", "1", "--methods", "tdca",
            "--journal", str(tmp_path / "s.jsonl")]  # fmt: skip
    assert bench_main(args) == 0
    assert capsys.readouterr().out.startswith("n_targets,n_groups,seed,method")
    assert bench_main([*args[:-4], "--methods", "nope"]) == 2
    assert "python -m bench: error: unknown method(s) nope" in capsys.readouterr().err
    done = subprocess.run(
        [sys.executable, "-m", "bench", "acceptance", "--help"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == 0, done.stderr
    assert "ortools30" in done.stdout


def test_ortools_reference_gives_a_valid_plan() -> None:
    pytest.importorskip("ortools")
    row = run_cell(Cell(n_targets=12, n_groups=2, seed=0, method="ortools"))
    assert row["max_energy_j"] >= row["best_lower_bound_j"] - 1e-6
    from bench.ortools_ref import ortools_plan
    from planner.scenario_gen import paper_scenario

    p, _ = ortools_plan(
        paper_scenario(12, seed=0), PlanParams(n_uavs=6), seed=0, time_limit_s=1.0
    )
    order = sorted(i for t in p.tours for i in t.target_order)
    assert order == list(range(12))
    for r in p.routes:
        assert tuple(t for t, _ in r.visits) == p.tours[r.group].target_order

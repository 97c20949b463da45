"""The anytime sweep (fair's max energy against its time limit) and the scale table."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from bench.anytime import AnytimeGrid, curves, load_rows, section
from bench.cells import Row
from bench.report import SCALE_TARGETS, scale_criteria
from gcs.cli import main


def test_the_grid_has_one_fair_cell_per_size_limit_and_seed() -> None:
    grid = AnytimeGrid(sizes=((10, 2), (20, 3)), limits_s=(0.5, 2.0), seeds=3)
    cells = grid.cells()
    assert len(cells) == 2 * 2 * 3
    assert {c.method for c in cells} == {"fair"}
    assert len({c.key for c in cells}) == len(cells)
    # the longest limits first
    assert [c.options.fair_time_limit_s for c in cells[:6]] == [2.0] * 6
    with pytest.raises(ValueError, match="> 0"):
        AnytimeGrid(limits_s=(0.0,))
    with pytest.raises(ValueError, match="empty"):
        AnytimeGrid(seeds=0)


def _row(m: int, seed: int, limit: float, max_kj: float, lb_kj: float) -> Row:
    return {
        "n_targets": m, "n_groups": 2, "seed": seed, "fair_time_limit_s": limit,
        "max_energy_j": max_kj * 1e3, "best_lower_bound_j": lb_kj * 1e3,
        "best_lower_bound": "far-tours", "time_s": limit * 0.9,
        "search_rounds": 7, "stopped_by": "stop",
    }  # fmt: skip


def test_curves_are_means_over_seeds_with_the_gap_per_seed() -> None:
    rows = [
        _row(10, 0, 1.0, 110.0, 100.0),
        _row(10, 1, 1.0, 130.0, 100.0),
        _row(10, 0, 0.5, 150.0, 100.0),
    ]
    points = curves(rows)
    assert [p.limit_s for p in points] == [0.5, 1.0]
    one = points[1]
    assert one.seeds == 2
    assert one.max_kj == pytest.approx(120.0)
    assert one.gap_pct == pytest.approx(20.0)
    assert one.sd_kj == pytest.approx(math.sqrt(200.0))
    assert one.stopped == "stop x2"


def test_anytime_end_to_end_writes_the_csv_plot_and_section(tmp_path: Path) -> None:
    docs = tmp_path / "docs"
    args = ["bench", "anytime", "--scheduler", "serial", "--no-progress",
            "--sizes", "8:2", "--limits", "0.2,0.4", "--seeds", "1",
            "--journal", str(tmp_path / "a.jsonl"), "--docs", str(docs)]  # fmt: skip
    assert main(args) == 0
    rows = load_rows(docs / "bench" / "anytime.csv")
    assert [float(r["fair_time_limit_s"]) for r in rows] == [0.2, 0.4]
    assert (docs / "img" / "anytime.png").stat().st_size > 0
    meta = json.loads((docs / "bench" / "anytime-meta.json").read_text("utf-8"))
    assert meta["command"] == (
        "gcs bench anytime --sizes 8:2 --limits 0.2,0.4 --seeds 1 --scheduler serial"
    )
    md = (docs / "benchmarks.md").read_text(encoding="utf-8")
    assert "### Anytime curve" in md
    assert "![anytime curve](img/anytime.png)" in md
    assert (
        section(docs / "bench")[1]
        == "### Anytime curve: max energy against the time limit"
    )


def test_bad_sizes_or_limits_are_usage_errors(tmp_path: Path) -> None:
    base = ["bench", "anytime", "--scheduler", "serial", "--docs", str(tmp_path)]
    assert main([*base, "--sizes", "8"]) == 2
    assert main([*base, "--limits", "0"]) == 2


def test_the_scale_table_says_not_measured_without_csvs(tmp_path: Path) -> None:
    criteria = scale_criteria(tmp_path)
    assert len(criteria) == len(SCALE_TARGETS)
    assert all(c.holds is None for c in criteria)
    assert {c.source for c in criteria} == {"not run"}

"""``gcs bench safety``: the price of safety table, on a tiny grid."""

from __future__ import annotations

import csv
from pathlib import Path

from gcs.cli import main


def test_bench_safety_writes_csv_and_markdown(tmp_path: Path) -> None:
    docs = tmp_path / "docs"
    argv = ["bench", "safety", "--targets", "9", "--groups", "2", "--seeds", "2"]
    assert main([*argv, "--docs", str(docs)]) == 0
    with (docs / "bench" / "safety.csv").open(encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 2
    for r in rows:
        assert float(r["safe_closest_m"]) >= 10.0 - 1e-9
        assert float(r["baseline_closest_m"]) < 10.0
        assert int(r["conflicts"]) == 0
        assert float(r["safe_max_kj"]) >= float(r["plan_max_kj"])
    md = (docs / "benchmarks.md").read_text(encoding="utf-8")
    assert "## The price of safety" in md
    assert "gcs bench safety --targets 9 --groups 2 --seeds 2" in md

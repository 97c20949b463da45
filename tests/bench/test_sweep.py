"""The sweep runner: serial == Dask for the same seeds, and resume skips finished cells."""

from __future__ import annotations

from pathlib import Path

import pytest

from bench.cells import Cell, Row, family, run_cell, run_family
from bench.sweep import Journal, run_sweep, strip_times

METHODS = ("tdca", "tdca-rand", "aco", "aco-rand")


def _grid() -> list[Cell]:
    return [
        Cell(n_targets=m, n_groups=g, seed=s, method=method)
        for m, g in ((7, 2), (12, 3))
        for s in (0, 1)
        for method in METHODS
    ]


def test_serial_and_two_worker_local_cluster_agree(tmp_path: Path) -> None:
    cells = _grid()
    serial = run_sweep(
        cells, tmp_path / "serial.jsonl", scheduler="serial", progress=False
    )
    dask = run_sweep(
        cells, tmp_path / "dask.jsonl", scheduler=None, n_workers=2, progress=False
    )
    assert [r["key"] for r in dask] == [c.key for c in cells]
    assert strip_times(serial) == strip_times(dask)
    # and the journal holds the same rows
    assert strip_times(
        Journal(tmp_path / "dask.jsonl").rows[c.key] for c in cells
    ) == strip_times(dask)


calls: list[str] = []


def _counting(cell: Cell) -> Row:
    calls.append(cell.key)
    return run_cell(cell)


def test_resumed_sweep_does_not_recompute_finished_cells(tmp_path: Path) -> None:
    cells = _grid()
    journal = tmp_path / "j.jsonl"
    calls.clear()
    first = run_sweep(
        cells[:5], journal, scheduler="serial", progress=False, fn=_counting
    )
    assert len(calls) == 5
    # an interrupted run leaves half a line behind
    with journal.open("a", encoding="utf-8") as f:
        f.write('{"key": "m=12')
    calls.clear()
    rows = run_sweep(cells, journal, scheduler="serial", progress=False, fn=_counting)
    assert calls == [c.key for c in cells[5:]]
    assert rows[:5] == first
    calls.clear()
    again = run_sweep(cells, journal, scheduler="serial", progress=False, fn=_counting)
    assert calls == []
    assert again == rows
    calls.clear()
    run_sweep(
        cells[:2], journal, scheduler="serial", progress=False, fresh=True, fn=_counting
    )
    assert len(calls) == 2


def test_cells_reject_unknown_methods_and_duplicate_keys(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="unknown method"):
        Cell(n_targets=5, n_groups=1, seed=0, method="nope")
    cell = Cell(n_targets=5, n_groups=1, seed=0, method="tdca")
    with pytest.raises(ValueError, match="unique"):
        run_sweep(
            [cell, cell], tmp_path / "j.jsonl", scheduler="serial", progress=False
        )


def test_a_family_routes_once_and_matches_planning_each_cell() -> None:
    cells = [
        Cell(n_targets=14, n_groups=2, seed=3, method=m)
        for m in ("aga-rand", "aga")  # the -Rand cell first: the MinMax one routes
    ]
    assert family(cells[0]) == family(cells[1])
    together = run_family(cells)
    alone = [run_cell(c) for c in cells]
    assert strip_times(together) == strip_times(alone)
    # the reusing cell is charged the routing time too
    assert together[0]["time_s"] >= together[1]["time_s"]
    with pytest.raises(ValueError, match="one family"):
        run_family([cells[0], Cell(n_targets=14, n_groups=2, seed=3, method="tdca")])

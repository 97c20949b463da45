"""Run a grid of cells serially or on Dask, journalling each result as it finishes.

- ``scheduler="serial"``: in this process, one cell after another.
- ``scheduler=None``: a Dask ``LocalCluster`` on 127.0.0.1 (``n_workers``
  processes, one thread each, no dashboard), closed when the sweep ends.
- ``scheduler="tcp://HOST:PORT"``: an existing Dask cluster; its workers must
  be able to import :mod:`planner` and :mod:`bench` (run them from this tree).

Every finished cell is appended to a JSONL journal (one row per line, flushed
and fsynced), so an interrupted sweep loses at most the cells in flight; a
rerun with the same journal skips every cell whose key is already there
(:attr:`bench.cells.Cell.key` includes the sweep's options). A truncated last
line, as left by a kill, is ignored.

Cells are pure functions of their key except for the ``time_s`` column and the
time-limited methods (:data:`bench.cells.NONDETERMINISTIC`), so a serial and a
Dask run of the same grid give identical rows apart from those.
"""

from __future__ import annotations

import functools
import json
import os
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any, TextIO

from bench.cells import Cell, Row, family, run_family

__all__ = ["Journal", "Progress", "run_sweep"]


class Journal:
    """Append-only JSONL file of result rows, keyed by ``row["key"]``."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.rows: dict[str, Row] = {}
        if path.exists():
            data = path.read_bytes()
            if data and not data.endswith(b"\n"):
                # an interrupted run left half a line: drop it before appending
                with path.open("r+b") as f:
                    f.truncate(data.rfind(b"\n") + 1)
            with path.open(encoding="utf-8") as f:
                for line in f:
                    try:
                        row = json.loads(line)
                    except json.JSONDecodeError:
                        continue  # a line cut short by an interrupted run
                    if isinstance(row, dict) and "key" in row:
                        self.rows[str(row["key"])] = row

    def __contains__(self, key: str) -> bool:
        return key in self.rows

    def append(self, row: Row) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        with self.path.open("a", encoding="utf-8") as f:
            f.write(json.dumps(row, sort_keys=True) + "\n")
            f.flush()
            os.fsync(f.fileno())
        self.rows[str(row["key"])] = row


class Progress:
    """A one-line text progress bar on a terminal (stderr by default); on
    anything else (a log file, CI) one plain line per 5 % done."""

    def __init__(
        self, total: int, *, stream: TextIO | None = None, label: str = "cells"
    ) -> None:
        self.total, self.done, self.label = total, 0, label
        self.stream = stream if stream is not None else sys.stderr
        self.started = time.monotonic()
        isatty = getattr(self.stream, "isatty", None)
        self.tty = bool(isatty()) if callable(isatty) else False
        self._printed = 0

    def step(self, note: str = "") -> None:
        self.done += 1
        width = 30
        filled = width * self.done // max(self.total, 1)
        elapsed = time.monotonic() - self.started
        eta = elapsed / self.done * (self.total - self.done) if self.done else 0.0
        if self.tty:
            self.stream.write(
                f"\r[{'#' * filled}{'.' * (width - filled)}] {self.done}/{self.total} "
                f"{self.label}  {elapsed:5.0f} s elapsed, ~{eta:4.0f} s left  "
                f"{note[:40]:40}"
            )
            if self.done >= self.total:
                self.stream.write("\n")
        else:
            step = max(1, self.total // 20)
            if self.done < self.total and self.done - self._printed < step:
                return
            self._printed = self.done
            self.stream.write(
                f"{self.done}/{self.total} {self.label}, {elapsed:.0f} s elapsed, "
                f"~{eta:.0f} s left\n"
            )
        self.stream.flush()


def _dask_rows(
    tasks: Sequence[Sequence[Cell]],
    scheduler: str | None,
    n_workers: int,
    fn: Callable[[Sequence[Cell]], list[Row]],
) -> Iterable[Row]:
    from distributed import Client, LocalCluster, as_completed

    cluster = None
    if scheduler is None:
        cluster = LocalCluster(  # type: ignore[no-untyped-call]
            n_workers=n_workers,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address=None,
            silence_logs=40,  # logging.ERROR
        )
        client = Client(cluster, timeout="60s")  # type: ignore[no-untyped-call]
    else:
        client = Client(scheduler, timeout="60s")  # type: ignore[no-untyped-call]
    try:
        futures = [client.submit(fn, task, pure=False) for task in tasks]
        for future in as_completed(futures):  # type: ignore[no-untyped-call]
            rows: list[Row] = future.result()
            yield from rows
    finally:
        client.close()  # type: ignore[no-untyped-call]
        if cluster is not None:
            cluster.close()


def _each(fn: Callable[[Cell], Row], cells: Sequence[Cell]) -> list[Row]:
    return [fn(c) for c in cells]


def run_sweep(
    cells: Sequence[Cell],
    journal_path: Path,
    *,
    scheduler: str | None = None,
    n_workers: int = 2,
    progress: bool = True,
    fresh: bool = False,
    fn: Callable[[Cell], Row] | None = None,
) -> list[Row]:
    """Run the cells not yet in the journal; return every cell's row, in cell order.

    Parameters
    ----------
    cells
        The grid; keys must be unique.
    journal_path
        JSONL journal: read to resume, appended to as cells finish.
    scheduler
        ``"serial"``, None (a local Dask cluster) or a ``tcp://HOST:PORT`` address.
    n_workers
        Worker processes of the local cluster.
    progress
        Draw a progress bar on stderr.
    fresh
        Delete the journal first (recompute everything).
    fn
        A per-cell function (tests substitute a counting one); by default
        cells that share routes run as one task (:func:`bench.cells.run_family`).
    """
    keys = [c.key for c in cells]
    if len(set(keys)) != len(keys):
        raise ValueError("sweep cells must have unique keys")
    if fresh and journal_path.exists():
        journal_path.unlink()
    journal = Journal(journal_path)
    todo = [c for c in cells if c.key not in journal]
    bar = Progress(len(todo)) if progress and todo else None
    task_fn: Callable[[Sequence[Cell]], list[Row]]
    if fn is None:
        groups: dict[tuple[object, ...], list[Cell]] = {}
        for c in todo:
            groups.setdefault(family(c), []).append(c)
        tasks: list[Sequence[Cell]] = list(groups.values())
        task_fn = run_family
    else:
        tasks = [[c] for c in todo]
        task_fn = functools.partial(_each, fn)
    if scheduler == "serial":
        rows: Iterable[Row] = (r for t in tasks for r in task_fn(t))
    else:
        rows = _dask_rows(tasks, scheduler, n_workers, task_fn) if tasks else ()
    for row in rows:
        journal.append(row)
        if bar is not None:
            bar.step(str(row.get("key", "")))
    return [journal.rows[k] for k in keys]


def strip_times(rows: Iterable[Row]) -> list[dict[str, Any]]:
    """Rows without their measured columns (``time_s``, ``peak_rss_mib``)."""
    return [
        {k: v for k, v in r.items() if k not in ("time_s", "peak_rss_mib")}
        for r in rows
    ]

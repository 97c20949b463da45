"""``python -m bench paper|acceptance|scale|safety|anytime|sweep|report``: the paper's evaluation, measured.

- ``paper``: the Sec. VII sweeps (Figs. 10, 11, 13, Table 3) on Dask, then
  ``docs/bench/paper*.csv``, the PNG plots and ``docs/benchmarks.md``.
- ``acceptance ortools30|large|xlarge|pyvrp30|bestknown``: the acceptance
  sweeps (``fair`` against OR-Tools given 30 s at 60 and 120 targets;
  ``fair`` at 1 000 and 10 000 targets), PyVRP given 30 s at the points of
  ``ortools30``, and PyVRP on ``fair``'s own distances given 120 s there
  (the best plans known), then ``docs/bench/<name>.csv`` + ``-meta.json`` and
  ``docs/benchmarks.md`` with its acceptance table.
- ``scale``: 500 .. 10 000 targets, time and peak memory per phase, then
  ``docs/bench/scale.*`` and ``docs/benchmarks.md``.
- ``report``: only regenerate ``docs/benchmarks.md`` from ``docs/bench/``.
- ``sweep``: any grid of targets x groups x seeds x methods, journalled to a
  JSONL file (resumable), rows printed as CSV.

``gcs bench ...`` is the same command (``gcs.commands.bench`` adds this
parser to the ``gcs`` command line). The work is imported only when a
subcommand runs, so this module loads only the standard library;
OR-Tools, PyVRP and Dask come from the optional ``bench`` extra. Exit codes as for
``gcs``: 0 success, 1 the run failed, 2 bad usage.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from collections.abc import Callable, Sequence
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from bench.files import replace_text

__all__ = ["BenchError", "BenchUsageError", "build_parser", "main", "register"]


class BenchError(Exception):
    """A bench run failed (exit 1); its message says what and what to do."""

    exit_code = 1


class BenchUsageError(BenchError):
    """Bad flags or arguments (exit 2)."""

    exit_code = 2


_DEFAULT_DOCS = Path("docs")
_DEFAULT_JOURNAL_DIR = Path("out") / "bench"


def _ints(text: str) -> tuple[int, ...]:
    """``"10,20,40"`` or ``"1-10"`` -> a tuple of ints."""
    out: list[int] = []
    try:
        for part in text.split(","):
            if "-" in part:
                lo, hi = part.split("-", 1)
                out.extend(range(int(lo), int(hi) + 1))
            elif part.strip():
                out.append(int(part))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected numbers like 10,20,40 or 1-10, got {text!r}"
        ) from None
    if not out or min(out) < 1:
        raise argparse.ArgumentTypeError(f"expected positive numbers, got {text!r}")
    return tuple(out)


# This module stays light (`gcs --help` registers its parser), so the sweeps
# are restated here as flags; they must equal bench.acceptance.CHECKS (a test
# checks it).
_CHECKS: dict[str, str] = {
    "ortools30": "--targets 60,120 --groups 4 --seeds 10 --methods fair,tdca,ortools "
    "--ortools-time-limit 30 --fair-time-limit 1",
    "large": "--targets 1000 --groups 10 --seeds 5 --methods fair,tdca "
    "--fair-time-limit 10",
    "xlarge": "--targets 10000 --groups 80 --seeds 2 --methods fair,tdca "
    "--fair-time-limit 60",
    "pyvrp30": "--targets 60,120 --groups 4 --seeds 10 --methods pyvrp "
    "--pyvrp-time-limit 30 --fair-time-limit 1",
    "bestknown": "--targets 60,120 --groups 4 --seeds 10 --methods pyvrp-triples "
    "--pyvrp-time-limit 120 --fair-time-limit 1",
}


def _common(p: argparse.ArgumentParser) -> None:
    _runner(p)
    p.add_argument("--seeds", type=int, default=10, help="seeds per point (default 10)")
    p.add_argument(
        "--methods",
        help="comma-separated methods (default: every planner method and ortools; "
        "the PyVRP references only when named)",
    )
    p.add_argument(
        "--ortools-time-limit",
        type=float,
        default=2.0,
        metavar="S",
        help="OR-Tools search seconds at 60 targets, scaled with M (default 2)",
    )
    p.add_argument(
        "--pyvrp-time-limit",
        type=float,
        default=2.0,
        metavar="S",
        help="PyVRP search seconds per plan, at every M (default 2)",
    )
    p.add_argument(
        "--fair-time-limit",
        type=float,
        default=1.0,
        metavar="S",
        help="fair's limit (default 1)",
    )


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected a whole number, got {text!r}"
        ) from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a number >= 1, got {text!r}")
    return value


def _runner(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--scheduler",
        metavar="ADDR",
        help="Dask scheduler tcp://HOST:PORT (default: a LocalCluster on 127.0.0.1; "
        "an existing cluster's workers must import planner and bench, e.g. "
        "PYTHONPATH=<this repository>); 'serial' runs in this process",
    )
    p.add_argument(
        "--workers",
        type=_positive_int,
        default=2,
        help="LocalCluster workers (default 2)",
    )
    p.add_argument(
        "--journal", type=Path, help="JSONL journal (default out/bench/<name>.jsonl)"
    )
    p.add_argument(
        "--fresh", action="store_true", help="ignore and replace the journal"
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


_Run = Callable[[argparse.Namespace], int]


def _reporting(run: _Run) -> _Run:
    """``run`` with a :class:`BenchError` printed as one line and its exit code.

    Used by both command lines, ``python -m bench`` and ``gcs bench`` (whose
    own error mapping knows nothing of bench); ``--debug`` shows the traceback.
    """

    def reported(args: argparse.Namespace) -> int:
        try:
            return run(args)
        except BenchError as err:
            if getattr(args, "debug", False):
                raise
            print(f"{args.bench_prog}: error: {err}", file=sys.stderr)
            return err.exit_code

    return reported


def build_parser(prog: str = "python -m bench") -> argparse.ArgumentParser:
    """The ``python -m bench`` command line."""
    parser = argparse.ArgumentParser(
        prog=prog,
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "--debug", action="store_true", help="show tracebacks on errors"
    )
    _add_commands(parser)
    return parser


def register(sub: Any) -> None:
    """Add ``bench`` and its subcommands to another command line's subparsers."""
    bench: argparse.ArgumentParser = sub.add_parser(
        "bench",
        help="reproduce the paper's evaluation; scale runs; sweeps on Dask",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    _add_commands(bench)


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``python -m bench ARGV``; returns the exit code."""
    args = build_parser().parse_args(argv)
    try:
        code: int = args.func(args)
    except KeyboardInterrupt:
        print(f"{args.bench_prog}: interrupted", file=sys.stderr)
        return 130
    return code


def _add_commands(bench: argparse.ArgumentParser) -> None:
    bench.set_defaults(bench_prog=bench.prog)
    what = bench.add_subparsers(dest="bench_command", metavar="WHAT")
    what.required = True

    paper = what.add_parser(
        "paper", help="Figs. 10, 11, 13 and Table 3 -> docs/benchmarks.md"
    )
    _common(paper)
    paper.add_argument(
        "--targets",
        type=_ints,
        default=None,
        help="targets sweep (default 10,20,40,60,80,100,120)",
    )
    paper.add_argument(
        "--groups",
        type=_ints,
        default=None,
        help="groups sweep (default 1,2,3,4,5,6,8,10)",
    )
    paper.add_argument(
        "--groups-at",
        type=int,
        default=4,
        metavar="N'",
        help="groups of the targets sweep (default 4)",
    )
    paper.add_argument(
        "--targets-at",
        type=int,
        default=60,
        metavar="M",
        help="targets of the groups sweep (default 60)",
    )
    paper.add_argument(
        "--docs", type=Path, default=_DEFAULT_DOCS, help="docs folder (default docs)"
    )
    paper.set_defaults(func=_reporting(run_paper))

    acc = what.add_parser(
        "acceptance",
        help="the acceptance sweeps (ortools30, large, xlarge) and the PyVRP "
        "references (pyvrp30, bestknown) -> docs/benchmarks.md",
        description="Run one of the acceptance sweeps on the paper sweeps'\n"
        "machinery (Dask or serial, resumable journal out/bench/NAME.jsonl), write\n"
        "docs/bench/NAME.csv and NAME-meta.json, and regenerate docs/benchmarks.md\n"
        "with its 'Acceptance' table.\n\n"
        "OR-Tools gets exactly --ortools-time-limit seconds per plan at every\n"
        "target count (the paper sweep scales its limit with M instead), PyVRP\n"
        "--pyvrp-time-limit. fair's times in the CSV are wall seconds of its\n"
        "whole plan.",
        epilog="Sweeps (every grid option below overrides the sweep's own):\n"
        + "\n".join(f"  {k:10} {v}" for k, v in _CHECKS.items()),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    acc.add_argument("check", choices=tuple(_CHECKS), help="which sweep")
    _runner(acc)
    acc.add_argument("--targets", type=_ints, help="targets (default: the sweep's)")
    acc.add_argument("--groups", type=_ints, help="groups N' (default: the sweep's)")
    acc.add_argument("--seeds", type=int, help="seeds per point (default: the sweep's)")
    acc.add_argument("--methods", help="comma-separated methods (default: the sweep's)")
    acc.add_argument(
        "--ortools-time-limit",
        type=float,
        metavar="S",
        help="OR-Tools search seconds per plan, at every M (default 30)",
    )
    acc.add_argument(
        "--pyvrp-time-limit",
        type=float,
        metavar="S",
        help="PyVRP search seconds per plan, at every M (default: the sweep's)",
    )
    acc.add_argument(
        "--fair-time-limit",
        type=float,
        metavar="S",
        help="fair's wall-time limit on its whole plan (default: the sweep's)",
    )
    acc.add_argument(
        "--docs", type=Path, default=_DEFAULT_DOCS, help="docs folder (default docs)"
    )
    acc.set_defaults(func=_reporting(run_acceptance))

    scale = what.add_parser(
        "scale", help="500 .. 10 000 targets: time and memory per phase"
    )
    scale.add_argument(
        "--sizes",
        default="500:10,1000:10,2000:20,5000:50,10000:80",
        help="TARGETS:GROUPS,... (default 500:10,1000:10,2000:20,5000:50,10000:80)",
    )
    scale.add_argument(
        "--workers",
        type=int,
        default=1,
        help="sizes run at a time, each in a fresh process (default 1)",
    )
    scale.add_argument(
        "--docs", type=Path, default=_DEFAULT_DOCS, help="docs folder (default docs)"
    )
    scale.set_defaults(func=_reporting(run_scale))

    safety = what.add_parser(
        "safety",
        help="the price of safety: max energy with and without deconfliction",
    )
    safety.add_argument(
        "--targets",
        default="60,120",
        help="target counts, comma-separated (default 60,120)",
    )
    safety.add_argument(
        "--groups", type=int, default=4, help="groups of three UAVs (default 4)"
    )
    safety.add_argument(
        "--seeds", type=int, default=10, help="seeds 0..N-1 per size (default 10)"
    )
    safety.add_argument(
        "--docs", type=Path, default=_DEFAULT_DOCS, help="docs folder (default docs)"
    )
    safety.set_defaults(func=_reporting(run_safety_command))

    anytime = what.add_parser(
        "anytime",
        help="fair's max energy against its time limit -> docs/benchmarks.md",
        description="Plan the paper-style scenarios with fair under each time\n"
        "limit (the whole plan), write docs/bench/anytime.csv, anytime-meta.json\n"
        "and docs/img/anytime.png, and regenerate docs/benchmarks.md.",
    )
    _runner(anytime)
    anytime.add_argument(
        "--sizes",
        default="120:4,1000:10",
        help="TARGETS:GROUPS,... (default 120:4,1000:10)",
    )
    anytime.add_argument(
        "--limits",
        default="0.5,1,2,5,10,30",
        help="fair's time limits, seconds (default 0.5,1,2,5,10,30)",
    )
    anytime.add_argument(
        "--seeds", type=_positive_int, default=5, help="seeds per point (default 5)"
    )
    anytime.add_argument(
        "--clock",
        choices=("wall", "cpu"),
        default="wall",
        help="what the limits count: wall seconds (as gcs plan) or the planning "
        "process's CPU seconds, comparable on a shared machine (default wall)",
    )
    anytime.add_argument(
        "--docs", type=Path, default=_DEFAULT_DOCS, help="docs folder (default docs)"
    )
    anytime.set_defaults(func=_reporting(run_anytime))

    report = what.add_parser(
        "report", help="only regenerate docs/benchmarks.md from docs/bench/*.csv"
    )
    report.add_argument(
        "--docs", type=Path, default=_DEFAULT_DOCS, help="docs folder (default docs)"
    )
    report.set_defaults(func=_reporting(run_report))

    sweep = what.add_parser(
        "sweep", help="any grid, journalled and resumable, CSV on stdout"
    )
    _common(sweep)
    sweep.add_argument(
        "--targets", type=_ints, required=True, help="e.g. 20,60 or 10-12"
    )
    sweep.add_argument("--groups", type=_ints, required=True, help="e.g. 4 or 1-10")
    sweep.add_argument("--name", default="sweep", help="journal name (default sweep)")
    sweep.set_defaults(func=_reporting(run_sweep_command))


def _check_time_limits(ortools_s: float, fair_s: float, pyvrp_s: float) -> None:
    for flag, value in (
        ("--ortools-time-limit", ortools_s),
        ("--fair-time-limit", fair_s),
        ("--pyvrp-time-limit", pyvrp_s),
    ):
        if not math.isfinite(value) or value <= 0:
            raise BenchUsageError(f"{flag} must be a number > 0 s, got {value:g}")


def _options(args: argparse.Namespace) -> Any:
    from bench.cells import CellOptions

    _check_time_limits(
        args.ortools_time_limit, args.fair_time_limit, args.pyvrp_time_limit
    )
    return CellOptions(
        ortools_time_limit_s=args.ortools_time_limit,
        fair_time_limit_s=args.fair_time_limit,
        pyvrp_time_limit_s=args.pyvrp_time_limit,
    )


def _methods(args: argparse.Namespace) -> tuple[str, ...]:
    from bench.cells import known_methods

    if not args.methods:
        return ()
    methods = tuple(m.strip() for m in args.methods.split(",") if m.strip())
    bad = [m for m in methods if m not in known_methods()]
    if bad:
        raise BenchUsageError(
            f"unknown method(s) {', '.join(bad)}; choose from {', '.join(known_methods())}"
        )
    return methods


def _scheduler(args: argparse.Namespace) -> str | None:
    s: str | None = args.scheduler
    return s


def _sweep(args: argparse.Namespace, cells: Any, journal: Path) -> Any:
    from bench.sweep import run_sweep

    try:
        return run_sweep(
            cells,
            journal,
            scheduler=_scheduler(args),
            n_workers=args.workers,
            progress=not args.no_progress,
            fresh=args.fresh,
        )
    except (OSError, TimeoutError) as err:
        where = args.scheduler or "a local Dask cluster"
        raise BenchError(
            f"could not run the sweep on {where}: {err}; finished cells are kept "
            f"in {journal}, rerun to resume"
        ) from err


def _paper_command(args: argparse.Namespace, grid: Any) -> str:
    """The explicit command line that reproduces this grid's numbers."""
    o = grid.options
    parts = [
        "gcs bench paper",
        f"--targets {','.join(map(str, grid.targets))}",
        f"--groups-at {grid.groups_at_targets}",
        f"--groups {','.join(map(str, grid.groups))}",
        f"--targets-at {grid.targets_at_groups}",
        f"--seeds {grid.seeds}",
        f"--methods {','.join(grid.method_list())}",
        f"--ortools-time-limit {o.ortools_time_limit_s:g}",
        f"--fair-time-limit {o.fair_time_limit_s:g}",
    ]
    if any(m.startswith("pyvrp") for m in grid.method_list()):
        parts.append(f"--pyvrp-time-limit {o.pyvrp_time_limit_s:g}")
    if args.scheduler:
        parts.append(f"--scheduler {args.scheduler}")
    else:
        parts.append(f"--workers {args.workers}")
    return " ".join(parts)


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def run_paper(args: argparse.Namespace) -> int:
    options = _options(args)
    from bench.paper import PaperGrid, paper_cells, summarise, write_outputs
    from bench.report import write_markdown

    kw: dict[str, Any] = {
        "seeds": args.seeds,
        "methods": _methods(args),
        "options": options,
    }
    if args.targets:
        kw["targets"] = args.targets
    if args.groups:
        kw["groups"] = args.groups
    if args.groups_at < 1 or args.targets_at < 1:
        raise BenchUsageError("--groups-at and --targets-at must be >= 1")
    grid = PaperGrid(
        groups_at_targets=args.groups_at, targets_at_groups=args.targets_at, **kw
    )
    cells = paper_cells(grid)
    journal = args.journal or _DEFAULT_JOURNAL_DIR / "paper.jsonl"
    _log(f"bench paper: {len(cells)} cells, methods {', '.join(grid.method_list())}")
    started = time.monotonic()
    rows = _sweep(args, cells, journal)
    wall = time.monotonic() - started
    bench_dir = args.docs / "bench"
    points = summarise(rows, grid)
    paths = write_outputs(rows, points, bench_dir)
    meta = {
        "command": _paper_command(args, grid),
        "cells": len(cells),
        "wall_s": wall,
        "cpus": os.cpu_count(),
        "scheduler": _scheduler(args) or f"dask LocalCluster, {args.workers} workers",
        "date": datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC"),
        "targets": list(grid.targets),
        "groups_at_targets": grid.groups_at_targets,
        "groups": list(grid.groups),
        "targets_at_groups": grid.targets_at_groups,
        "seeds": grid.seeds,
        "methods": list(grid.method_list()),
        "options": {
            "ortools_time_limit_s": options.ortools_time_limit_s,
            "fair_time_limit_s": options.fair_time_limit_s,
            "pyvrp_time_limit_s": options.pyvrp_time_limit_s,
        },
    }
    replace_text(bench_dir / "paper-meta.json", json.dumps(meta, indent=2) + "\n")
    md = write_markdown(bench_dir, args.docs / "benchmarks.md")
    for path in [*paths, md]:
        _log(f"wrote {path}")
    return 0


def run_acceptance(args: argparse.Namespace) -> int:
    import dataclasses

    from bench.acceptance import CHECKS, write_outputs
    from bench.report import write_markdown

    preset = CHECKS[args.check]
    o = preset.options

    def given(value: Any, default: Any) -> Any:
        return default if value is None else value

    ortools_s = float(given(args.ortools_time_limit, o.ortools_time_limit_s))
    fair_s = float(given(args.fair_time_limit, o.fair_time_limit_s))
    pyvrp_s = float(given(args.pyvrp_time_limit, o.pyvrp_time_limit_s))
    seeds = int(given(args.seeds, preset.seeds))
    _check_time_limits(ortools_s, fair_s, pyvrp_s)
    if seeds < 1:
        raise BenchUsageError(f"--seeds must be >= 1, got {seeds}")
    grid = dataclasses.replace(
        preset,
        targets=given(args.targets, preset.targets),
        groups=given(args.groups, preset.groups),
        seeds=seeds,
        methods=_methods(args) or preset.methods,
        options=dataclasses.replace(
            o,
            ortools_time_limit_s=ortools_s,
            fair_time_limit_s=fair_s,
            pyvrp_time_limit_s=pyvrp_s,
            ortools_scaled=False,
        ),
    )
    cells = grid.cells()
    journal = args.journal or _DEFAULT_JOURNAL_DIR / f"{grid.name}.jsonl"
    _log(
        f"bench acceptance {grid.name}: {len(cells)} cells, "
        f"methods {', '.join(grid.methods)}"
    )
    started = time.monotonic()
    rows = _sweep(args, cells, journal)
    wall = time.monotonic() - started
    command = " ".join(
        [
            f"gcs bench acceptance {grid.name}",
            f"--targets {','.join(map(str, grid.targets))}",
            f"--groups {','.join(map(str, grid.groups))}",
            f"--seeds {grid.seeds}",
            f"--methods {','.join(grid.methods)}",
            *(
                [f"--ortools-time-limit {ortools_s:g}"]
                if "ortools" in grid.methods
                else []
            ),
            *(
                [f"--pyvrp-time-limit {pyvrp_s:g}"]
                if any(m.startswith("pyvrp") for m in grid.methods)
                else []
            ),
            f"--fair-time-limit {fair_s:g}",
            f"--scheduler {args.scheduler}"
            if args.scheduler
            else f"--workers {args.workers}",
        ]
    )
    run = {
        "command": command,
        "cells": len(cells),
        "wall_s": wall,
        "cpus": os.cpu_count(),
        "scheduler": _scheduler(args) or f"dask LocalCluster, {args.workers} workers",
        "date": datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC"),
    }
    bench_dir = args.docs / "bench"
    paths = write_outputs(grid, rows, run, bench_dir)
    md = write_markdown(bench_dir, args.docs / "benchmarks.md")
    for path in [*paths, md]:
        _log(f"wrote {path}")
    return 0


def run_scale(args: argparse.Namespace) -> int:
    from bench.report import write_markdown
    from bench.scale import PHASES, run_scale, write_outputs

    try:
        sizes = [
            tuple(int(x) for x in part.split(":")) for part in args.sizes.split(",")
        ]
    except ValueError:
        raise BenchUsageError(
            f"--sizes {args.sizes!r}: expected TARGETS:GROUPS,..."
        ) from None
    if any(len(s) != 2 or min(s) < 1 for s in sizes):
        raise BenchUsageError(f"--sizes {args.sizes!r}: expected TARGETS:GROUPS,...")
    started = time.monotonic()
    results = run_scale([(s[0], s[1]) for s in sizes], workers=args.workers, log=_log)
    wall = time.monotonic() - started
    bench_dir = args.docs / "bench"
    paths = write_outputs(results, bench_dir)
    meta = {
        "command": f"gcs bench scale --sizes {args.sizes} --workers {args.workers}",
        "wall_s": wall,
        "date": datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC"),
        "phases": list(PHASES),
    }
    replace_text(bench_dir / "scale-meta.json", json.dumps(meta, indent=2) + "\n")
    md = write_markdown(bench_dir, args.docs / "benchmarks.md")
    header = ["targets", "groups", *PHASES, "plan", "peak RSS MiB"]
    print("\t".join(header))
    for r in results:
        print(
            "\t".join(
                [
                    str(r.n_targets),
                    str(r.n_groups),
                    *(f"{r.phase_s[p]:.2f}" for p in PHASES),
                    f"{r.plan_s:.2f}",
                    f"{r.peak_rss_mib:.0f}",
                ]
            )
        )
    for path in [*paths, md]:
        _log(f"wrote {path}")
    return 0


def run_safety_command(args: argparse.Namespace) -> int:
    from bench.report import write_markdown
    from bench.safety import run_safety, write_csv

    try:
        sizes = [int(x) for x in args.targets.split(",")]
    except ValueError:
        raise BenchUsageError(f"--targets {args.targets!r}: expected N,N,...") from None
    if any(m < 1 for m in sizes) or args.groups < 1 or args.seeds < 1:
        raise BenchUsageError("--targets, --groups and --seeds must be >= 1")
    started = time.monotonic()
    rows = run_safety(sizes, n_groups=args.groups, seeds=args.seeds, log=_log)
    bench_dir = args.docs / "bench"
    path = write_csv(rows, bench_dir / "safety.csv")
    meta = {
        "command": f"gcs bench safety --targets {args.targets} --groups "
        f"{args.groups} --seeds {args.seeds}",
        "wall_s": time.monotonic() - started,
        "date": datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC"),
    }
    replace_text(bench_dir / "safety-meta.json", json.dumps(meta, indent=2) + "\n")
    md = write_markdown(bench_dir, args.docs / "benchmarks.md")
    for p in (path, md):
        _log(f"wrote {p}")
    return 0


def run_anytime(args: argparse.Namespace) -> int:
    from bench.anytime import AnytimeGrid, write_outputs
    from bench.report import write_markdown

    try:
        sizes = tuple(
            (int(m), int(g))
            for m, g in (part.split(":") for part in args.sizes.split(","))
        )
        limits = tuple(float(x) for x in args.limits.split(","))
        grid = AnytimeGrid(
            sizes=sizes, limits_s=limits, seeds=args.seeds, clock=args.clock
        )
    except ValueError as err:
        raise BenchUsageError(
            f"--sizes {args.sizes!r} / --limits {args.limits!r}: expected "
            f"TARGETS:GROUPS,... and seconds > 0 ({err})"
        ) from None
    cells = grid.cells()
    journal = args.journal or _DEFAULT_JOURNAL_DIR / "anytime.jsonl"
    _log(f"bench anytime: {len(cells)} cells")
    started = time.monotonic()
    rows = _sweep(args, cells, journal)
    wall = time.monotonic() - started
    command = " ".join(
        [
            "gcs bench anytime",
            f"--sizes {','.join(f'{m}:{g}' for m, g in grid.sizes)}",
            f"--limits {','.join(f'{x:g}' for x in grid.limits_s)}",
            f"--seeds {grid.seeds}",
            *([f"--clock {grid.clock}"] if grid.clock != "wall" else []),
            f"--scheduler {args.scheduler}"
            if args.scheduler
            else f"--workers {args.workers}",
        ]
    )
    run = {
        "command": command,
        "cells": len(cells),
        "wall_s": wall,
        "cpus": os.cpu_count(),
        "scheduler": _scheduler(args) or f"dask LocalCluster, {args.workers} workers",
        "date": datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC"),
    }
    paths = write_outputs(grid, rows, run, args.docs)
    md = write_markdown(args.docs / "bench", args.docs / "benchmarks.md")
    for path in [*paths, md]:
        _log(f"wrote {path}")
    return 0


def run_report(args: argparse.Namespace) -> int:
    from bench.report import write_markdown

    _log(f"wrote {write_markdown(args.docs / 'bench', args.docs / 'benchmarks.md')}")
    return 0


def run_sweep_command(args: argparse.Namespace) -> int:
    options = _options(args)
    from bench.cells import Cell
    from bench.paper import default_methods

    methods = _methods(args) or default_methods()
    cells = [
        Cell(n_targets=m, n_groups=g, seed=s, method=method, options=options)
        for m in args.targets
        for g in args.groups
        for s in range(args.seeds)
        for method in methods
    ]
    journal = args.journal or _DEFAULT_JOURNAL_DIR / f"{args.name}.jsonl"
    rows = _sweep(args, cells, journal)
    fields = ["n_targets", "n_groups", "seed", "method", "max_energy_j", "mean_energy_j",
              "min_energy_j", "best_lower_bound_j", "exceeds_battery", "time_s"]  # fmt: skip
    print(",".join(fields))
    for r in rows:
        print(",".join(str(r[f]) for f in fields))
    _log(f"journal: {journal}")
    return 0

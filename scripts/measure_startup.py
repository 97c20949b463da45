"""Start-up and short-plan wall times of the ``gcs`` command line.

    .venv/bin/python scripts/measure_startup.py [--runs 5] [--csv missions/area.csv] [-m] [--no-pyc]

Runs each command ``--runs`` times in a fresh process (the ``gcs`` script next
to this Python, as a user runs it), after one untimed warm-up run, and prints
one row per command: the best and the median wall time, the best CPU time
(user + system of the child), and the best wall time as a multiple of a bare
``python -c pass``. ``gcs plan`` writes into a temporary folder, never
``out/``. The load average is printed first: numbers from a busy machine are
not comparable (take the best of N).

Bytecode: by default the children cache it in a temporary folder
(``PYTHONPYCACHEPREFIX``), as every run after the first does for a user;
``--no-pyc`` compiles the project's sources on every run instead
(``PYTHONDONTWRITEBYTECODE=1``, which some sandboxes set), about 0.15 s more.
"""

from __future__ import annotations

import argparse
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def _gcs(as_module: bool) -> list[str]:
    script = Path(sys.executable).with_name("gcs")
    if script.exists() and not as_module:
        return [str(script)]
    return [sys.executable, "-m", "gcs"]


def _time(cmd: list[str], env: dict[str, str]) -> tuple[float, float]:
    """Wall and CPU seconds of one run of ``cmd`` (output discarded)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    done = subprocess.run(cmd, capture_output=True, check=False, env=env)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if done.returncode != 0:
        err = done.stderr.decode(errors="replace").strip()
        raise SystemExit(f"{' '.join(cmd)} exited {done.returncode}: {err}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu


def main() -> None:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--runs", type=int, default=5, help="runs per command (5)")
    ap.add_argument(
        "--csv",
        default="missions/area.csv",
        help="targets file for the `gcs plan` row (missions/area.csv)",
    )
    ap.add_argument(
        "-m",
        dest="as_module",
        action="store_true",
        help="run `python -m gcs` (the gcs of the current folder, e.g. another "
        "checkout) instead of the installed gcs script",
    )
    ap.add_argument(
        "--no-pyc",
        action="store_true",
        help="compile the sources on every run (PYTHONDONTWRITEBYTECODE=1)",
    )
    args = ap.parse_args()
    if args.runs < 1:
        ap.error("--runs must be >= 1")
    gcs = _gcs(args.as_module)
    work = Path(tempfile.mkdtemp(prefix="measure-startup-"))
    env = {
        k: v
        for k, v in os.environ.items()
        if k not in ("PYTHONDONTWRITEBYTECODE", "PYTHONPYCACHEPREFIX")
    }
    if args.no_pyc:
        env["PYTHONDONTWRITEBYTECODE"] = "1"
        bytecode = "compiled on every run (PYTHONDONTWRITEBYTECODE=1)"
    else:
        env["PYTHONPYCACHEPREFIX"] = str(work / "pycache")
        bytecode = "cached after the warm-up run"
    try:
        out = str(work / "out")
        rows = [
            ("python -c pass", [sys.executable, "-c", "pass"]),
            ("gcs --help", [*gcs, "--help"]),
            ("gcs plan --help", [*gcs, "plan", "--help"]),
            ("gcs fly --help", [*gcs, "fly", "--help"]),
            (f"gcs plan {args.csv}", [*gcs, "plan", args.csv, "--out", out]),
        ]
        load = ", ".join(f"{x:.2f}" for x in os.getloadavg())
        print(
            f"{os.cpu_count()} CPUs, load average {load}; {args.runs} runs each; "
            f"bytecode {bytecode}"
        )
        print()
        print("| command | best (s) | median (s) | best CPU (s) | x python -c pass |")
        print("|---|---:|---:|---:|---:|")
        base = 0.0
        for name, cmd in rows:
            _time(cmd, env)  # warm-up: bytecode cache, OS file cache
            runs = [_time(cmd, env) for _ in range(args.runs)]
            walls = [w for w, _ in runs]
            best = min(walls)
            base = base or best
            print(
                f"| `{name}` | {best:.3f} | {statistics.median(walls):.3f} "
                f"| {min(c for _, c in runs):.3f} | {best / base:.1f} |"
            )
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()

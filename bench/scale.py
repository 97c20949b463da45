"""Scale run: 500 .. 20 000 targets, time and peak memory per phase of TDCA-MinMax.

Each size runs in a fresh spawned process (so its peak RSS is its own; one
at a time by default, so phases do not compete for the cores) and does two
passes over the same paper-style scenario
(:func:`planner.scenario_gen.paper_scenario`: the paper's 5 km square, only
denser):

1. **phases**: the planner's own functions, one after another, each timed
   and with its peak memory: the rise of the process's resident-set
   high-water mark over the resident set at the phase's start (Linux
   ``/proc/self/status`` VmHWM, reset per phase through
   ``/proc/self/clear_refs``; no tracing overhead; includes numpy buffers and
   allocator slack, so it is an upper bound on what the phase holds):
   ``scenario`` (generation, not the planner), ``project``
   (geodetic -> ENU, centroids), ``mst`` (Delaunay + MST, tdca Alg. 1 input),
   ``decompose`` (Alg. 1), ``tours`` (Alg. 2, Christofides per subtree:
   networkx's exact matching up to
   :data:`planner.tdca.EXACT_CHRISTOFIDES_LIMIT` targets, the numpy one with
   an approximate matching above), ``allocate`` (Algs. 3-4), ``bounds``
   (lower bounds).
2. **end to end**: ``planner.solve.plan`` with
   ``method="tdca"`` -- the time a user sees, and the check that it finishes.

Groups scale with the targets (about 100-125 targets per group, 10 .. 80
groups) so subtrees stay at paper-like sizes; 85 groups is the most the
MAVLink system ids 1..255 allow (three vehicles per group), so 10 000 and
20 000 targets run with 80, not 100 or 200, groups.
"""

from __future__ import annotations

import dataclasses
import math
import multiprocessing
import resource
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from planner.types import METHODS, Method

__all__ = [
    "DEFAULT_SIZES",
    "ScaleResult",
    "main",
    "plan_once",
    "run_scale",
    "scale_one",
    "write_outputs",
]

DEFAULT_SIZES: tuple[tuple[int, int], ...] = (
    (500, 10),
    (1000, 10),
    (2000, 20),
    (5000, 50),
    (10000, 80),
    (20000, 80),
)
PHASES: tuple[str, ...] = (
    "scenario",
    "project",
    "mst",
    "decompose",
    "tours",
    "allocate",
    "bounds",
)

T = TypeVar("T")

_STATUS = Path("/proc/self/status")
_CLEAR_REFS = Path("/proc/self/clear_refs")


def _status_kib(field: str) -> float | None:
    try:
        for line in _STATUS.read_text(encoding="ascii").splitlines():
            if line.startswith(field + ":"):
                return float(line.split()[1])
    except OSError:
        return None
    return None


def _reset_peak() -> bool:
    """Reset the resident-set high-water mark (Linux >= 4.0); False if impossible."""
    try:
        _CLEAR_REFS.write_text("5", encoding="ascii")
    except OSError:
        return False
    return True


@dataclass(frozen=True, slots=True, kw_only=True)
class ScaleResult:
    """One size: per-phase seconds and peak-RSS rise (MiB), and the end-to-end plan."""

    n_targets: int
    n_groups: int
    side_m: float
    phase_s: dict[str, float]
    phase_peak_mib: dict[str, float]
    plan_s: float
    peak_rss_mib: float
    max_energy_kj: float
    best_lower_bound_kj: float
    largest_subtree: int


def scale_one(n_targets: int, n_groups: int, seed: int = 0) -> ScaleResult:
    """Run both passes for one size (in the calling process)."""
    from planner.allocate import allocation_lengths_m, greedy, local_adjustment
    from planner.bounds import lower_bounds
    from planner.geo import LocalFrame
    from planner.scenario_gen import paper_scenario
    from planner.solve import plan
    from planner.tdca import christofides_order, decompose_tree, minimum_spanning_tree
    from planner.types import PlanParams

    side = 5000.0
    params = PlanParams(n_uavs=3 * n_groups, method="tdca")
    times: dict[str, float] = {}
    peaks: dict[str, float] = {}

    def phase(name: str, fn: Callable[[], T]) -> T:
        resettable = _reset_peak()
        before = _status_kib("VmRSS")
        start = time.perf_counter()
        out = fn()
        times[name] = time.perf_counter() - start
        after = _status_kib("VmHWM")
        if resettable and before is not None and after is not None:
            peaks[name] = max(after - before, 0.0) / 1024.0
        else:
            peaks[name] = math.nan
        return out

    scenario = phase(
        "scenario", lambda: paper_scenario(n_targets, seed=seed, side_m=side)
    )

    def project() -> np.ndarray:
        frame = LocalFrame(scenario.home)
        h0 = scenario.home.alt_m
        pts = np.array(
            [
                [a.lat_deg, a.lon_deg, h0 + a.alt_m]
                for t in scenario.targets
                for a in t.anchors
            ]
        )
        return np.asarray(frame.to_enu(pts)[:, :2]).reshape(-1, 3, 2)

    anchors = phase("project", project)
    centroids = anchors.mean(axis=1)
    mst = phase("mst", lambda: minimum_spanning_tree(centroids))
    parts = phase(
        "decompose",
        lambda: sorted(decompose_tree(centroids, mst, n_groups, params.energy)),
    )
    tours = phase("tours", lambda: [christofides_order(centroids, p) for p in parts])

    def allocate() -> float:
        worst = 0.0
        for order in tours:
            ga = anchors[list(order)]
            alloc = local_adjustment(ga, greedy(ga))
            worst = max(worst, float(allocation_lengths_m(ga, alloc).max()))
        return worst

    phase("allocate", allocate)
    phase(
        "bounds",
        lambda: lower_bounds(
            anchors, params.n_uavs, params.energy, altitude_m=params.altitude_m
        ),
    )
    start = time.perf_counter()
    p = plan(scenario, params, seed=seed)
    plan_s = time.perf_counter() - start
    rss_kib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return ScaleResult(
        n_targets=n_targets,
        n_groups=n_groups,
        side_m=side,
        phase_s=times,
        phase_peak_mib=peaks,
        plan_s=plan_s,
        peak_rss_mib=rss_kib / 1024.0,
        max_energy_kj=p.max_energy_j / 1e3,
        best_lower_bound_kj=p.best_lower_bound.energy_j / 1e3,
        largest_subtree=max((len(t) for t in tours), default=0),
    )


def _one(args: tuple[int, int, int]) -> ScaleResult:
    return scale_one(*args)


def run_scale(
    sizes: Sequence[tuple[int, int]] = DEFAULT_SIZES,
    *,
    seed: int = 0,
    workers: int = 1,
    log: Callable[[str], None] | None = None,
) -> list[ScaleResult]:
    """Each size in its own fresh spawned process, ``workers`` at a time.

    The largest size starts first; results come back in the order of ``sizes``.
    """
    ctx = multiprocessing.get_context("spawn")
    order = sorted(range(len(sizes)), key=lambda i: -sizes[i][0])
    results: dict[int, ScaleResult] = {}
    with ProcessPoolExecutor(
        max_workers=max(1, workers), mp_context=ctx, max_tasks_per_child=1
    ) as pool:
        futures = {
            pool.submit(_one, (sizes[i][0], sizes[i][1], seed)): i for i in order
        }
        for future in as_completed(futures):
            r = future.result()
            results[futures[future]] = r
            if log is not None:
                log(
                    f"scale: {r.n_targets} targets, {r.n_groups} groups: plan "
                    f"{r.plan_s:.1f} s, peak RSS {r.peak_rss_mib:.0f} MiB"
                )
    return [results[i] for i in range(len(sizes))]


def write_outputs(results: Sequence[ScaleResult], out_dir: Path) -> list[Path]:
    """``scale.csv`` and ``scale-loglog.png``."""
    import csv

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir.mkdir(parents=True, exist_ok=True)
    csv_path = out_dir / "scale.csv"
    header = [
        "n_targets",
        "n_groups",
        "side_m",
        *(f"{p}_s" for p in PHASES),
        *(f"{p}_peak_mib" for p in PHASES),
        "plan_s",
        "peak_rss_mib",
        "max_energy_kj",
        "best_lower_bound_kj",
        "largest_subtree",
    ]
    with csv_path.open("w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(header)
        for r in results:
            d: dict[str, Any] = asdict(r)
            w.writerow(
                [
                    r.n_targets,
                    r.n_groups,
                    round(r.side_m, 1),
                    *(round(r.phase_s[p], 4) for p in PHASES),
                    *(round(r.phase_peak_mib[p], 2) for p in PHASES),
                    round(r.plan_s, 3),
                    round(r.peak_rss_mib, 1),
                    round(d["max_energy_kj"], 2),
                    round(d["best_lower_bound_kj"], 2),
                    r.largest_subtree,
                ]
            )
    fig, (ax_t, ax_m) = plt.subplots(1, 2, figsize=(10, 4.2))
    n = [r.n_targets for r in results]
    for p in PHASES:
        ax_t.loglog(n, [max(r.phase_s[p], 1e-4) for r in results], marker="o", label=p)
        ax_m.loglog(
            n, [max(r.phase_peak_mib[p], 1e-3) for r in results], marker="o", label=p
        )
    ax_t.loglog(
        n, [r.plan_s for r in results], "k--", marker="s", label="plan() end to end"
    )
    ax_m.loglog(
        n, [r.peak_rss_mib for r in results], "k--", marker="s", label="peak RSS"
    )
    ax_t.set_ylabel("seconds")
    ax_m.set_ylabel("MiB (peak RSS rise per phase; process peak RSS)")
    for ax in (ax_t, ax_m):
        ax.set_xlabel("targets")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7)
    ax_t.set_title("time per phase (TDCA-MinMax)", fontsize=10)
    ax_m.set_title("peak memory per phase", fontsize=10)
    fig.tight_layout()
    png = out_dir / "scale-loglog.png"
    fig.savefig(png, dpi=110)
    plt.close(fig)
    return [csv_path, png]


def plan_once(
    n_targets: int,
    n_groups: int,
    method: Method = "tdca",
    seed: int = 0,
    time_limit_s: float | None = None,
) -> dict[str, float]:
    """One ``plan()`` of ``method`` on a paper-style scenario, in this process.

    With ``time_limit_s`` the plan gets a wall-clock limit as ``gcs plan
    --time-limit`` gives it; without, it runs its full budget. Returns wall
    and CPU seconds of the plan (CPU time is what a loaded machine does not
    inflate), its max energy (kJ) and the process's peak resident set (MiB,
    scenario generation included).
    """
    from planner.scenario_gen import paper_scenario
    from planner.solve import plan
    from planner.stop import time_limit_stop
    from planner.types import PlanParams

    scenario = paper_scenario(n_targets, seed=seed, side_m=5000.0)
    params = PlanParams(n_uavs=3 * n_groups, method=method)
    if time_limit_s is not None:
        params = dataclasses.replace(params, time_limit_s=time_limit_s)
    before = resource.getrusage(resource.RUSAGE_SELF)
    start = time.perf_counter()
    stop = None if time_limit_s is None else time_limit_stop(params, time.monotonic)
    p = plan(scenario, params, seed=seed, stop=stop)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_SELF)
    cpu = after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime
    return {
        "plan_s": wall,
        "cpu_s": cpu,
        "max_energy_kj": p.max_energy_j / 1e3,
        "peak_rss_mib": after.ru_maxrss / 1024.0,
    }


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m bench.scale TARGETS GROUPS [--method M]``: :func:`plan_once`, printed.

    Run it under ``/usr/bin/time -v`` for the peak as the kernel counts it.
    """
    import argparse

    parser = argparse.ArgumentParser(
        prog="python -m bench.scale", description=plan_once.__doc__
    )
    parser.add_argument("targets", type=int)
    parser.add_argument("groups", type=int)
    parser.add_argument("--method", default="tdca", choices=METHODS)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--time-limit",
        type=float,
        default=None,
        metavar="S",
        help="wall seconds for the plan, as gcs plan --time-limit (default: none)",
    )
    args = parser.parse_args(argv)
    if args.time_limit is not None and not args.time_limit > 0:
        parser.error(f"--time-limit must be > 0, got {args.time_limit}")
    r = plan_once(args.targets, args.groups, args.method, args.seed, args.time_limit)
    print(
        f"{args.targets} targets, {args.groups} groups, {args.method}: plan "
        f"{r['plan_s']:.2f} s wall, {r['cpu_s']:.2f} s CPU, max "
        f"{r['max_energy_kj']:.1f} kJ, peak RSS {r['peak_rss_mib']:.0f} MiB"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

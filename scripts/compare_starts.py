"""``fair``'s start at scale: TDCA, the sweep, or the better of the two.

    .venv/bin/python scripts/compare_starts.py [--cases 1000x10 10000x40]
        [--seeds 3] [--time-limit 10]

Each case ``MxG`` plans ``planner.scenario_gen.paper_scenario(M, seed)`` for
seeds ``0 .. --seeds - 1`` with 3·G UAVs and ``--time-limit`` seconds of
process CPU time for the whole plan (``time.process_time``: a shared machine
does not stretch it), three ways: the start forced to TDCA (the sweep
comparison switched off), forced to the sweep, and as ``gcs plan`` does it
(``planner.solve._SWEEP_FROM``). One line per plan, then the seed means.
"""

from __future__ import annotations

import argparse
import math
import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import planner.solve as solve
from planner.scenario_gen import paper_scenario
from planner.stop import time_limit_stop
from planner.types import PlanParams

ARMS = ("tdca", "sweep", "default")


@contextmanager
def _forced(arm: str) -> Iterator[None]:
    start, since = solve._fair_start, solve._SWEEP_FROM

    def sweep(centroids: Any, params: PlanParams, stop: Any) -> Any:
        del stop
        return "sweep", solve._sweep_tours(centroids, params.n_groups)

    try:
        if arm == "tdca":
            solve._SWEEP_FROM = math.inf  # type: ignore[assignment]
        elif arm == "sweep":
            solve._fair_start = sweep  # type: ignore[assignment]
        yield
    finally:
        solve._fair_start, solve._SWEEP_FROM = start, since


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cases", nargs="+", default=["1000x10"])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--time-limit", type=float, default=10.0)
    args = ap.parse_args()
    for case in args.cases:
        m, g = (int(x) for x in case.lower().split("x"))
        means: dict[str, list[float]] = {a: [] for a in ARMS}
        for seed in range(args.seeds):
            sc = paper_scenario(m, seed=seed)
            for arm in ARMS:
                params = PlanParams(n_uavs=3 * g, time_limit_s=args.time_limit)
                with _forced(arm):
                    cpu = time.process_time()
                    stop = time_limit_stop(params, time.process_time)
                    p = solve.plan(sc, params, seed=seed, stop=stop)
                    cpu = time.process_time() - cpu
                assert p.search is not None
                means[arm].append(p.max_energy_j / 1e3)
                print(
                    f"{m}x{g} seed {seed} {arm:>7}: {p.max_energy_j / 1e3:6.1f} kJ"
                    f" (start {p.search.start}, {p.search.start_max_energy_j / 1e3:.1f}"
                    f" kJ; {p.search.rounds} rounds; {cpu:.1f} s CPU)",
                    flush=True,
                )
        print(
            f"{m}x{g} means: "
            + ", ".join(f"{a} {sum(v) / len(v):.1f} kJ" for a, v in means.items())
        )


if __name__ == "__main__":
    main()

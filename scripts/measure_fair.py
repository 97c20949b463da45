"""Quality and time of ``--method fair`` against TDCA-MinMax on paper-style scenarios.

    .venv/bin/python scripts/measure_fair.py [--cases 60x4 120x4 1000x10]
        [--seeds 10] [--time-limit 1] [--iterations N] [--repeat 1] [--per-seed]

Each case ``MxG`` plans ``planner.scenario_gen.paper_scenario(M, seed)`` for
seeds ``0 .. --seeds - 1`` with 3·G UAVs, the way ``bench/cells.py`` times a
``fair`` cell: the wall-time stop criterion is created immediately before
:func:`planner.solve.plan` is called, so ``--time-limit`` counts from the
start of the plan. Per fair plan both the wall time (``time.perf_counter``)
and the process CPU time (``time.process_time``, less sensitive to other jobs
on the machine) are measured; ``--repeat`` plans each seed that many times
and keeps every timing (the max energy reported is the last run's).

One row per case: the seed means of the max energy of TDCA-MinMax, of fair
and of the best lower bound, fair's mean gap to that bound, how many plans
the time limit cut, and mean / max wall and CPU seconds per fair plan.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from gcs.params import time_limit_stop
from planner.scenario_gen import paper_scenario
from planner.solve import plan
from planner.types import PlanParams


def _case(text: str) -> tuple[int, int]:
    try:
        m, g = text.lower().split("x")
        return int(m), int(g)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected MxG like 60x4, got {text!r}"
        ) from None


def main() -> None:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--cases", nargs="+", type=_case, default=[(60, 4), (120, 4)])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--time-limit", type=float, default=1.0)
    ap.add_argument(
        "--iterations",
        type=int,
        default=None,
        help="fair's rounds (default: gcs plan's, which grows with --time-limit)",
    )
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--no-tdca", action="store_true", help="skip the TDCA column")
    ap.add_argument(
        "--per-seed", action="store_true", help="also print each seed's fair max, kJ"
    )
    args = ap.parse_args()
    if args.seeds < 1 or args.repeat < 1 or (args.iterations or 0) < 0:
        ap.error("--seeds and --repeat must be >= 1, --iterations >= 0")
    if not args.time_limit > 0 or any(m < 1 or g < 1 for m, g in args.cases):
        ap.error("--time-limit must be > 0 and every case MxG positive (e.g. 60x4)")
    print(
        f"fair: --time-limit {args.time_limit:g} s, --iterations "
        f"{PlanParams(time_limit_s=args.time_limit, iterations=args.iterations).round_budget}; "
        f"seeds 0..{args.seeds - 1}; energies are seed means in kJ"
    )
    print(
        f"{'M':>5} {'G':>3} {'tdca':>7} {'fair':>7} {'bound':>7} {'gap%':>5} "
        f"{'vsTDCA%':>7} {'cut':>4} {'wall':>6} {'wallmx':>6} {'cpu':>6} {'cpumx':>6}"
    )
    for m, g in args.cases:
        tdca_e, fair_e, bound_e, walls, cpus, cut = [], [], [], [], [], 0
        for seed in range(args.seeds):
            sc = paper_scenario(m, seed=seed)
            if not args.no_tdca:
                tdca_e.append(
                    plan(
                        sc, PlanParams(n_uavs=3 * g, method="tdca"), seed=seed
                    ).max_energy_j
                )
            params = PlanParams(
                n_uavs=3 * g,
                method="fair",
                iterations=args.iterations,
                time_limit_s=args.time_limit,
            )
            for _ in range(args.repeat):
                w0, c0 = time.perf_counter(), time.process_time()
                p = plan(sc, params, seed=seed, stop=time_limit_stop(params))
                walls.append(time.perf_counter() - w0)
                cpus.append(time.process_time() - c0)
                assert p.search is not None
                cut += p.search.stopped_by == "stop"  # plans cut, every repeat
            fair_e.append(p.max_energy_j)
            bound_e.append(p.best_lower_bound.energy_j)
        fair_a, bound_a = np.array(fair_e), np.array(bound_e)
        tdca_mean = float(np.mean(tdca_e)) if tdca_e else float("nan")
        print(
            f"{m:>5} {g:>3} {tdca_mean / 1e3:>7.1f} {fair_a.mean() / 1e3:>7.1f} "
            f"{bound_a.mean() / 1e3:>7.1f} "
            f"{100 * float(np.mean(fair_a / bound_a - 1)):>5.1f} "
            f"{100 * (fair_a.mean() / tdca_mean - 1):>7.1f} {cut:>4} "
            f"{np.mean(walls):>6.2f} {np.max(walls):>6.2f} "
            f"{np.mean(cpus):>6.2f} {np.max(cpus):>6.2f}",
            flush=True,
        )
        if args.per_seed:
            print(
                "      per seed: " + " ".join(f"{e / 1e3:.2f}" for e in fair_e),
                flush=True,
            )


if __name__ == "__main__":
    main()

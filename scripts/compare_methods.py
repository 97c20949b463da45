"""TDCA-MinMax vs TDCA-Rand vs fair on paper-style scenarios.

    .venv/bin/python scripts/compare_methods.py [--targets 60] [--groups 4] [--seeds 10]

One row per scenario (seed s is ``gcs scenario --targets M --seed s``,
planned with ``--seed s``), then the mean. Every method sees the same
scenario and anchors. ``fair`` runs its reproducible round budget (no time
limit), so the table is the same on every machine; its time is printed.
``bound`` is the best lower bound of the fair plan, ``gap`` fair's distance to it.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from planner.scenario_gen import paper_scenario
from planner.solve import plan
from planner.types import PlanParams


def main() -> None:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--targets", type=int, default=60)
    ap.add_argument("--groups", type=int, default=4)
    ap.add_argument("--seeds", type=int, default=10)
    args = ap.parse_args()
    n = 3 * args.groups
    print(f"{args.targets} targets, {args.groups} groups: max energy per plan, kJ")
    print(
        f"{'seed':>4} {'TDCA-MinMax':>11} {'TDCA-Rand':>9} {'fair':>7} "
        f"{'bound':>7} {'gap %':>6} {'fair s':>6}"
    )
    rows = []
    for seed in range(args.seeds):
        sc = paper_scenario(args.targets, seed=seed)
        mm = plan(sc, PlanParams(n_uavs=n, method="tdca"), seed=seed)
        rnd = plan(sc, PlanParams(n_uavs=n, method="tdca-rand"), seed=seed)
        t0 = time.perf_counter()
        fair = plan(sc, PlanParams(n_uavs=n, method="fair"), seed=seed)
        dt = time.perf_counter() - t0
        bound = fair.best_lower_bound.energy_j
        row = (mm.max_energy_j, rnd.max_energy_j, fair.max_energy_j, bound, dt)
        rows.append(row)
        print(
            f"{seed:>4} {row[0] / 1e3:>11.1f} {row[1] / 1e3:>9.1f} {row[2] / 1e3:>7.1f} "
            f"{bound / 1e3:>7.1f} {100 * (row[2] / bound - 1):>6.1f} {dt:>6.2f}"
        )
    r = np.array(rows)
    gap = 100 * float(np.mean(r[:, 2] / r[:, 3] - 1))
    print(
        f"{'mean':>4} {r[:, 0].mean() / 1e3:>11.1f} {r[:, 1].mean() / 1e3:>9.1f} "
        f"{r[:, 2].mean() / 1e3:>7.1f} {r[:, 3].mean() / 1e3:>7.1f} {gap:>6.1f} "
        f"{r[:, 4].mean():>6.2f}"
    )
    mm, rnd, fair = r[:, 0].mean(), r[:, 1].mean(), r[:, 2].mean()
    print(
        f"TDCA-MinMax vs TDCA-Rand: {100 * (mm - rnd) / rnd:+.1f} %; "
        f"fair vs TDCA-MinMax: {100 * (fair - mm) / mm:+.1f} %"
    )


if __name__ == "__main__":
    main()

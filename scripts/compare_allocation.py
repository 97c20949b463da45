"""TDCA-MinMax vs TDCA-Rand on paper-style scenarios (issue 2 acceptance).

    .venv/bin/python scripts/compare_allocation.py [--targets 60] [--groups 4] [--seeds 10]

Prints one row per scenario (seed s: ``gcs scenario --targets M --seed s``,
planned with ``--seed s``) and the mean. Same scenarios and anchors for both
methods; only the slot allocation differs.
"""

from __future__ import annotations

import argparse

import numpy as np

from planner.scenario_gen import paper_scenario
from planner.solve import plan
from planner.types import PlanParams


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--targets", type=int, default=60)
    ap.add_argument("--groups", type=int, default=4)
    ap.add_argument("--seeds", type=int, default=10)
    args = ap.parse_args()
    print(f"{args.targets} targets, {args.groups} groups, max energy per plan (kJ)")
    print(f"{'seed':>4} {'TDCA-MinMax':>12} {'TDCA-Rand':>10} {'change %':>9}")
    mm_all, rnd_all = [], []
    for seed in range(args.seeds):
        sc = paper_scenario(args.targets, seed=seed)
        mm = plan(sc, PlanParams(n_uavs=3 * args.groups, method="tdca"), seed=seed)
        rnd = plan(
            sc, PlanParams(n_uavs=3 * args.groups, method="tdca-rand"), seed=seed
        )
        mm_all.append(mm.max_energy_j)
        rnd_all.append(rnd.max_energy_j)
        change = 100 * (mm.max_energy_j - rnd.max_energy_j) / rnd.max_energy_j
        print(
            f"{seed:>4} {mm.max_energy_j / 1000:>12.1f} {rnd.max_energy_j / 1000:>10.1f} "
            f"{change:>9.1f}"
        )
    m, r = float(np.mean(mm_all)), float(np.mean(rnd_all))
    print(f"{'mean':>4} {m / 1000:>12.1f} {r / 1000:>10.1f} {100 * (m - r) / r:>9.1f}")


if __name__ == "__main__":
    main()

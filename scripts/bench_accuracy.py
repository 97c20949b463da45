#!/usr/bin/env python3
"""Benchmark: what ``gcs plan --accuracy-m A`` chooses, and what the search costs.

For each accuracy ``A`` (default 20, 25, 30, 35, 40, 60 m) on a scenario
(default ``missions/area.csv``, 12 UAVs, the default ceiling and minimum
altitude), runs the search of :func:`gcs.accuracy.choose_params` (its
``tdca`` reference plan included, not the final plan) and prints one row:
the chosen radius, altitude and hover, the worst predicted 1-sigma error of
the targets' own hovers at their cruise layers, the max energy proxy, and
the CPU seconds (``time.process_time``: the machine may be shared). A row
``unmet`` is an accuracy no geometry meets, with the best joint error.

    python scripts/bench_accuracy.py [--csv FILE] [--uavs N] [--ceiling-m M] [A ...]

Prints only; writes nothing.
"""

from __future__ import annotations

import argparse
import re
import time
from pathlib import Path

from gcs.accuracy import AccuracyUnmetError, choose_params
from gcs.planning import read_targets
from planner.separation import SafetyParams
from planner.types import PlanParams


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("accuracies", nargs="*", type=float,
                    default=[20.0, 25.0, 30.0, 35.0, 40.0, 60.0])  # fmt: skip
    ap.add_argument("--csv", type=Path, default=Path("missions/area.csv"))
    ap.add_argument("--uavs", type=int, default=12)
    ap.add_argument("--ceiling-m", type=float, default=SafetyParams().ceiling_m)
    args = ap.parse_args()
    scenario = read_targets(args.csv)
    params = PlanParams(n_uavs=args.uavs)
    safety = SafetyParams(ceiling_m=args.ceiling_m)
    print(f"{args.csv}, {args.uavs} UAVs, ceiling {args.ceiling_m:g} m")
    print(f"{'A m':>6} {'radius':>7} {'alt':>5} {'hover':>6} {'worst m':>8} "
          f"{'proxy kJ':>9} {'cpu s':>6}")  # fmt: skip
    for a in args.accuracies:
        t0 = time.process_time()
        try:
            _, c = choose_params(scenario, params, accuracy_m=a, seed=0,
                                 safety=safety, fixed=(False, False, False))  # fmt: skip
        except AccuracyUnmetError as err:
            cpu = time.process_time() - t0
            m = re.search(r"\(worst ([0-9.]+) m\)", str(err))
            best = m.group(1) if m else "?"
            print(f"{a:>6g} {'unmet':>7} {'':>5} {'':>6} {best:>8} {'':>9} {cpu:>6.2f}")
            continue
        cpu = time.process_time() - t0
        g = c.geometry
        print(
            f"{a:>6g} {g.anchor_radius_m:>7g} {g.altitude_m:>5g} {g.hover_s:>6g} "
            f"{c.worst_error_m:>8.1f} {c.energy_j / 1000:>9.1f} {cpu:>6.2f}"
        )


if __name__ == "__main__":
    main()

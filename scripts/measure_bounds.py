"""Lower bounds vs the fair plan on paper-style scenarios.

    .venv/bin/python scripts/measure_bounds.py [--targets 60] [--groups 4] [--seeds 10] [--fair]

One row per seed (scenario ``paper_scenario(M, seed)``, its given anchors):
every bound of :func:`planner.bounds.lower_bounds` in kJ, the best one and
the time the bounds took. With ``--fair`` also the max energy of
``plan(..., method="fair", iterations=100)`` and the gap to the best bound.
The last rows are the means and, per bound, how often it was the best.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from planner.bounds import lower_bounds
from planner.scenario_gen import paper_scenario
from planner.solve import plan
from planner.types import PlanParams


def main() -> None:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--targets", type=int, default=60)
    ap.add_argument("--groups", type=int, default=4)
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--fair", action="store_true", help="also plan with fair")
    args = ap.parse_args()
    if min(args.targets, args.groups, args.seeds) < 1:
        ap.error("--targets, --groups and --seeds must be >= 1")
    params = PlanParams(n_uavs=3 * args.groups, method="tdca")
    rows: list[dict[str, float]] = []
    names: list[str] = []
    for seed in range(args.seeds):
        sc = paper_scenario(args.targets, seed=seed)
        anchors = plan(sc, params, seed=seed).anchors_enu[:, :, :2]
        t0 = time.perf_counter()
        bounds = lower_bounds(anchors, params.n_uavs, params.energy)
        row = {b.name: b.energy_j / 1e3 for b in bounds}
        row["time s"] = time.perf_counter() - t0
        names = names or [b.name for b in bounds]
        row["best"] = max(b.energy_j for b in bounds) / 1e3
        if args.fair:
            p = plan(sc, PlanParams(n_uavs=params.n_uavs, method="fair"), seed=seed)
            row["fair"] = p.max_energy_j / 1e3
            row["gap %"] = 100.0 * (row["fair"] / row["best"] - 1.0)
        rows.append(row)
    cols = [*names, "best", *(["fair", "gap %"] if args.fair else []), "time s"]
    width = [max(8, len(c)) for c in cols]
    print(f"{args.targets} targets, {args.groups} groups: bounds in kJ")
    print("seed " + " ".join(f"{c:>{w}}" for c, w in zip(cols, width, strict=True)))
    for seed, row in enumerate(rows):
        cells = [
            f"{row[c]:>{w}.{3 if c == 'time s' else 1}f}"
            for c, w in zip(cols, width, strict=True)
        ]
        print(f"{seed:>4} " + " ".join(cells))
    mean = {c: float(np.mean([r[c] for r in rows])) for c in cols}
    print(
        "mean "
        + " ".join(
            f"{mean[c]:>{w}.{3 if c == 'time s' else 1}f}"
            for c, w in zip(cols, width, strict=True)
        )
    )
    wins = {c: sum(abs(r[c] - r["best"]) < 1e-9 for r in rows) for c in names}
    print(
        "best "
        + " ".join(
            f"{wins[c]:>{w}d}" for c, w in zip(names, width[: len(names)], strict=True)
        )
    )


if __name__ == "__main__":
    main()

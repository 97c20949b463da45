"""How long timing a held fleet's returns takes, and what it gives.

    .venv/bin/python scripts/measure_returns.py [--sizes 12,30,60,120,240] [--seeds 3]

Per fleet size and seed, the vehicles are held 100-1 500 m from home at
random bearings, on the two layers of the default 120 m ceiling (100 and
110 m), at least the minimum separation apart, and launch from the default
5 m grid; :func:`planner.returns.schedule_returns` times their RTLs with
``gcs plan``'s default speeds and landing (10 m/s, 5 m/s up, 3 m/s down,
0.5 m/s below 10 m, a 5 s loiter). One row
per size (means over the seeds): the CPU seconds it took, the last delay and
the last landing (s after the hold), the closest approach of the timed
returns and of the same returns all at once (m), and the pairs left under
the minimum.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from planner.returns import return_trajectory, schedule_returns
from planner.separation import SafetyParams, fleet_closest, launch_grid
from planner.timing import Timing
from planner.types import PlanParams

_P = PlanParams()
TIMING = Timing(
    speed_m_s=_P.speed_m_s,
    hover_s=_P.hover_s,
    climb_m_s=_P.climb_m_s,
    descent_m_s=_P.descent_m_s,
    vehicles=(),
    spread_s=(),
    land_speed_m_s=_P.land_speed_m_s,
    land_alt_low_m=_P.land_alt_low_m,
    rtl_loiter_s=_P.rtl_loiter_s,
)
"""The speeds and landing ``gcs plan`` plans with by default."""


def held_fleet(
    n: int, seed: int, min_m: float
) -> dict[int, tuple[float, float, float]]:
    rng = np.random.default_rng(seed)
    out: dict[int, tuple[float, float, float]] = {}
    while len(out) < n:
        r, a = rng.uniform(100, 1500), rng.uniform(0, 2 * math.pi)
        p = (r * math.cos(a), r * math.sin(a), 100.0 + 10.0 * (len(out) % 2))
        if all(math.dist(p, q) >= min_m for q in out.values()):
            out[len(out) + 1] = p
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--sizes", default="12,30,60,120,240")
    ap.add_argument("--seeds", type=int, default=3)
    args = ap.parse_args()
    try:
        sizes = [int(x) for x in args.sizes.split(",")]
    except ValueError:
        ap.error(f"--sizes: {args.sizes!r} is not a comma-separated list of counts")
    if min(sizes) < 1 or args.seeds < 1:
        ap.error("--sizes and --seeds must be >= 1")
    params = SafetyParams()
    sep = params.min_separation_m
    print(
        f"{'vehicles':>8}  {'cpu s':>6}  {'last delay s':>12}  {'all down s':>10}  "
        f"{'closest m':>9}  {'at once m':>9}  {'under min':>9}"
    )
    for n in sizes:
        rows = []
        for seed in range(args.seeds):
            starts = held_fleet(n, seed, sep + 0.5)
            g = launch_grid(n, params.launch_spacing_m)
            launch = {s: (float(g[s - 1, 0]), float(g[s - 1, 1]), 0.0) for s in starts}
            t0 = time.process_time()
            r = schedule_returns(starts, launch, TIMING, params)
            cpu = time.process_time() - t0
            at_once = fleet_closest(
                [return_trajectory(s, starts[s], launch[s], TIMING) for s in starts]
            )
            rows.append(
                (
                    cpu,
                    max(r.delays_s.values()),
                    r.end_s,
                    r.closest.distance_m if r.closest else math.inf,
                    at_once[0].distance_m if at_once else math.inf,
                    len(r.conflicts),
                )
            )
        m = np.mean(np.array(rows), axis=0)
        print(
            f"{n:>8}  {m[0]:>6.2f}  {m[1]:>12.0f}  {m[2]:>10.0f}  {m[3]:>9.1f}  "
            f"{m[4]:>9.1f}  {m[5]:>9.1f}"
        )


if __name__ == "__main__":
    main()

"""Does recombining fair's routes beat fair? A route pool solved as set partitioning.

    .venv/bin/python scripts/route_pool.py [--targets 60] [--groups 4]
        [--seeds 10] [--searches 5] [--rounds 300]

For each paper-style scenario it runs ``--searches`` independent ``fair``
searches (:func:`planner.fair.fair_routes` from the TDCA start, each with its
own seed, ``--rounds`` rounds) and keeps every route any local optimum held
(per target set, the cheapest order seen). Then it picks ``--groups`` routes
from that pool that cover every target exactly once with the smallest
maximum cost: a bisection over the pool's costs, each step an exact-cover
MIP (HiGHS through :func:`scipy.optimize.milp`). Costs are on fair's routing
metric (the triple transport distance, a lower bound of each group's real
maximum), in kJ. If the set-partitioning optimum equals the best single
search, routes from different local optima do not recombine into anything
better. A research script: it reaches into ``planner.fair``'s private
search class on purpose.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Sequence

import numpy as np
from scipy.optimize import Bounds, LinearConstraint, milp
from scipy.sparse import csr_matrix

from planner import fair
from planner.scenario_gen import paper_scenario
from planner.solve import _bearing, _prepare
from planner.tdca import tdca
from planner.types import EnergyModel, FloatArray, PlanParams

Pool = dict[frozenset[int], float]


def _pooled(
    d: FloatArray, energy: EnergyModel, start: list[list[int]], seed: int, rounds: int,
    pool: Pool,
) -> float:  # fmt: skip
    """One fair search (:func:`planner.fair.fair_routes`); every route it held goes
    into ``pool``; returns its best maximum on the metric."""
    s = fair._Search(d, energy, [])  # for its cost function only

    def add(routes: Sequence[Sequence[int]]) -> None:
        for r in routes:
            if r:
                key, cost = frozenset(r), s.cost(r)
                pool[key] = min(pool.get(key, np.inf), cost)

    found = fair.fair_routes(
        d, energy, start, np.random.default_rng([seed, 7]), max_rounds=rounds,
        on_local_optimum=add,
    )  # fmt: skip
    return max(s.cost(r) for r in found.routes)


def _cover(keys: list[frozenset[int]], m: int, n_groups: int) -> bool:
    """Can at most ``n_groups`` of these target sets partition ``0..m-1``?"""
    if not keys:
        return False
    rows = [i for j, k in enumerate(keys) for i in k]
    cols = [j for j, k in enumerate(keys) for _ in k]
    a = csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(m, len(keys)))
    res = milp(
        np.zeros(len(keys)),
        constraints=[
            LinearConstraint(a, 1, 1),
            LinearConstraint(np.ones((1, len(keys))), 1, n_groups),
        ],
        integrality=np.ones(len(keys)),
        bounds=Bounds(0, 1),
        options={"time_limit": 120},
    )
    return bool(res.status == 0)


def _min_max_partition(pool: Pool, m: int, n_groups: int, upper: float) -> float:
    """Smallest pool cost ``z`` such that routes costing <= z partition the targets."""
    costs = np.unique([c for c in pool.values() if c <= upper + 1e-6])
    lo, hi = 0, len(costs) - 1  # costs[hi] is feasible: the best search's routes
    while lo < hi:
        mid = (lo + hi) // 2
        keys = [k for k, c in pool.items() if c <= costs[mid] + 1e-9]
        if _cover(keys, m, n_groups):
            hi = mid
        else:
            lo = mid + 1
    return float(costs[hi])


def main() -> None:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--targets", type=int, default=60)
    ap.add_argument("--groups", type=int, default=4)
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--searches", type=int, default=5)
    ap.add_argument("--rounds", type=int, default=300)
    args = ap.parse_args()
    if min(args.targets, args.groups, args.seeds, args.searches) < 1 or args.rounds < 0:
        ap.error("--targets, --groups, --seeds, --searches >= 1 and --rounds >= 0")
    m, params = args.targets, PlanParams(n_uavs=3 * args.groups)
    print(
        f"{m} targets, {args.groups} groups, {args.searches} searches x "
        f"{args.rounds} rounds; routing-metric max in kJ"
    )
    print(f"{'seed':>4} {'search':>8} {'pool SP':>8} {'routes':>7} {'s':>6}")
    rows = []
    for seed in range(args.seeds):
        t0 = time.perf_counter()
        ctx, _ = _prepare(paper_scenario(m, seed=seed), params, seed)
        d = fair.triple_matrix(ctx.anchors_xy, np.zeros(m))
        tours = tdca(ctx.centroids, args.groups, params.energy, christofides_limit=40)
        start = sorted(
            (list(t.target_order) for t in tours),
            key=lambda o: _bearing(ctx.centroids, o),
        )
        pool: Pool = {}
        best = min(
            _pooled(d, params.energy, start, 1000 * seed + k, args.rounds, pool)
            for k in range(args.searches)
        )
        sp = _min_max_partition(pool, m, args.groups, best)
        rows.append((best, sp))
        print(
            f"{seed:>4} {best / 1e3:>8.2f} {sp / 1e3:>8.2f} {len(pool):>7} "
            f"{time.perf_counter() - t0:>6.1f}",
            flush=True,
        )
    mean = np.mean(rows, axis=0) / 1e3
    print(f"{'mean':>4} {mean[0]:>8.2f} {mean[1]:>8.2f}")


if __name__ == "__main__":
    main()

"""Does recombining fair's routes beat fair? A route pool solved as set partitioning.

    .venv/bin/python scripts/route_pool.py [--targets 60] [--groups 4]
        [--seeds 10] [--searches 5] [--rounds 300]

For each paper-style scenario it runs ``--searches`` independent ``fair``
searches (the ruin-and-recreate loop of :mod:`planner.fair`, each with its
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

import numpy as np
from scipy.optimize import Bounds, LinearConstraint, milp
from scipy.sparse import csr_matrix

from planner import fair
from planner.scenario_gen import paper_scenario
from planner.solve import _bearing, _prepare
from planner.tdca import tdca
from planner.types import EnergyModel, FloatArray, PlanParams

Pool = dict[frozenset[int], float]


def _search(
    d: FloatArray,
    energy: EnergyModel,
    start: list[list[int]],
    rng: np.random.Generator,
    rounds: int,
    pool: Pool,
) -> float:
    """fair's loop (local search, ruin and recreate, annealing), pooling routes."""
    s = fair._Search(d, energy, start)

    def add() -> None:
        for r in s.routes:
            if r:
                key, cost = frozenset(r), s.cost(r)
                pool[key] = min(pool.get(key, np.inf), cost)

    s.local_search(None)
    add()
    best = current = s.objective()
    current_routes = [list(r) for r in s.routes]
    size = max(2, min(25, round(0.35 * (len(d) - 1))))
    for k in range(rounds):
        s.ruin_recreate(rng, size)
        s.local_search(None)
        add()
        obj = s.objective()
        temperature = best[0] * 0.01 * 0.05 ** (k / rounds)
        best = min(best, obj)
        if obj < current or obj[0] < current[0] - temperature * np.log(
            max(float(rng.random()), 1e-300)
        ):
            current, current_routes = obj, [list(r) for r in s.routes]
        else:
            s.routes = [list(r) for r in current_routes]
            s.costs = [s.cost(r) for r in s.routes]
    return best[0]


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
            _search(
                d,
                params.energy,
                start,
                np.random.default_rng([seed, k]),
                args.rounds,
                pool,
            )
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

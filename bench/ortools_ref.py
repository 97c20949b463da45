"""The OR-Tools reference: min-max routing on the target centroids + the two-step greedy.

A yardstick that is not ours. Subproblem 1 is handed to
OR-Tools' vehicle routing solver: node 0 is home, nodes 1..M the targets'
anchor centroids, one vehicle per group. An ``Energy`` dimension accumulates
``e_mo * d(i, j) + e_p`` per visited city (deci-joules, integers), so a
vehicle's cumulative value at its end is its group's cost ``W_g``; a global
span cost on that dimension (coefficient 100, as in peers.md §7) makes the
objective min-max, and the arc cost (the same transit) breaks ties towards
short routes. Search: PARALLEL_CHEAPEST_INSERTION first solution, then guided
local search.

Span cost alone leaves OR-Tools on a min-max plateau (two equally loaded
vehicles, the others idle: moving a city off one of them does not lower the
maximum), so the time limit is split into about five solves with a hard cap
on every group's cost, bisected between a lower bound and the best maximum
found so far (cities may be dropped at a prohibitive penalty, so a capped
search always has a solution to improve; one that still drops a city means
the cap was not met and raises the lower end); the time left then goes to guided local search from
the best routes found, capped at their maximum. The whole search stays within
``time_limit_s`` (plus model builds). Subproblem 2 is the paper's two-step greedy
(Algs. 3-4, through :func:`planner.solve.plan_from_tours`).

Guided local search with a time limit is not reproducible to the bit between
runs or machines; sweeps that must be identical leave this method out.
"""

from __future__ import annotations

import dataclasses
import time
from typing import Any

import numpy as np

from planner.solve import plan, plan_from_tours
from planner.types import EnergyModel, FloatArray, GroupTour, Plan, PlanParams, Scenario

__all__ = ["ortools_plan", "ortools_tours"]

_SCALE = 10.0  # integer units of the Energy dimension per joule
_SPAN_COEFFICIENT = 100
_ROUNDS = 5  # capacity-bisection rounds the time limit is split into


def ortools_tours(
    centroids_xy: FloatArray,
    n_groups: int,
    energy: EnergyModel,
    *,
    time_limit_s: float,
) -> tuple[GroupTour, ...]:
    """Min-max group tours from OR-Tools routing (see the module docstring).

    Parameters
    ----------
    centroids_xy
        ``(M, 2)`` cities, metres east/north of home.
    n_groups
        N', one routing vehicle per group.
    energy
        e_mo and e_p for the group cost.
    time_limit_s
        Wall-time limit of the guided local search, seconds (>= 1 recommended).
    """
    from ortools.constraint_solver import (
        pywrapcp,
        routing_enums_pb2,
    )

    xy = np.asarray(centroids_xy, dtype=np.float64).reshape(-1, 2)
    m = len(xy)
    if m == 0:
        return tuple(GroupTour(group=g, target_order=()) for g in range(n_groups))
    nodes = np.vstack([np.zeros((1, 2)), xy])
    d = np.linalg.norm(nodes[:, None, :] - nodes[None, :, :], axis=-1)
    visit = np.full(m + 1, energy.measure_j)
    visit[0] = 0.0
    transit = np.rint(_SCALE * (energy.move_j_per_m * d + visit[None, :])).astype(
        np.int64
    )
    table = transit.tolist()

    # Capacity bisection between a lower bound and the best maximum found.
    # Valid lower bounds on the max group cost: the farthest city's round trip,
    # and the cheapest arrival at every city shared by N' groups.
    lo = max(
        float((transit[0, 1:] + transit[1:, 0]).max()),
        float(transit.min(axis=0)[1:].sum()) / n_groups,
    )
    hi = float(transit.sum()) + 1.0  # no cap: span cost alone
    round_s = max(0.25, time_limit_s / _ROUNDS)
    deadline = time.monotonic() + time_limit_s
    best: list[tuple[int, ...]] | None = None
    cap = hi
    while True:
        left = deadline - time.monotonic()
        if best is not None and (left <= 0.05 or hi - lo <= 0.005 * hi):
            break
        found = _solve_capped(
            pywrapcp, routing_enums_pb2, table, m, n_groups, int(cap),
            max(0.05, min(round_s, left)) if best is not None else round_s,
        )  # fmt: skip
        if found is None:
            if best is None:
                raise RuntimeError("OR-Tools found no solution without a cap")
            lo = cap
        else:
            routes, worst = found
            if best is None or worst < hi:
                best, hi = routes, float(worst)
        cap = (lo + hi) / 2.0
    left = deadline - time.monotonic()
    if left > 0.05 and best is not None:
        # the rest of the time: guided local search from the best routes
        found = _solve_capped(
            pywrapcp, routing_enums_pb2, table, m, n_groups, int(hi), left, best
        )
        if found is not None and found[1] <= hi:
            best = found[0]
    assert best is not None
    tours = best
    busy = [t for t in tours if t]
    busy += [()] * (n_groups - len(busy))
    return tuple(GroupTour(group=g, target_order=t) for g, t in enumerate(busy))


def _solve_capped(
    pywrapcp: Any,
    enums: Any,
    table: list[list[int]],
    m: int,
    n_groups: int,
    cap: int,
    limit_s: float,
    start: list[tuple[int, ...]] | None = None,
) -> tuple[list[tuple[int, ...]], int] | None:
    """One OR-Tools solve with every group's cost capped; routes and max, or None.

    ``start`` (routes of cities 0..M-1) seeds the search instead of the
    first-solution heuristic; it must meet the cap.
    """
    manager = pywrapcp.RoutingIndexManager(m + 1, n_groups, 0)
    routing = pywrapcp.RoutingModel(manager)
    cb = routing.RegisterTransitMatrix(table)
    routing.SetArcCostEvaluatorOfAllVehicles(cb)
    routing.AddDimension(cb, 0, cap, True, "Energy")
    dim = routing.GetDimensionOrDie("Energy")
    dim.SetGlobalSpanCostCoefficient(_SPAN_COEFFICIENT)
    # Under a tight cap the first-solution heuristic alone often fails; letting
    # cities be dropped at a prohibitive penalty keeps a solution to improve,
    # and a solution that still drops a city counts as "cap not met".
    penalty = _SPAN_COEFFICIENT * (sum(map(sum, table)) + 1)
    for node in range(1, m + 1):
        routing.AddDisjunction([manager.NodeToIndex(node)], penalty)
    prm = pywrapcp.DefaultRoutingSearchParameters()
    prm.first_solution_strategy = (
        enums.FirstSolutionStrategy.PARALLEL_CHEAPEST_INSERTION
    )
    prm.local_search_metaheuristic = enums.LocalSearchMetaheuristic.GUIDED_LOCAL_SEARCH
    prm.time_limit.FromMilliseconds(max(1, round(1000 * limit_s)))
    if start is None:
        solution = routing.SolveWithParameters(prm)
    else:
        routing.CloseModelWithParameters(prm)
        initial = routing.ReadAssignmentFromRoutes(
            [[c + 1 for c in r] for r in start], True
        )
        if initial is None:
            return None
        solution = routing.SolveFromAssignmentWithParameters(initial, prm)
    if solution is None:
        return None
    for node in range(1, m + 1):
        index = manager.NodeToIndex(node)
        if solution.Value(routing.NextVar(index)) == index:
            return None  # a city was dropped: the cap was not met
    tours: list[tuple[int, ...]] = []
    worst = 0
    for v in range(n_groups):
        index = routing.Start(v)
        order: list[int] = []
        while not routing.IsEnd(index):
            node = manager.IndexToNode(index)
            if node != 0:
                order.append(node - 1)
            index = solution.Value(routing.NextVar(index))
        worst = max(worst, int(solution.Value(dim.CumulVar(routing.End(v)))))
        tours.append(tuple(order))
    return tours, worst


def ortools_plan(
    scenario: Scenario, params: PlanParams, *, seed: int, time_limit_s: float
) -> tuple[Plan, float]:
    """The OR-Tools reference plan and its solve time (seconds).

    The cities are the anchor centroids :func:`planner.solve.plan` would route
    for this scenario and seed (read off a TDCA plan: given or random anchors
    are the same for every method, and a circle's centroid is its target); the
    routes become a plan through :func:`planner.solve.plan_from_tours` with the
    two-step greedy. The time returned covers the OR-Tools search and building
    the plan, not the TDCA plan used to read the centroids.
    """
    minmax = dataclasses.replace(params, method="tdca")
    base = plan(scenario, minmax, seed=seed)
    started = time.perf_counter()
    centroids = np.asarray(base.anchors_enu[:, :, :2]).mean(axis=1)
    tours = ortools_tours(
        centroids, params.n_groups, params.energy, time_limit_s=time_limit_s
    )
    result = plan_from_tours(scenario, minmax, tours, seed=seed)
    return result, time.perf_counter() - started

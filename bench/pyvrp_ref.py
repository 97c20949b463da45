"""The PyVRP reference: min-max routing by a bisected cap on the route cost.

A second yardstick that is not ours, beside :mod:`bench.ortools_ref`. PyVRP
(0.14: an iterated local search with late-acceptance hill climbing; its
earlier releases were a hybrid genetic search) minimises the total route
cost, not the largest, so the min-max group cost is found by bisection on a
cap: node 0 is home, nodes 1..M the targets, one vehicle per group, and the
arc ``i -> j`` costs ``e_mo * d(i, j) + e_p`` for a city ``j`` (deci-joules,
integers: PyVRP takes integer matrices), so a route's distance is its group's
cost ``W_g``. Each round solves min total cost with every vehicle's
``max_distance`` set to the cap and keeps the solution if it is feasible
(every route within the cap); the cap is bisected between a lower bound and
the best maximum found so far, a feasible round lowering the upper end to its
own maximum and an infeasible one raising the lower end. The first round has
no cap. Each later round starts from the best routes found, which the tighter
cap makes infeasible, so PyVRP's penalties pull them in.

Two problems, two references (:func:`pyvrp_plan`'s ``on``):

- ``"centroids"`` (method ``pyvrp``): ``d`` between the anchor centroids, the
  paper's Subproblem 1 as OR-Tools gets it, then the paper's two-step greedy
  (Algs. 3-4, through :func:`planner.solve.plan_from_tours`).
- ``"triples"`` (method ``pyvrp-triples``): ``d`` is the distance between
  anchor triples that ``fair`` routes on
  (:func:`planner.solve.fair_distances`), then ``fair``'s exact allocation and
  finishing phase. This is ``fair``'s own problem solved by another search,
  so given a long budget it tells how far ``fair``'s plans are from the best
  known ones.

The bisection ends when the interval is within 0.2 % of the best maximum,
after :data:`ROUNDS` rounds, or when the time is up. Budget: ``iterations``
per solve, ``time_limit_s`` for the whole search (each round gets an even
share of the time left over the rounds left; time left after the bisection
ends goes to one last round capped just below the best maximum), or both (a
round stops at whichever comes first). With iterations alone the result is a
function of the costs and ``seed``; a time limit makes it depend on the
machine, like the OR-Tools reference. The time limit covers the solves, not
building PyVRP's data.
"""

from __future__ import annotations

import dataclasses
import math
import time
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from planner.fair import DENSE_LIMIT
from planner.solve import fair_distances, plan, plan_from_tours
from planner.types import EnergyModel, FloatArray, GroupTour, Plan, PlanParams, Scenario

__all__ = [
    "PYVRP_ON",
    "ROUNDS",
    "CapRound",
    "CapSearch",
    "cap_search",
    "pyvrp_plan",
    "pyvrp_search",
    "pyvrp_tours",
    "triple_costs",
]

SCALE = 10.0  # integer units of the route cost per joule (deci-joules)
# Bisection rounds at most (at 30 s, seed 0, 60 and 120 targets converged after 10).
ROUNDS = 12
_TOLERANCE = 0.002  # converged once the cap's interval is within 0.2 % of the best max
_MIN_ROUND_S = 0.05  # the shortest solve started: less time left ends the search


@dataclass(frozen=True, slots=True, kw_only=True)
class CapRound:
    """One solve: its cap (``None``: uncapped) and the max route cost it found.

    ``worst`` is ``None`` when PyVRP found no solution within the cap. Costs
    are integers, :data:`SCALE` per joule.
    """

    cap: int | None
    worst: int | None
    iterations: int

    def __post_init__(self) -> None:
        if self.cap is not None and self.worst is not None and self.worst > self.cap:
            raise ValueError(f"a feasible round's max {self.worst} exceeds its cap")
        if self.iterations < 0:
            raise ValueError(f"iterations {self.iterations} < 0")


@dataclass(frozen=True, slots=True, kw_only=True)
class CapSearch:
    """The bisection's result: group tours, their max cost and every round."""

    tours: tuple[GroupTour, ...]
    worst: int
    lower_bound: int
    rounds: tuple[CapRound, ...]

    def __post_init__(self) -> None:
        found = [r.worst for r in self.rounds if r.worst is not None]
        if not found or self.worst != min(found):
            raise ValueError("the search keeps the best feasible round's routes")


def _arc_costs(d: FloatArray, energy: EnergyModel) -> npt.NDArray[np.int64]:
    """Integer arc costs ``SCALE * (e_mo * d(i, j) + e_p [j is a city])`` for
    distances ``d`` with home first."""
    visit = np.full(len(d), energy.measure_j)
    visit[0] = 0.0
    cost: npt.NDArray[np.int64] = np.rint(
        SCALE * (energy.move_j_per_m * d + visit[None, :])
    ).astype(np.int64)
    np.fill_diagonal(cost, 0)  # PyVRP wants zero self loops
    return cost


def _transit(xy: FloatArray, energy: EnergyModel) -> npt.NDArray[np.int64]:
    """Integer arc costs between home and the centroids ``xy``."""
    nodes = np.vstack([np.zeros((1, 2)), xy])
    return _arc_costs(
        np.linalg.norm(nodes[:, None, :] - nodes[None, :, :], axis=-1), energy
    )


def triple_costs(d: FloatArray, energy: EnergyModel) -> npt.NDArray[np.int64]:
    """Integer arc costs on ``fair``'s distances ``d`` ((M+1, M+1), home last,
    :func:`planner.solve.fair_distances`), home first as :func:`cap_search` wants."""
    m = len(d) - 1
    order = np.r_[m, np.arange(m)]
    return _arc_costs(d[np.ix_(order, order)], energy)


def pyvrp_search(
    centroids_xy: FloatArray,
    n_groups: int,
    energy: EnergyModel,
    *,
    seed: int,
    time_limit_s: float | None = None,
    iterations: int | None = None,
) -> CapSearch:
    """Min-max group tours on the centroids by a bisected cap (module docstring).

    Parameters
    ----------
    centroids_xy
        ``(M, 2)`` cities, metres east/north of home.
    n_groups
        N', one vehicle per group.
    energy
        e_mo and e_p for the group cost.
    seed, time_limit_s, iterations
        As :func:`cap_search`.
    """
    xy = np.asarray(centroids_xy, dtype=np.float64).reshape(-1, 2)
    return cap_search(
        _transit(xy, energy),
        n_groups,
        seed=seed,
        time_limit_s=time_limit_s,
        iterations=iterations,
    )


def cap_search(
    cost: npt.NDArray[np.int64],
    n_groups: int,
    *,
    seed: int,
    time_limit_s: float | None = None,
    iterations: int | None = None,
) -> CapSearch:
    """Min-max group tours for integer arc costs by a bisected cap.

    Parameters
    ----------
    cost
        ``(M+1, M+1)`` integer arc costs, home first, zero diagonal
        (:func:`triple_costs`, or the centroids' through :func:`pyvrp_search`).
    n_groups
        N', one vehicle per group.
    seed
        PyVRP's seed (round ``k`` uses ``seed + k``).
    time_limit_s
        Wall seconds for the whole search, or ``None``.
    iterations
        Iterations of each solve, or ``None``; at least one budget is needed.
    """
    import pyvrp
    from pyvrp.exceptions import PenaltyBoundWarning
    from pyvrp.stop import MaxIterations, MaxRuntime, MultipleCriteria

    if time_limit_s is None and iterations is None:
        raise ValueError("give time_limit_s, iterations or both")
    if (time_limit_s is not None and not time_limit_s > 0) or (
        iterations is not None and iterations < 1
    ):
        raise ValueError(f"budgets must be > 0: {time_limit_s=}, {iterations=}")
    if n_groups < 1 or seed < 0:
        raise ValueError(f"need n_groups >= 1 and seed >= 0: {n_groups=}, {seed=}")
    m = len(cost) - 1
    if cost.shape != (m + 1, m + 1) or m < 0:
        raise ValueError(f"cost must be a square matrix with home, got {cost.shape}")
    if m == 0:
        empty = tuple(GroupTour(group=g, target_order=()) for g in range(n_groups))
        return CapSearch(
            tours=empty,
            worst=0,
            lower_bound=0,
            rounds=(CapRound(cap=None, worst=0, iterations=0),),
        )
    # Valid lower bounds on the max group cost: the farthest city's round trip,
    # and the cheapest arrival at every city shared by N' groups.
    inbound = np.where(np.eye(m + 1, dtype=bool), np.iinfo(np.int64).max, cost)
    bound = int(
        max(
            int((cost[0, 1:] + cost[1:, 0]).max()),
            -(-int(inbound.min(axis=0)[1:].sum()) // n_groups),
        )
    )
    # PyVRP's stubs spell a matrix ``np.ndarray[int]``, which no numpy type matches
    distances: list[Any] = [cost]
    durations: list[Any] = [np.zeros_like(cost)]
    base = pyvrp.ProblemData(
        # PyVRP searches on the matrices; coordinates only label the locations
        locations=[pyvrp.Location(x=0, y=0) for _ in range(m + 1)],
        clients=[pyvrp.Client(location=i) for i in range(1, m + 1)],
        depots=[pyvrp.Depot(location=0)],
        vehicle_types=[pyvrp.VehicleType(num_available=n_groups)],
        distance_matrices=distances,
        duration_matrices=durations,
    )
    deadline = None if time_limit_s is None else time.monotonic() + time_limit_s
    lo, hi = bound, None  # the cap's interval; hi: the best max found
    best: list[list[int]] | None = None
    rounds: list[CapRound] = []
    polish = False
    while True:
        left = math.inf if deadline is None else deadline - time.monotonic()
        if best is not None and left <= _MIN_ROUND_S:
            break
        cap = None if hi is None else (lo + hi) // 2
        share = left / max(1, ROUNDS - len(rounds))
        if hi is not None and (hi - lo <= _TOLERANCE * hi or len(rounds) >= ROUNDS):
            if polish or deadline is None or hi <= bound:
                break
            # converged with time left: all of it on beating the best max
            cap, share, polish = hi - 1, left, True
        criteria: list[MaxIterations | MaxRuntime] = []
        if iterations is not None:
            criteria.append(MaxIterations(iterations))
        if deadline is not None:
            # an even share of the time left (the first round always runs)
            criteria.append(MaxRuntime(max(_MIN_ROUND_S, share)))
        kind = base.vehicle_types()[0]
        data = base.replace(
            vehicle_types=[kind if cap is None else kind.replace(max_distance=cap)]
        )
        start = None if best is None else pyvrp.Solution(data, best)
        with warnings.catch_warnings():
            # A cap below the optimum has no feasible solution, and PyVRP warns
            # that its penalties hit their ceiling: expected while bisecting.
            warnings.simplefilter("ignore", PenaltyBoundWarning)
            result = pyvrp.solve(
                data,
                MultipleCriteria(list(criteria)),
                seed=seed + len(rounds),
                collect_stats=False,
                display=False,
                initial_solution=start,
            )
        solution = result.best
        if solution.is_feasible() and solution.is_complete():
            routes = [[a.idx for a in r if a.is_client()] for r in solution.routes()]
            worst = max(r.distance() for r in solution.routes())
            rounds.append(
                CapRound(cap=cap, worst=worst, iterations=result.num_iterations)
            )
            if hi is None or worst < hi:
                best, hi = routes, worst
        else:
            if cap is None:
                raise RuntimeError("PyVRP found no solution without a cap")
            rounds.append(
                CapRound(cap=cap, worst=None, iterations=result.num_iterations)
            )
            lo = max(lo, cap + 1)
    assert best is not None
    assert hi is not None
    busy = [tuple(r) for r in best if r]
    busy += [()] * (n_groups - len(busy))
    tours = tuple(GroupTour(group=g, target_order=t) for g, t in enumerate(busy))
    return CapSearch(tours=tours, worst=hi, lower_bound=bound, rounds=tuple(rounds))


def pyvrp_tours(
    centroids_xy: FloatArray,
    n_groups: int,
    energy: EnergyModel,
    *,
    seed: int,
    time_limit_s: float | None = None,
    iterations: int | None = None,
) -> tuple[GroupTour, ...]:
    """Min-max group tours from PyVRP: :func:`pyvrp_search`'s tours."""
    return pyvrp_search(
        centroids_xy,
        n_groups,
        energy,
        seed=seed,
        time_limit_s=time_limit_s,
        iterations=iterations,
    ).tours


PYVRP_ON = ("centroids", "triples")
"""What :func:`pyvrp_plan` routes on (the module docstring)."""


def pyvrp_plan(
    scenario: Scenario,
    params: PlanParams,
    *,
    seed: int,
    time_limit_s: float | None = None,
    iterations: int | None = None,
    on: str = "centroids",
) -> tuple[Plan, float]:
    """The PyVRP reference plan and its solve time (seconds).

    ``on="centroids"``, as :func:`bench.ortools_ref.ortools_plan`: the cities
    are the anchor centroids :func:`planner.solve.plan` would route for this
    scenario and seed (read off a TDCA plan), the routes become a plan through
    :func:`planner.solve.plan_from_tours` with the two-step greedy, and the
    time returned covers the search and building the plan, not the TDCA plan.
    ``on="triples"``: ``fair``'s distances and ``fair``'s allocation and
    finishing phase (the module docstring); the time covers the distances,
    the search and building the plan.
    """
    if on not in PYVRP_ON:
        raise ValueError(f"on={on!r}: one of {', '.join(PYVRP_ON)}")
    if on == "triples":
        fair = dataclasses.replace(params, method="fair")
        started = time.perf_counter()
        d = fair_distances(scenario, fair, seed=seed)
        if not isinstance(d, np.ndarray):
            raise ValueError(
                f"{len(scenario.targets)} targets: PyVRP needs a dense matrix "
                f"(at most {DENSE_LIMIT} targets)"
            )
        found = cap_search(
            triple_costs(d, params.energy),
            params.n_groups,
            seed=seed,
            time_limit_s=time_limit_s,
            iterations=iterations,
        )
        result = plan_from_tours(scenario, fair, found.tours, seed=seed)
        return result, time.perf_counter() - started
    minmax = dataclasses.replace(params, method="tdca")
    base = plan(scenario, minmax, seed=seed)
    started = time.perf_counter()
    centroids = np.asarray(base.anchors_enu[:, :, :2]).mean(axis=1)
    tours = pyvrp_tours(
        centroids,
        params.n_groups,
        params.energy,
        seed=seed,
        time_limit_s=time_limit_s,
        iterations=iterations,
    )
    result = plan_from_tours(scenario, minmax, tours, seed=seed)
    return result, time.perf_counter() - started

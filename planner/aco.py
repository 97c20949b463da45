"""Subproblem 1 by ant colony optimisation (the paper's ACO-Rand comparator, Sec. VII-A).

The paper names ACO for the min-max MTSP without giving its details; this is a
standard min-max variant, written down so the comparison can be reproduced:

- Construction: every ant builds all N' group routes at once. At each step
  the group whose cost so far (``e_mo * length + e_p * cities``, return leg
  home included) is smallest extends its route from its last city (or home)
  to an unvisited city ``j`` drawn with probability proportional to
  ``tau[i, j]^alpha * (1 / d[i, j])^beta`` (random-proportional rule). Growing
  the cheapest group first is what makes the construction min-max.
- Fitness: the largest group cost, as in the paper's objective.
- Pheromone: after each iteration every trail evaporates by ``evaporation``
  and the best-so-far solution (elitist) and the iteration's best deposit on
  the edges they use, home legs included, an amount inversely proportional
  to their fitness; trails are kept within ``[tau_min, tau_max]``
  (MAX-MIN ant system) so the colony does not stagnate.

Ants are vectorised with numpy: one step advances every ant. The pheromone
and distance matrices are dense, ``(M + 1)^2``, so the method is meant for
the paper's sizes, not for the 10 000-target scale run. The generator passed
in is the only source of randomness.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from planner.errors import InvalidScenarioError
from planner.types import EnergyModel, FloatArray, GroupTour

__all__ = ["ACOParams", "ACOResult", "aco", "aco_routing"]

IntArray = npt.NDArray[np.int64]


@dataclass(frozen=True, slots=True, kw_only=True)
class ACOParams:
    """Parameters of the ant colony (see the module docstring).

    Attributes
    ----------
    n_ants
        Ants per iteration (solutions built in parallel).
    n_iterations
        Iterations (colony generations) run.
    alpha
        Weight of the pheromone trail in the transition rule.
    beta
        Weight of the visibility ``1 / distance`` in the transition rule.
    evaporation
        Share of every trail that evaporates per iteration, in (0, 1].
    tau_ratio
        ``tau_min = tau_max * tau_ratio``: the MAX-MIN floor, in (0, 1).
    """

    n_ants: int = 16
    n_iterations: int = 120
    alpha: float = 1.0
    beta: float = 3.0
    evaporation: float = 0.1
    tau_ratio: float = 0.02

    def __post_init__(self) -> None:
        if self.n_ants < 1 or self.n_iterations < 0:
            raise InvalidScenarioError(
                f"ACO needs n_ants >= 1 and n_iterations >= 0, got "
                f"{self.n_ants} and {self.n_iterations}"
            )
        for name in ("alpha", "beta"):
            v = getattr(self, name)
            if not np.isfinite(v) or v < 0:
                raise InvalidScenarioError(f"ACO {name} must be >= 0, got {v}")
        if not 0 < self.evaporation <= 1:
            raise InvalidScenarioError(
                f"ACO evaporation must be in (0, 1], got {self.evaporation}"
            )
        if not 0 < self.tau_ratio < 1:
            raise InvalidScenarioError(
                f"ACO tau_ratio must be in (0, 1), got {self.tau_ratio}"
            )


@dataclass(frozen=True, slots=True, kw_only=True)
class ACOResult:
    """The best solution found: one city sequence per group, and its fitness."""

    routes: tuple[tuple[int, ...], ...]
    fitness_j: float
    iterations: int


def _construct(
    tau_w: FloatArray,
    d: FloatArray,
    n_ants: int,
    n_groups: int,
    energy: EnergyModel,
    rng: np.random.Generator,
) -> tuple[IntArray, IntArray, FloatArray]:
    """Build ``n_ants`` solutions.

    ``tau_w`` is the transition weight ``tau^alpha * eta^beta`` over nodes
    ``0..M`` (node ``M`` is home). Returns per ant and step the city chosen
    ``(A, M)`` and the group that took it ``(A, M)``, and the group costs
    ``(A, N')`` in joules.
    """
    m = len(d) - 1
    home = m
    ants = np.arange(n_ants)
    at = np.full((n_ants, n_groups), home, dtype=np.int64)  # last node per group
    length = np.zeros((n_ants, n_groups))
    count = np.zeros((n_ants, n_groups), dtype=np.int64)
    free = np.ones((n_ants, m), dtype=bool)
    cities = np.empty((n_ants, m), dtype=np.int64)
    groups = np.empty((n_ants, m), dtype=np.int64)
    for step in range(m):
        cost = energy.move_j_per_m * (length + d[at, home]) + energy.measure_j * count
        g = np.argmin(cost, axis=1)  # the cheapest group grows (ties: lowest index)
        here = at[ants, g]
        w = tau_w[here, :m] * free
        cum = np.cumsum(w, axis=1)
        total = cum[:, -1]
        pick = (rng.random(n_ants) * total)[:, None]
        nxt = np.minimum((cum <= pick).sum(axis=1), m - 1)
        # guard the measure-zero case of picking a visited city at a flat tail
        bad = ~free[ants, nxt]
        if bad.any():
            nxt[bad] = np.argmax(free[bad], axis=1)
        length[ants, g] += d[here, nxt]
        count[ants, g] += 1
        at[ants, g] = nxt
        free[ants, nxt] = False
        cities[:, step] = nxt
        groups[:, step] = g
    length += d[at, home] * (count > 0)
    costs: FloatArray = energy.move_j_per_m * length + energy.measure_j * count
    return cities, groups, costs


def _routes_of(
    cities: IntArray, groups: IntArray, n_groups: int
) -> tuple[tuple[int, ...], ...]:
    return tuple(tuple(int(c) for c in cities[groups == g]) for g in range(n_groups))


def _deposit(
    tau: FloatArray, routes: tuple[tuple[int, ...], ...], home: int, amount: float
) -> None:
    for route in routes:
        if not route:
            continue
        path = np.array([home, *route, home], dtype=np.int64)
        tau[path[:-1], path[1:]] += amount
        tau[path[1:], path[:-1]] += amount


def aco(
    centroids_xy: FloatArray,
    n_groups: int,
    energy: EnergyModel,
    rng: np.random.Generator,
    params: ACOParams | None = None,
) -> ACOResult:
    """Run the ant colony on ``(M, 2)`` cities around home (the origin).

    Parameters
    ----------
    centroids_xy
        City positions (the targets' anchor centroids), metres east/north of home.
    n_groups
        N', the number of UAV groups (routes).
    energy
        e_mo and e_p for the fitness (max group cost).
    rng
        The only source of randomness: same generator state, same result.
    params
        Colony parameters; the defaults when None.
    """
    prm = params if params is not None else ACOParams()
    if n_groups < 1:
        raise InvalidScenarioError(f"ACO needs at least one group, got {n_groups}")
    xy = np.asarray(centroids_xy, dtype=np.float64).reshape(-1, 2)
    m = len(xy)
    if m == 0:
        return ACOResult(routes=((),) * n_groups, fitness_j=0.0, iterations=0)
    nodes = np.vstack([xy, np.zeros((1, 2))])  # home is node M
    d = np.linalg.norm(nodes[:, None, :] - nodes[None, :, :], axis=-1)
    eta = 1.0 / np.maximum(d, 1e-3)  # coincident cities: large, finite visibility
    eta_b = eta**prm.beta

    # Initial trails at tau_max of a nearest-neighbour-like scale: the first
    # colony's best fitness sets it, as MMAS does with a greedy tour.
    tau_max = 1.0
    tau = np.full_like(d, tau_max)
    best: tuple[tuple[int, ...], ...] = ((),) * n_groups
    best_fit = np.inf
    for it in range(max(prm.n_iterations, 1)):
        cities, groups, costs = _construct(
            tau**prm.alpha * eta_b, d, prm.n_ants, n_groups, energy, rng
        )
        fit = costs.max(axis=1)
        k = int(np.argmin(fit))
        it_routes = _routes_of(cities[k], groups[k], n_groups)
        if fit[k] < best_fit:
            best, best_fit = it_routes, float(fit[k])
        if it == 0:
            # MMAS: tau_max = 1 / (rho * f_best); rescale to that (fitness in J)
            tau_max = 1.0 / (prm.evaporation * best_fit)
            tau = np.full_like(d, tau_max)
        if prm.n_iterations == 0:
            break
        tau *= 1.0 - prm.evaporation
        _deposit(tau, best, m, 1.0 / best_fit)
        _deposit(tau, it_routes, m, 1.0 / float(fit[k]))
        tau_max = 1.0 / (prm.evaporation * best_fit)
        np.clip(tau, tau_max * prm.tau_ratio, tau_max, out=tau)
    return ACOResult(
        routes=best, fitness_j=best_fit, iterations=max(prm.n_iterations, 0)
    )


def aco_routing(
    centroids_xy: FloatArray,
    n_groups: int,
    energy: EnergyModel,
    rng: np.random.Generator,
) -> tuple[GroupTour, ...]:
    """:data:`planner.routing.RoutingSolver` for ``--method aco`` / ``aco-rand``.

    The ant colony with its default :class:`ACOParams`; non-empty routes first.
    """
    found = aco(centroids_xy, n_groups, energy, rng)
    routes = [r for r in found.routes if r]
    routes += [()] * (n_groups - len(routes))
    return tuple(GroupTour(group=g, target_order=t) for g, t in enumerate(routes))

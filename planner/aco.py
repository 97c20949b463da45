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

Ants are vectorised with numpy: one step advances every ant. Up to
:data:`DENSE_LIMIT` cities the pheromone and distance matrices are dense,
``(M + 1)^2``, and every unvisited city is a candidate at every step. Above
it, the colony uses candidate lists, as MAX-MIN ant systems do on large
instances (Stuetzle and Hoos, 2000), and no ``(M, M)`` array is built:

- Each city keeps its :data:`CANDIDATES` nearest cities (a KD-tree); trails
  live only on these edges and on the home legs (``O(M k)`` memory, about
  20 MiB at 10 000 cities with the fallback's wider lists, where the dense
  matrices took over 4 GiB).
- A step from a city draws, by the same random-proportional rule, among its
  unvisited candidates; when all of them are visited it takes the nearest
  unvisited city (the best by visibility: edges off the lists carry no
  trail), searched among the city's :data:`_WIDE` nearest first (at 10 000
  cities and 80 groups, 15 % of the first iteration's ant steps end so). A
  step from home draws among all unvisited cities, on the home trails, as
  the dense colony does.
- Deposits on edges off the lists are dropped; evaporation and the MAX-MIN
  bounds apply to the stored trails. Distances are computed on demand, with
  the dense matrix's arithmetic.

The lists change the colony's results, not only its memory: forced onto 500
and 1 000 random cities (5 and 10 groups, 30 iterations, seeds 0-2), the
candidate-list colony's maxima were 15-22 % lower than the dense colony's
(fewer long jumps), in the same CPU time at 500 and half of it at 1 000.
The paper's sizes stay on the dense path, seed for seed.

The iteration budget bounds the run time, O(iterations x ants x M x k)
instead of O(iterations x ants x M^2), but a step is a few dozen numpy calls
over the ants: at 10 000 cities, 80 groups and the default 16 ants an
iteration takes about 2 s of CPU, so the default 120 take about 4 minutes
(about 6.5 at 20 000 cities).
The generator passed in is the only source of randomness.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
import numpy.typing as npt

from planner.errors import InvalidScenarioError
from planner.stop import StopCriterion
from planner.types import EnergyModel, FloatArray, GroupTour

__all__ = [
    "CANDIDATES",
    "DENSE_LIMIT",
    "ACOParams",
    "ACOResult",
    "aco",
    "aco_routing",
]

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
    """The best solution found: one city sequence per group, its fitness, the
    iterations run and whether the caller's stop criterion cut them short."""

    routes: tuple[tuple[int, ...], ...]
    fitness_j: float
    iterations: int
    stopped: bool = False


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


Construction = tuple[IntArray, IntArray, FloatArray]
"""Per ant: the city of each step, the group that took it, the group costs."""


class _Colony(Protocol):
    """The trails and the construction of one colony (dense or candidate lists)."""

    def reset(self, tau: float) -> None: ...
    def construct(
        self,
        alpha: float,
        n_ants: int,
        n_groups: int,
        energy: EnergyModel,
        rng: np.random.Generator,
    ) -> Construction: ...
    def evaporate(self, keep: float) -> None: ...
    def deposit(self, routes: tuple[tuple[int, ...], ...], amount: float) -> None: ...
    def clip(self, low: float, high: float) -> None: ...


class _DenseColony:
    """Dense ``(M + 1)^2`` distances and trails, home node ``M``."""

    def __init__(self, xy: FloatArray, beta: float) -> None:
        nodes = np.vstack([xy, np.zeros((1, 2))])
        self.d = np.linalg.norm(nodes[:, None, :] - nodes[None, :, :], axis=-1)
        eta = 1.0 / np.maximum(self.d, 1e-3)  # coincident cities: large, finite
        self.eta_b = eta**beta
        self.tau = np.full_like(self.d, 1.0)

    def reset(self, tau: float) -> None:
        self.tau = np.full_like(self.d, tau)

    def construct(
        self,
        alpha: float,
        n_ants: int,
        n_groups: int,
        energy: EnergyModel,
        rng: np.random.Generator,
    ) -> Construction:
        return _construct(
            self.tau**alpha * self.eta_b, self.d, n_ants, n_groups, energy, rng
        )

    def evaporate(self, keep: float) -> None:
        self.tau *= keep

    def deposit(self, routes: tuple[tuple[int, ...], ...], amount: float) -> None:
        _deposit(self.tau, routes, len(self.d) - 1, amount)

    def clip(self, low: float, high: float) -> None:
        np.clip(self.tau, low, high, out=self.tau)


CANDIDATES = 15
"""Nearest cities per city in a candidate list (above :data:`DENSE_LIMIT`)."""
DENSE_LIMIT = 2000
"""Up to this many cities the colony is dense (module docstring); above, it
works on candidate lists and builds no ``(M, M)`` array."""
_WIDE = 4 * CANDIDATES
"""Nearest cities per city searched first for the nearest unvisited one; only
when all of them are visited are all cities scanned."""


def _draw(weights: FloatArray, u: FloatArray, ok: npt.NDArray[np.bool_]) -> IntArray:
    """Random-proportional choice of a column per row; ``u`` uniform in [0, 1).

    ``weights`` are zero where ``ok`` is False; the measure-zero case of
    landing on such a column at a flat tail takes the first allowed one.
    """
    cum = np.cumsum(weights, axis=1)
    pick = (u * cum[:, -1])[:, None]
    col: IntArray = np.minimum((cum <= pick).sum(axis=1), weights.shape[1] - 1)
    rows = np.arange(len(col))
    bad = ~ok[rows, col]
    if bad.any():
        col[bad] = np.argmax(ok[bad], axis=1)
    return col


class _CandidateColony:
    """Trails on candidate lists and home legs; distances on demand (module docstring)."""

    def __init__(self, xy: FloatArray, beta: float) -> None:
        from scipy.spatial import cKDTree  # only at scale: keep small imports light

        m = len(xy)
        wide = min(_WIDE, m - 1)
        k = min(CANDIDATES, wide)
        self.x = np.append(xy[:, 0], 0.0)  # home is node M, at the origin
        self.y = np.append(xy[:, 1], 0.0)
        _, idx = cKDTree(xy).query(xy, k=wide + 1)
        idx = np.asarray(idx, dtype=np.int64).reshape(m, wide + 1)
        rows = np.arange(m, dtype=np.int64)[:, None]
        # drop the city itself: among coincident cities it need not come first
        order = np.argsort(idx == rows, axis=1, kind="stable")
        self.wide: IntArray = np.take_along_axis(idx, order, axis=1)[:, :wide]
        self.cand: IntArray = self.wide[:, :k]
        self.cand_m = self.dist(rows, self.cand)
        self.eta_b = (1.0 / np.maximum(self.cand_m, 1e-3)) ** beta
        self.home_m = self.dist(np.arange(m + 1), np.full(m + 1, m))  # 0 at home
        self.eta_home_b = (1.0 / np.maximum(self.home_m[:m], 1e-3)) ** beta
        self.tau = np.ones((m, k))
        self.tau_home = np.ones(m)

    def dist(self, a: IntArray, b: IntArray) -> FloatArray:
        """Node distances, the dense matrix's arithmetic (norm over x, y)."""
        dx = self.x[a] - self.x[b]
        dy = self.y[a] - self.y[b]
        out: FloatArray = np.sqrt(dx * dx + dy * dy)
        return out

    def reset(self, tau: float) -> None:
        self.tau.fill(tau)
        self.tau_home.fill(tau)

    def evaporate(self, keep: float) -> None:
        self.tau *= keep
        self.tau_home *= keep

    def clip(self, low: float, high: float) -> None:
        np.clip(self.tau, low, high, out=self.tau)
        np.clip(self.tau_home, low, high, out=self.tau_home)

    def deposit(self, routes: tuple[tuple[int, ...], ...], amount: float) -> None:
        for route in routes:
            if not route:
                continue
            r = np.array(route, dtype=np.int64)
            np.add.at(self.tau_home, [r[0], r[-1]], amount)
            if not self.cand.shape[1]:
                continue
            for a, b in ((r[:-1], r[1:]), (r[1:], r[:-1])):
                hit = self.cand[a] == b[:, None]
                on = hit.any(axis=1)  # edges off the lists hold no trail
                self.tau[a[on], np.argmax(hit[on], axis=1)] += amount

    def _nearest_free(self, here: IntArray, free: npt.NDArray[np.bool_]) -> IntArray:
        """The nearest unvisited city to each row's ``here`` (``free`` per row)."""
        rows = np.arange(len(here))
        near = self.wide[here]
        ok = free[rows[:, None], near]
        out: IntArray = near[rows, np.argmax(ok, axis=1)]
        for r in np.flatnonzero(~ok.any(axis=1)).tolist():  # late in a construction
            cities = np.flatnonzero(free[r])
            d = self.dist(cities, np.full(len(cities), here[r]))
            out[r] = cities[int(np.argmin(d))]
        return out

    def construct(
        self,
        alpha: float,
        n_ants: int,
        n_groups: int,
        energy: EnergyModel,
        rng: np.random.Generator,
    ) -> Construction:
        m, k = self.cand.shape
        home = m
        w_city = self.tau**alpha * self.eta_b
        w_home = self.tau_home**alpha * self.eta_home_b
        ants = np.arange(n_ants)
        # (ant, group) and (ant, city) state as flat views: 1-D fancy indexing
        # is what a step costs most of at scale
        slot = ants * n_groups
        at = np.full(n_ants * n_groups, home, dtype=np.int64)
        length = np.zeros(n_ants * n_groups)
        count = np.zeros(n_ants * n_groups, dtype=np.int64)
        free2 = np.ones((n_ants, m), dtype=bool)
        free = free2.ravel()
        base = ants * m
        cities = np.empty((m, n_ants), dtype=np.int64)
        groups = np.empty((m, n_ants), dtype=np.int64)
        leg = np.empty(n_ants)
        nxt = np.empty(n_ants, dtype=np.int64)
        for step in range(m):
            cost = (
                energy.move_j_per_m * (length + self.home_m[at])
                + energy.measure_j * count
            ).reshape(n_ants, n_groups)
            g = np.argmin(cost, axis=1)  # the cheapest group grows (ties: lowest)
            ag = slot + g
            here = at[ag]
            u = rng.random(n_ants)
            start = here == home
            a = ants
            if start.any():  # from home: all unvisited cities, on the home trails
                h = ants[start]
                nxt[h] = _draw(w_home * free2[h], u[h], free2[h])
                leg[h] = self.home_m[nxt[h]]
                a = ants[~start]
            if len(a) and k:
                row = here[a]
                ok = free[base[a, None] + self.cand[row]]
                full = ok.any(axis=1)
                if full.all():
                    c, a = a, a[:0]
                else:
                    c, row, ok, a = a[full], row[full], ok[full], a[~full]
                if len(c):
                    col = _draw(w_city[row] * ok, u[c], ok)
                    nxt[c] = self.cand[row, col]
                    leg[c] = self.cand_m[row, col]
            if len(a):  # every candidate visited: the nearest unvisited city
                nxt[a] = self._nearest_free(here[a], free2[a])
                leg[a] = self.dist(here[a], nxt[a])
            length[ag] += leg
            count[ag] += 1
            at[ag] = nxt
            free[base + nxt] = False
            cities[step] = nxt
            groups[step] = g
        length += self.home_m[at] * (count > 0)
        costs: FloatArray = energy.move_j_per_m * length + energy.measure_j * count
        return cities.T, groups.T, costs.reshape(n_ants, n_groups)


def aco(
    centroids_xy: FloatArray,
    n_groups: int,
    energy: EnergyModel,
    rng: np.random.Generator,
    params: ACOParams | None = None,
    stop: StopCriterion | None = None,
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
    stop
        Polled before each iteration after the first with the iterations
        run; True ends the colony with the best solution so far. Without it
        the colony runs ``params.n_iterations``, reproducibly.
    """
    prm = params if params is not None else ACOParams()
    if n_groups < 1:
        raise InvalidScenarioError(f"ACO needs at least one group, got {n_groups}")
    xy = np.asarray(centroids_xy, dtype=np.float64).reshape(-1, 2)
    m = len(xy)
    if m == 0:
        return ACOResult(routes=((),) * n_groups, fitness_j=0.0, iterations=0)
    colony: _Colony = (
        _DenseColony(xy, prm.beta)
        if m <= DENSE_LIMIT
        else _CandidateColony(xy, prm.beta)
    )
    # Initial trails at tau_max of a nearest-neighbour-like scale: the first
    # colony's best fitness sets it, as MMAS does with a greedy tour.
    best: tuple[tuple[int, ...], ...] = ((),) * n_groups
    best_fit = np.inf
    done, stopped = 0, False
    for it in range(max(prm.n_iterations, 1)):
        if it > 0 and stop is not None and stop(it):
            stopped = True
            break
        done = it + 1
        cities, groups, costs = colony.construct(
            prm.alpha, prm.n_ants, n_groups, energy, rng
        )
        fit = costs.max(axis=1)
        k = int(np.argmin(fit))
        it_routes = _routes_of(cities[k], groups[k], n_groups)
        if fit[k] < best_fit:
            best, best_fit = it_routes, float(fit[k])
        if it == 0:
            # MMAS: tau_max = 1 / (rho * f_best); rescale to that (fitness in J)
            colony.reset(1.0 / (prm.evaporation * best_fit))
        if prm.n_iterations == 0:
            break
        colony.evaporate(1.0 - prm.evaporation)
        colony.deposit(best, 1.0 / best_fit)
        colony.deposit(it_routes, 1.0 / float(fit[k]))
        tau_max = 1.0 / (prm.evaporation * best_fit)
        colony.clip(tau_max * prm.tau_ratio, tau_max)
    return ACOResult(
        routes=best,
        fitness_j=best_fit,
        iterations=done if prm.n_iterations else 0,
        stopped=stopped,
    )


def aco_routing(
    centroids_xy: FloatArray,
    n_groups: int,
    energy: EnergyModel,
    rng: np.random.Generator,
    stop: StopCriterion | None = None,
) -> tuple[GroupTour, ...]:
    """:data:`planner.routing.RoutingSolver` for ``--method aco`` / ``aco-rand``.

    The ant colony with its default :class:`ACOParams`, cut by ``stop``;
    non-empty routes first.
    """
    found = aco(centroids_xy, n_groups, energy, rng, stop=stop)
    routes = [r for r in found.routes if r]
    routes += [()] * (n_groups - len(routes))
    return tuple(GroupTour(group=g, target_order=t) for g, t in enumerate(routes))

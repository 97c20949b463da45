"""Subproblem 1 by the paper's adjusted genetic algorithm (AGA, Sec. V-A, Figs. 6-7).

A chromosome is a *route*, a permutation of the M cities (the targets' anchor
centroids), plus N' - 1 *break points* that cut it into N' consecutive pieces,
one per group (Fig. 7); group ``g`` flies home -> its piece in order -> home.
The fitness is the paper's min-max objective: the largest group cost
``W_g = e_mo * closed length_g + e_p * |piece_g|`` (the energy of each of the
group's three vehicles if they flew through the centroids).

The evolutionary operator follows the classic MTSP genetic algorithm the paper
builds on ([22]-[25]): the population is shuffled into tournaments of eight;
the best member of each survives unchanged and breeds seven children by
mutation of its route (segment flip, swap of two cities, slide of a segment),
of its break points (drawn anew), or of both. The paper also names crossover
without specifying it; this scheme has none (permutation crossovers would
need a repair step, and the tournament mutations already mix routes and
break points). The paper's adjustment is the
stopping rule: stop after ``max_generations``, or as soon as the best
individual's routes have similar lengths, i.e. the longest minus the shortest
group route is at most ``spread_threshold_m`` (Fig. 6); the best individual
seen is returned.

Everything is vectorised over the population with numpy. The fitness reads
only the ``M - 1`` legs along each route and the home legs. Up to
:data:`DENSE_LIMIT` cities they come from a dense ``(M, M)`` distance matrix;
above it they are computed on demand from the positions with the matrix's
arithmetic (the same floats, so a seed gives the same chromosomes on either
path), and memory is O(population x M): a 10 000-target plan peaks at about
130 MiB, where the matrix and its ``(M, M, 2)`` temporary alone took 2.4 GB.
Above the limit, too, the mutations touch only each child's segment and the
break points come from a partial sort (:func:`numpy.argpartition`) of the
same random keys: the same children and cuts, without full-width
temporaries or an O(M log M) sort per chromosome. The generation budget
bounds the run time: about 30 ms of CPU a generation at 10 000 cities and 80
groups, about a minute when all 2000 default generations run.
The generator passed in is the only source of randomness.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from planner.errors import InvalidScenarioError
from planner.stop import StopCriterion
from planner.types import EnergyModel, FloatArray, GroupTour

__all__ = [
    "DENSE_LIMIT",
    "AGAParams",
    "AGAResult",
    "aga",
    "aga_routing",
    "group_costs_j",
    "tours_from_chromosome",
]

IntArray = npt.NDArray[np.int64]

_TOURNAMENT = 8  # members per tournament: the survivor and its seven children


@dataclass(frozen=True, slots=True, kw_only=True)
class AGAParams:
    """Parameters of the adjusted GA (paper Fig. 6).

    Attributes
    ----------
    population_size
        Chromosomes per generation; a positive multiple of 8 (tournaments of
        eight, see the module docstring).
    max_generations
        The iteration limit of Fig. 6: generations bred at most.
    spread_threshold_m
        The paper's "similar length" test: stop once the best chromosome's
        longest and shortest group routes (closed, metres) differ by at most
        this much. ``0`` disables it unless all routes are exactly equal.
    min_generations
        Generations bred before the spread test may stop the search, so a
        lucky early balance of poor routes does not end it.
    """

    population_size: int = 80
    max_generations: int = 2000
    spread_threshold_m: float = 50.0
    min_generations: int = 200

    def __post_init__(self) -> None:
        if self.population_size < _TOURNAMENT or self.population_size % _TOURNAMENT:
            raise InvalidScenarioError(
                f"AGA population_size {self.population_size} must be a positive "
                f"multiple of {_TOURNAMENT}"
            )
        if self.max_generations < 0 or self.min_generations < 0:
            raise InvalidScenarioError("AGA generation counts must be >= 0")
        if not np.isfinite(self.spread_threshold_m) or self.spread_threshold_m < 0:
            raise InvalidScenarioError(
                f"AGA spread_threshold_m must be finite and >= 0, got "
                f"{self.spread_threshold_m}"
            )


@dataclass(frozen=True, slots=True, kw_only=True)
class AGAResult:
    """The best chromosome found and how the search ended.

    ``route`` is ``(M,)`` city indices, ``breaks`` ``(N' - 1,)`` sorted cut
    positions in ``0..M`` (group ``g`` owns ``route[breaks[g-1]:breaks[g]]``),
    ``stopped_by`` is ``"spread"``, ``"generations"`` or ``"stop"`` (the
    caller's stop criterion, e.g. ``gcs plan --time-limit``).
    """

    route: IntArray
    breaks: IntArray
    fitness_j: float
    generations: int
    stopped_by: str
    history_j: tuple[float, ...] = field(default=(), repr=False)


DENSE_LIMIT = 2000
"""Up to this many cities the legs come from a dense ``(M, M)`` matrix (32 MB
at the limit); above, they are computed on demand (module docstring)."""

Legs = Callable[[IntArray], FloatArray]
"""The ``(P, M - 1)`` leg lengths (metres) along ``(P, M)`` routes."""


def _dense_legs(d: FloatArray) -> Legs:
    def legs(routes: IntArray) -> FloatArray:
        out: FloatArray = d[routes[:, :-1], routes[:, 1:]]
        return out

    return legs


def _point_legs(xy: FloatArray) -> Legs:
    """Legs from the positions: the dense matrix's arithmetic, entry by entry.

    ``sqrt(dx * dx + dy * dy)`` is what :func:`numpy.linalg.norm` does over
    the last axis (the sign of ``dx`` does not matter once squared), so every
    leg is the matrix entry to the bit.
    """
    x, y = xy[:, 0].copy(), xy[:, 1].copy()

    def legs(routes: IntArray) -> FloatArray:
        dx = np.diff(x[routes], axis=1)
        dy = np.diff(y[routes], axis=1)
        dx *= dx
        dy *= dy
        dx += dy
        out: FloatArray = np.sqrt(dx, out=dx)
        return out

    return legs


def _distances(centroids_xy: FloatArray) -> tuple[Legs, FloatArray]:
    """The legs (dense up to :data:`DENSE_LIMIT` cities) and the home distances."""
    xy = np.asarray(centroids_xy, dtype=np.float64).reshape(-1, 2)
    home_m = np.linalg.norm(xy, axis=1)
    if len(xy) > DENSE_LIMIT:
        return _point_legs(xy), home_m
    d = np.linalg.norm(xy[:, None, :] - xy[None, :, :], axis=-1)
    return _dense_legs(d), home_m


def _bounds(breaks: IntArray, m: int) -> tuple[IntArray, IntArray]:
    """Start and end positions ``(P, N')`` of every group's piece."""
    p = len(breaks)
    start = np.concatenate([np.zeros((p, 1), dtype=np.int64), breaks], axis=1)
    end = np.concatenate([breaks, np.full((p, 1), m, dtype=np.int64)], axis=1)
    return start, end


def _lengths_m(
    routes: IntArray, breaks: IntArray, legs: Legs, home_m: FloatArray
) -> tuple[FloatArray, IntArray]:
    """Closed length ``(P, N')`` of every group route and its city count."""
    p, m = routes.shape
    rows = np.arange(p)[:, None]
    cum = np.zeros((p, m))
    np.cumsum(legs(routes), axis=1, out=cum[:, 1:])
    start, end = _bounds(breaks, m)
    count = end - start
    first = np.minimum(start, m - 1)
    last = np.maximum(end - 1, 0)
    inner = cum[rows, last] - cum[rows, first]
    home = home_m[routes[rows, first]] + home_m[routes[rows, last]]
    lengths: FloatArray = np.where(count > 0, inner + home, 0.0)
    return lengths, count


def group_costs_j(
    routes: IntArray,
    breaks: IntArray,
    d: FloatArray,
    home_m: FloatArray,
    energy: EnergyModel,
) -> FloatArray:
    """Group costs ``W_g = e_mo * length_g + e_p * |piece_g|``, ``(P, N')`` joules.

    Parameters
    ----------
    routes
        ``(P, M)`` permutations of the cities.
    breaks
        ``(P, N' - 1)`` sorted break positions in ``0..M``.
    d, home_m
        City-to-city distances ``(M, M)`` and distances from home ``(M,)``, metres.
    energy
        e_mo and e_p of the paper's Table 2.
    """
    lengths, count = _lengths_m(routes, breaks, _dense_legs(d), home_m)
    costs: FloatArray = energy.move_j_per_m * lengths + energy.measure_j * count
    return costs


def _random_breaks(n: int, m: int, n_groups: int, rng: np.random.Generator) -> IntArray:
    """``(n, N' - 1)`` sorted break points; non-empty pieces whenever M >= N'."""
    k = n_groups - 1
    if k == 0:
        return np.zeros((n, 0), dtype=np.int64)
    if m >= n_groups:
        # k distinct cut positions among the M - 1 gaps between cities: the
        # gaps with the k smallest keys (a partial sort finds the same set)
        keys = rng.random((n, m - 1))
        if m > DENSE_LIMIT:
            cuts = np.argpartition(keys, k - 1, axis=1)[:, :k] + 1
        else:
            cuts = np.argsort(keys, axis=1)[:, :k] + 1
    else:
        cuts = rng.integers(0, m + 1, size=(n, k))
    return np.sort(cuts, axis=1).astype(np.int64)


def _mutate_routes(
    routes: IntArray, kind: IntArray, rng: np.random.Generator
) -> IntArray:
    """Row-wise mutation of ``routes``: keep (0), flip (1), swap (2) or slide (3).

    Each row gets a random segment ``i <= j``; flip reverses it, swap exchanges
    its ends, slide rotates it left by one.
    """
    g, m = routes.shape
    ij = np.sort(rng.integers(0, m, size=(g, 2)), axis=1)
    if m > DENSE_LIMIT:
        return _mutate_segments(routes, kind, ij)
    i, j, kd = ij[:, :1], ij[:, 1:], kind[:, None]
    idx = np.arange(m)[None, :]
    inside = (idx >= i) & (idx <= j)
    src = np.where(
        inside & (kd == 1),
        i + j - idx,  # flip
        np.where(
            inside & (kd == 3),
            np.where(idx == j, i, idx + 1),  # slide
            np.where(kd == 2, np.where(idx == i, j, np.where(idx == j, i, idx)), idx),
        ),
    )
    out: IntArray = routes[np.arange(g)[:, None], src]
    return out


def _mutate_segments(routes: IntArray, kind: IntArray, ij: IntArray) -> IntArray:
    """:func:`_mutate_routes` row by row, touching only the segments.

    The same result; for long routes, where the vectorised form's
    full-width ``(P, M)`` temporaries cost more than a loop over the rows.
    """
    out = routes.copy()
    for r, (k, i, j) in enumerate(zip(kind.tolist(), *ij.T.tolist(), strict=True)):
        row = out[r]
        if k == 1:
            row[i : j + 1] = row[i : j + 1][::-1].copy()
        elif k == 2:
            row[i], row[j] = row[j], row[i]
        elif k == 3 and j > i:
            first = row[i]
            row[i:j] = row[i + 1 : j + 1].copy()
            row[j] = first
    return out


def tours_from_chromosome(
    route: IntArray, breaks: IntArray, n_groups: int
) -> tuple[GroupTour, ...]:
    """Cut ``route`` at ``breaks`` into one tour per group (Fig. 7).

    Non-empty tours come first, in route order; idle groups get empty tours.
    """
    m = len(route)
    cuts = [0, *(int(b) for b in breaks), m]
    pieces = [tuple(int(c) for c in route[a:b]) for a, b in itertools.pairwise(cuts)]
    pieces = [p for p in pieces if p]
    pieces += [()] * (n_groups - len(pieces))
    return tuple(GroupTour(group=g, target_order=t) for g, t in enumerate(pieces))


def aga(
    centroids_xy: FloatArray,
    n_groups: int,
    energy: EnergyModel,
    rng: np.random.Generator,
    params: AGAParams | None = None,
    stop: StopCriterion | None = None,
) -> AGAResult:
    """Run the adjusted GA on ``(M, 2)`` cities around home (the origin).

    Parameters
    ----------
    centroids_xy
        City positions (the targets' anchor centroids), metres east/north of home.
    n_groups
        N', the number of UAV groups (routes).
    energy
        e_mo and e_p for the fitness.
    rng
        The only source of randomness: same generator state, same result.
    params
        GA parameters; the defaults when None.
    stop
        Polled before each generation with the generations bred; True ends
        the search with the best chromosome so far. Without it the search is
        Fig. 6's, reproducibly.

    Returns
    -------
    AGAResult
        The best chromosome seen, its fitness (max group cost, joules), the
        generations bred and the stopping rule that ended the search.
    """
    prm = params if params is not None else AGAParams()
    if n_groups < 1:
        raise InvalidScenarioError(f"AGA needs at least one group, got {n_groups}")
    xy = np.asarray(centroids_xy, dtype=np.float64).reshape(-1, 2)
    m = len(xy)
    if m <= 1:
        route = np.arange(m, dtype=np.int64)
        breaks = np.full(n_groups - 1, m, dtype=np.int64)
        fitness = 0.0
        if m:
            lengths, count = _lengths_m(route[None], breaks[None], *_distances(xy))
            fitness = float(
                (energy.move_j_per_m * lengths + energy.measure_j * count).max()
            )
        return AGAResult(
            route=route,
            breaks=breaks,
            fitness_j=fitness,
            generations=0,
            stopped_by="generations",
        )
    legs, home_m = _distances(xy)
    n = prm.population_size
    routes = np.argsort(rng.random((n, m)), axis=1).astype(np.int64)
    breaks = _random_breaks(n, m, n_groups, rng)

    def evaluate(r: IntArray, b: IntArray) -> tuple[FloatArray, FloatArray]:
        lengths, count = _lengths_m(r, b, legs, home_m)
        cost = energy.move_j_per_m * lengths + energy.measure_j * count
        spread: FloatArray = lengths.max(axis=1) - lengths.min(axis=1)
        fit: FloatArray = cost.max(axis=1)
        return fit, spread

    fit, spread = evaluate(routes, breaks)
    k = int(np.argmin(fit))
    best_route, best_breaks, best_fit = routes[k].copy(), breaks[k].copy(), fit[k]
    best_spread = spread[k]
    history = [float(best_fit)]
    stopped_by = "generations"
    generation = 0
    n_tour = n // _TOURNAMENT
    # The eight children of a tournament winner (module docstring): itself,
    # three route mutations, new break points, and the three mutations with
    # new break points.
    kinds = np.repeat(np.array([0, 1, 2, 3, 0, 1, 2, 3], dtype=np.int64), n_tour)
    new_breaks = np.repeat(np.arange(_TOURNAMENT) >= 4, n_tour)[:, None]
    while generation < prm.max_generations:
        if generation >= prm.min_generations and best_spread <= prm.spread_threshold_m:
            stopped_by = "spread"
            break
        if stop is not None and stop(generation):
            stopped_by = "stop"
            break
        generation += 1
        order = rng.permutation(n).reshape(n_tour, _TOURNAMENT)
        winners = order[np.arange(n_tour), np.argmin(fit[order], axis=1)]
        parents = np.tile(winners, _TOURNAMENT)  # child c of tournament t: row c*T+t
        routes = _mutate_routes(routes[parents], kinds, rng)
        breaks = np.where(
            new_breaks, _random_breaks(n, m, n_groups, rng), breaks[parents]
        )
        fit, spread = evaluate(routes, breaks)
        k = int(np.argmin(fit))
        if fit[k] < best_fit:
            best_route, best_breaks = routes[k].copy(), breaks[k].copy()
            best_fit, best_spread = fit[k], spread[k]
        history.append(float(best_fit))
    return AGAResult(
        route=best_route,
        breaks=best_breaks,
        fitness_j=float(best_fit),
        generations=generation,
        stopped_by=stopped_by,
        history_j=tuple(history),
    )


def aga_routing(
    centroids_xy: FloatArray,
    n_groups: int,
    energy: EnergyModel,
    rng: np.random.Generator,
    stop: StopCriterion | None = None,
) -> tuple[GroupTour, ...]:
    """:data:`planner.routing.RoutingSolver` for ``--method aga`` / ``aga-rand``.

    The adjusted GA with its default :class:`AGAParams`, cut by ``stop``.
    """
    found = aga(centroids_xy, n_groups, energy, rng, stop=stop)
    return tours_from_chromosome(found.route, found.breaks, n_groups)

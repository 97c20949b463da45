"""``--method fair``: TDCA, then local search on the min-max objective.

The paper's Subproblem 1 routes group *centroids*; what limits the plan is the
longest route a single UAV flies. ``fair`` routes the groups on a distance
between anchor triples (:mod:`planner.triples`), then allocates the slots
with the exact programme of :mod:`planner.exact_allocation`. The default is
the transport distance (the three UAVs' mean leg under the best bijection, a
lower bound of what the group flies per segment); the bottleneck distance
(an upper bound: the longest leg under the best bijection) is the other
choice. On 10 paper-style scenarios (60 targets, 4 groups, 30 rounds) the
transport distance gave 0.7 % lower maximum energy than the bottleneck. Targets whose
anchors the planner places on a circle count as their centre (all of a
group's triangles share one orientation, so a segment's three legs all equal
the centre distance) plus half the radius on the legs from and back to home.

Search (deterministic for a seed; the caller's ``stop`` may cut it short):

1. Start from the TDCA tours (paper Alg. 1 + 2; big subtrees get
   :func:`planner.tours.quick_tour`) or from a route-first/cluster-second
   split of them, whichever is better. From 300 targets the caller
   (:func:`planner.solve.plan`) passes the better of those tours and the
   sweep's petals on :func:`route_objective` (``planner.solve._SWEEP_FROM``).
2. Local search to a local optimum of ``(max group cost, sum of costs)``
   (lexicographic; a group's cost is Lemma 1's ``e_mo · length + e_p · |tour|``
   on this distance), with these moves: 2-opt inside a route; relocate a
   target from the costliest route into the best position of another; swap
   two targets between the costliest route and another; 2-opt* (exchange the
   tails of the costliest route and another).
3. Ruin and recreate: remove a cluster of nearby targets (seeded choice) and
   reinsert each where it raises the objective least, then local search.
   The result is accepted by simulated annealing on the maximum (temperature
   falling over a cycle of about :data:`planner.types.CYCLE_ROUNDS` rounds; a longer
   budget, like the default 200, runs several cycles, each from the best
   solution found), and the best solution seen is kept.
4. From :data:`PENALISED_FROM` (100) targets, the rounds (3.) work on a
   penalised total instead: the sum of the route costs plus
   ``_OVER_WEIGHT`` (10) times each route's excess over a cap 0.5 %
   (``_CAP_BELOW``) below the best maximum found, lowered whenever the best
   improves (a distance-constrained problem: a solution under the cap is a
   new best). Its local search tries relocate from every route and swap and
   2-opt* on every pair of routes (each once: both are symmetric), the
   reinsertion takes the cheapest place under the total, and annealing
   accepts on the total.

On paper-style scenarios (60 targets, 4 groups, 100 rounds) annealing gave
about 0.5 % lower maximum energy than keeping only improvements; longer runs
(1000-3000 rounds) gained nothing more, so the round budget is not the limit
there. At 120 targets it is: 1000 rounds gave 213.1, 206.5 and 204.8 kJ on
seeds 0-2 against 213.8, 209.8 and 211.5 kJ with the default 100 (which end
in about 0.6 s, inside the default 1 s limit).

Why the penalised rounds (measured on CPU time, ``time.process_time``, on a
shared 2-core machine; seeds 0-9 unless said): at 120 targets / 4 groups
the four routes of a local optimum cost within about 1 % of each other, so
the maximum only falls with the total; under (max, sum) a move that shortens
the total but lifts one route a little is refused, under the cap it is
taken. Whole plans, 1 s CPU limit, the old search and this one interleaved
seed by seed: 211.3 -> 210.0 kJ mean max (seeds 10-19: 212.2 -> 211.2 kJ),
and 210.9 -> 209.5 kJ once relocate scored all the other routes' edges in
one array (the same moves, faster: about 90 instead of 40 rounds a
second). At 60 targets the penalised rounds were no
better per round (183.9 against 183.7 kJ with 100 rounds each) and, before
that faster relocate, slower (a 1 s plan no longer ran its 100 rounds:
184.7 against 184.0 kJ), hence the threshold. On the granular search (1 000 targets / 10 groups, 7 s of
search, seeds 0-4) they gave 268.0 against 265.6 kJ, so it keeps
(max, sum). A cap 0.3 % or 1 % below, or a weight of 3 or 30, were within
0.5 kJ of these or worse.

Tried and not kept (same measure, the search alone given 0.6 s at
120 targets, surrogate maximum; the old search gave 211.4 kJ): a smaller or
larger ruin (10, 15, 35 targets: 214.3, 213.2, 213.1); Or-opt inside every
changed route in each descent (214.7: slower rounds); relocations from the
other routes too (211.3); the ruin seeded in the costliest route (211.0 and
211.6 for always and half the time); the sum of squared route costs as the
second criterion (211.7; at 1 000 targets 265.7 against 265.6 over seeds
0-4); re-routing the costliest route with another as one tour
(2-opt + Or-opt) cut at its best two places (216.2: about four times
slower rounds); a final Or-opt polish of the best routes (within
0.2 kJ); other annealing temperatures (210.6-211.8); the reinsertion at the
cheapest place, or with a penalty above the maximum, while the rounds keep
(max, sum) (212.5, 211.5). At 1 000 targets, a 50-target ruin gave 264.2
against 265.6 kJ (seeds 0-4), within the spread of the seeds (the same
search gives 260.1 kJ on seeds 5-9), so it was not taken.

Cycles: one annealing schedule cut short by a time limit never cools, and
its last, coldest rounds are the ones that count (60 targets / 4 groups,
whole plans under the 1 s default, seeds 0-9: one schedule of 100 rounds
183.97 kJ, of 300 rounds 183.96, of 1 000 rounds cut by the limit
184.23). Cycles of :data:`planner.types.CYCLE_ROUNDS` rounds, each from the
best routes, make a longer budget safe to cut: the first cycle is the
100-round search, and every later one can only keep or lower its maximum.
Two cycles (the default 200 rounds) gave 183.91 kJ in 0.55-0.73 s a plan
(idle machine); three 183.88 kJ in 0.77 s, which a loaded machine cuts at
160-300 rounds; cycles of 50 rounds 183.98-184.10 kJ. At 120 targets the
1 s limit cuts the second cycle (110-160 rounds): 209.22 -> 209.16 kJ; at
1 000 targets / 10 groups under 10 s, 251.2 -> 249.7 kJ (seeds 0-4,
150-200 rounds). These plans keep the finishing phase's time
(:func:`planner.solve.plan`); without it a search cut by the limit also
cut the exact allocation (120 targets: 209.6 kJ).

With ``until_stop`` (and a stop criterion) the cycles go on until ``stop``
fires. :func:`planner.solve.plan` does not ask for it: it would make every
``gcs plan`` (which always passes its ``--time-limit``) run to the limit and
depend on the machine, while a round budget gives a reproducible plan
whenever its rounds fit in the limit. The default budget grows with the
limit instead (:func:`planner.types.default_rounds`: two cycles per second),
so a longer limit still buys a better plan.

At scale (module constants, chosen by measurement):

- From :data:`GRANULAR_FROM` (300) targets the search is :class:`_Granular`:
  each target keeps its 10 nearest targets (:func:`neighbour_lists`), and
  relocate, swap and 2-opt* (two variants) are scored only where they join a
  target to one of them, O(n k) per route instead of O(n M); each pass sweeps
  every route near a changed one (costliest first), not only the costliest,
  so the non-maximal routes also shorten (moves there are accepted when they
  lower the sum without raising the maximum); inside a route 2-opt + Or-opt
  with neighbour lists (:func:`planner.tours.improve_cycle`), after a
  route's first descent only from the targets whose route neighbours changed
  (don't-look bits: 266.3 against 269.2 kJ mean over seeds 0-2 at 1 000
  targets / 10 groups, a 10 s CPU limit on the whole plan). On 1 000
  targets / 10 groups (seeds 0-1, the search given 7 s of CPU) this gave a
  surrogate maximum of 259-265 kJ against 282-284 kJ for the search above
  (whose first descent alone took most of the time: only the costliest route
  moves and every step scans all positions of all routes); at 120 targets /
  4 groups it gave lower maxima per round (207.6 vs 211.5 kJ over seeds 0-2,
  100 rounds) but took 3-4 times as long per round, more than the default
  1 s allows, so small scenarios keep the search above, unchanged.
- What a round costs there decides the result: under a 10 s limit the
  rounds stop short of the budget (100, one annealing schedule), and the
  last, coldest rounds count (from the TDCA start, seeds 0-4: 74-84 rounds
  gave 264.2 kJ, all 100 rounds 256.6 kJ). So the same moves are computed
  faster, to the same routes (the kernels are tested against the old ones;
  ``fair_routes`` on three 1 000-target starts, 30 rounds: identical
  routes): the five granular moves are scored in one ``(5, n, k)`` array;
  a route that did not change is re-scored only at its targets with a near
  target in a route that did, or in the costliest
  (:meth:`_Granular._looking`); Or-opt scores every string length, end and
  side in one array, reads the route's distances in place and, under a
  focus, builds only the neighbour lists it reads; the triple matrix is
  built per coordinate (0.31 -> 0.09 s at 1 000 targets). 100 rounds of
  the search alone (seed 0's TDCA start): 9.3 -> 6.7 s of CPU, the same
  routes (10 000 random targets / 80 routes on demand, the first descent
  and 5 rounds: 37.7 -> 30.1 s). Whole plans at 10 s of CPU, seeds 0-4, the old and the new search
  interleaved seed by seed (``scripts/acceptance_cpu.py large fair OUT``
  measures the same cells): from the TDCA start 264.5 -> 256.6 kJ
  (79 -> 100 rounds, the new plans in 8.6-9.4 s, so a busier machine
  still cuts a few rounds); from the start :func:`planner.solve.plan` picks
  at this size (the sweep, better on its objective) 251.3 -> 251.2 kJ
  (100 rounds both, 8.7 -> 6.9 s; a run under more load cut the old
  search at 92 rounds on one seed: 252.4 against 251.2 kJ). The TDCA
  start is forced in these runs by setting ``planner.solve._SWEEP_FROM``
  above the target count. Tried and not kept: 2-opt + Or-opt only once
  the moves between routes have converged (257.1 against 256.4 kJ, surrogate
  maximum of the search alone, 100 rounds, and slower: 8.5 against 7.0 s);
  don't-look bits per target (route neighbours changed, or a move lowering
  the sum still over the maximum): only 18 % fewer rows scored, no faster;
  one gather for all the distances a ``best_move`` reads (slower); keeping
  each accepted solution's polished routes for the next ruin (20 % smaller
  Or-opt focus, the same time and maximum).
- Above :data:`DENSE_LIMIT` (2 000) targets the distances are a
  :class:`planner.triples.TripleDistances` (computed on demand, about 0.1-0.3
  us a pair, O(M) memory) and the neighbours come from a KD-tree on the triple
  centroids; ruin and recreate read one row per reinserted target. The
  search reads each distance as few times as it can: a route's block for
  2-opt and Or-opt is assembled from the blocks kept before
  (:class:`planner.triples.RouteBlocks`), the distances to the near targets
  and along the routes are kept (``near_d``, ``leg_in``, ``leg_out``): the
  same floats, so the same plans, the first descent at 10 000 targets / 80
  groups 2.4 times faster (74.2 to 31.0 s of CPU with two rounds). At 10 000
  targets / 80 groups a plan peaks at 135-170 MiB (the ``xlarge`` sweep; the
  dense matrix alone was 800 MB, and the old code allocated 1.7 GiB).

``stop`` is polled before every round and every local-search step, so a cut
comes within one step; the caller (:func:`planner.solve.plan`) does the
expensive start work before the search and only the allocation and the
finishing phase on the allocated energies (:mod:`planner.rebalance`) after it.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from planner.allocate import PERMUTATIONS
from planner.stop import StopCriterion
from planner.tours import improve_cycle
from planner.triples import (
    RouteBlocks,
    TripleDistances,
    home_bottleneck,
    home_transport,
)
from planner.types import CYCLE_ROUNDS, EnergyModel, FloatArray

__all__ = [
    "DENSE_LIMIT",
    "GRANULAR_FROM",
    "PENALISED_FROM",
    "Distances",
    "FairResult",
    "fair_routes",
    "neighbour_lists",
    "route_objective",
    "triple_matrix",
]

IntArray = npt.NDArray[np.int64]
Distances = FloatArray | TripleDistances
"""The triple distances, home last: a dense matrix, or computed on demand."""

_EPS = 1e-7
DENSE_LIMIT = 2000
"""Up to this many targets the triple distances are one dense matrix."""
GRANULAR_FROM = 300
"""From this many targets the search uses neighbour lists (:class:`_Granular`)."""
PENALISED_FROM = 100
"""From this many targets (below :data:`GRANULAR_FROM`) the rounds lower a
penalised total under a cap instead of (max, sum)."""
_NEAR = 10
_BLOCK_LEGS = 2_000_000
_MIN_BLOCKS = 8
_T_START, _T_END = 0.01, 0.0005  # annealing temperatures, share of the best max
_RUIN_MAX = 25  # targets removed per round at most
_CAP_BELOW = 0.005  # the penalised search's cap: this share below the best max
_OVER_WEIGHT = 10.0  # penalty per joule a route costs above the cap
# The granular moves' channels in :meth:`_Granular.best_move`: kind and variant
_KIND_NAME = ("2opt*", "2opt*", "relocate", "relocate", "swap")
_KIND = np.array([0, 0, 1, 1, 2])
_VARIANT = np.array([0, 1, 0, 1, 0])


def triple_matrix(
    triples: FloatArray,
    home_extra_m: FloatArray,
    *,
    metric: str = "transport",
    dense_limit: int | None = None,
) -> Distances:
    """``(M+1, M+1)`` distances between triples, home at index ``M``.

    Above ``dense_limit`` targets (default :data:`DENSE_LIMIT`) the result is
    a :class:`planner.triples.TripleDistances`, which computes them on demand
    in O(M) memory; up to it, the dense matrix below.

    ``metric`` is ``"transport"`` or ``"bottleneck"``; ``home_extra_m`` (M,) is
    added to each target's distance from home. Built in blocks of rows from
    the nine anchor-to-anchor legs of every pair (the six bijections reuse
    them), each pair once, about 2·10^6 legs at a time: O(M^2) time, O(M)
    extra memory per row.
    """
    trip = np.asarray(triples, dtype=np.float64)
    m = len(trip)
    if m > (DENSE_LIMIT if dense_limit is None else dense_limit):
        return TripleDistances(trip, home_extra_m, metric=metric)
    d = np.zeros((m + 1, m + 1))
    # at least _MIN_BLOCKS blocks, so most of the lower triangle is skipped
    rows = max(1, min(_BLOCK_LEGS // (9 * max(m, 1)), -(-m // _MIN_BLOCKS)))
    # Only the pairs (i, j >= lo) of each block of rows: the legs of (j, i) are
    # the same floats, so the block fills both triangles. Under bijection p
    # the transport sum of (i, j) adds the legs in i's slot order, that of
    # (j, i) (bijection p^-1) in j's; both orders are taken, so each entry is
    # the smaller of the two directions' sums, bit for bit symmetric.
    inverse = [np.argsort(p) for p in PERMUTATIONS]
    for lo in range(0, m, rows):
        a = trip[lo : lo + rows]  # (r, 3, 2)
        b = trip[lo:]
        x, y = b[:, :, 0].T[None, :, None, :], b[:, :, 1].T[None, :, None, :]
        dx = a[:, :, 0].T[:, None, :, None] - x
        dy = a[:, :, 1].T[:, None, :, None] - y
        legs = np.sqrt(dx * dx + dy * dy)  # (3, 3, r, m - lo): |a_k - b_l|
        best = np.full((len(a), len(b)), np.inf)
        for p, q in zip(PERMUTATIONS, inverse, strict=True):
            # slot k of a flies leg |a_k - b_p(k)|; slot l of b, |b_l - a_q(l)|
            l0, l1, l2 = legs[0, p[0]], legs[1, p[1]], legs[2, p[2]]
            if metric == "transport":
                np.minimum(best, l0 + l1 + l2, out=best)
                k0, k1, k2 = legs[q[0], 0], legs[q[1], 1], legs[q[2], 2]
                np.minimum(best, k0 + k1 + k2, out=best)
            else:
                np.minimum(best, np.maximum(np.maximum(l0, l1), l2), out=best)
        block = best / 3.0 if metric == "transport" else best
        d[lo : lo + len(a), lo:m] = block
        d[lo:m, lo : lo + len(a)] = block.T
    from_home = home_transport if metric == "transport" else home_bottleneck
    h = from_home(trip) + home_extra_m
    d[m, :m] = h
    d[:m, m] = h
    return d


@dataclass(frozen=True, slots=True)
class FairResult:
    """Routes found (target indices per group), rounds run, and why it stopped."""

    routes: tuple[tuple[int, ...], ...]
    rounds: int
    stopped_by: str  # "converged", "iterations" or "stop"


class _Search:
    def __init__(
        self, d: Distances, energy: EnergyModel, routes: Sequence[Sequence[int]]
    ) -> None:
        self.d = d
        self.home = len(d) - 1
        self.e_mo = energy.move_j_per_m
        self.e_p = energy.measure_j
        self.routes = [list(r) for r in routes]
        self.costs = [self.cost(r) for r in self.routes]
        # computed on demand: the routes' blocks kept for their next Or-opt
        self.blocks = RouteBlocks(d) if isinstance(d, TripleDistances) else None
        # None: the lexicographic (max, sum) objective; a number: the
        # penalised total (:meth:`penalised`) with this cap on a route's cost
        self.cap: float | None = None

    # -- costs ---------------------------------------------------------------
    def length(self, r: Sequence[int]) -> float:
        if not r:
            return 0.0
        path = [self.home, *r, self.home]
        return float(self.d[path[:-1], path[1:]].sum())

    def cost(self, r: Sequence[int]) -> float:
        return self.e_mo * self.length(r) + self.e_p * len(r) if r else 0.0

    def objective(self, costs: Sequence[float] | None = None) -> tuple[float, float]:
        c = self.costs if costs is None else costs
        return (max(c), sum(c))

    def term(self, c: FloatArray) -> FloatArray:
        """A route's share of the total the moves lower: its cost, plus the
        penalty above :attr:`cap` when that is set."""
        if self.cap is None:
            return c
        out: FloatArray = c + _OVER_WEIGHT * np.maximum(0.0, c - self.cap)
        return out

    def rest_total(self, costs: Sequence[float]) -> float:
        """The :meth:`term` sum of the routes a move leaves unchanged."""
        if self.cap is None:
            return sum(costs)
        return self.penalised(costs)

    def penalised(self, costs: Sequence[float] | None = None) -> float:
        """Sum of the route costs plus ``_OVER_WEIGHT`` times their excess over the cap."""
        cap = self.cap
        c = self.costs if costs is None else costs
        if cap is None:
            return float(sum(c))
        return float(sum(x + _OVER_WEIGHT * max(0.0, x - cap) for x in c))

    # -- moves ---------------------------------------------------------------
    def two_opt(self, g: int) -> bool:
        r = self.routes[g]
        n = len(r)
        if n < 3:
            return False
        path = np.array([self.home, *r, self.home])
        d = self.d
        # reverse r[i..j] (path[i+1..j+1]): edges (i, i+1) and (j+1, j+2) change
        i = np.arange(n)[:, None]
        j = np.arange(n)[None, :]
        a, b = path[i], path[i + 1]
        c, e = path[j + 1], path[j + 2]
        gain = d[a, b] + d[c, e] - d[a, c] - d[b, e]
        gain = np.where(j > i, gain, -np.inf)
        k = int(gain.argmax())
        bi, bj = divmod(k, n)
        if gain[bi, bj] <= _EPS:
            return False
        r[bi : bj + 1] = r[bi : bj + 1][::-1]
        self.costs[g] = self.cost(r)
        return True

    def or_opt(self, g: int, focus: Sequence[int] | None = None) -> bool:
        """2-opt + Or-opt with neighbour lists (:func:`planner.tours.improve_cycle`).

        ``focus`` (positions in the route, ``len(route)`` for home) starts
        the descent from those targets only.
        """
        r = self.routes[g]
        n = len(r)
        if n < 4:
            return False
        nodes = np.array([*r, self.home])
        cycle = np.concatenate([[n], np.arange(n)])
        if self.blocks is None:  # a dense matrix, read in place
            assert isinstance(self.d, np.ndarray)
            t = improve_cycle(self.d, cycle, focus=focus, nodes=nodes)
        else:
            t = improve_cycle(self.blocks.block(nodes), cycle, focus=focus)
        if np.array_equal(t, cycle):
            return False
        at = int(np.flatnonzero(t == n)[0])
        new = [int(nodes[v]) for v in np.roll(t, -at)[1:]]
        cost = self.cost(new)
        if cost >= self.costs[g] - _EPS:
            return False
        self.routes[g] = new
        self.costs[g] = cost
        return True

    def _score(self, new_max: FloatArray, new_sum: FloatArray) -> FloatArray:
        """Lexicographic (max, sum) improvement as one number: < 0 is better.

        With a cap, ``new_sum`` is the penalised total and only it counts.
        """
        if self.cap is not None:
            old = self.penalised()
            lower: FloatArray = np.where(new_sum < old - _EPS, new_sum - old, np.inf)
            return lower
        old_max, old_sum = self.objective()
        tie = np.abs(new_max - old_max) <= _EPS
        score: FloatArray = np.where(
            new_max < old_max - _EPS,
            new_max - old_max,
            np.where(
                tie & (new_sum < old_sum - _EPS), -1e-12 * (old_sum - new_sum), np.inf
            ),
        )
        return score

    def relocate(self, a: int) -> bool:
        """Move one target of route ``a`` into its best place in another route."""
        ra = self.routes[a]
        if not ra:
            return False
        d = self.d
        pa = np.array([self.home, *ra, self.home])
        xs = pa[1:-1]
        removal = d[pa[:-2], xs] + d[xs, pa[2:]] - d[pa[:-2], pa[2:]]
        new_a = self.costs[a] - self.e_mo * removal - self.e_p
        if len(ra) == 1:
            new_a = np.zeros(1)
        # every other route's edges at once (an empty route: home -> home)
        bs = [b for b in range(len(self.routes)) if b != a]
        if not bs:
            return False
        paths = [np.array([self.home, *self.routes[b], self.home]) for b in bs]
        starts = np.cumsum([0] + [len(pb) - 1 for pb in paths[:-1]])
        tail = np.concatenate([pb[:-1] for pb in paths])
        head = np.concatenate([pb[1:] for pb in paths])
        delta = (
            d[tail[None, :], xs[:, None]]
            + d[xs[:, None], head[None, :]]
            - d[tail[None, :], head[None, :]]
        )  # (na, edges of all the other routes)
        extra = np.minimum.reduceat(delta, starts, axis=1)  # (na, len(bs))
        costs_b = np.array([self.costs[b] for b in bs])
        new_b = costs_b[None, :] + self.e_mo * extra + self.e_p
        rest_max = np.zeros(len(bs))
        rest = np.zeros(len(bs))
        for k, b in enumerate(bs):
            others = [c for g, c in enumerate(self.costs) if g not in (a, b)]
            rest_max[k] = max(others) if others else 0.0
            rest[k] = self.rest_total(others)
        new_a_col = new_a[:, None]
        new_max = np.maximum(np.maximum(new_a_col, new_b), rest_max[None, :])
        score = self._score(
            new_max, self.term(new_a_col) + self.term(new_b) + rest[None, :]
        ).T  # (len(bs), na): the first route, then the first target, on ties
        flat = int(score.argmin())
        kb, i = divmod(flat, len(xs))
        if not score[kb, i] < 0:
            return False
        b = bs[kb]
        lo = int(starts[kb])
        k = int(delta[i, lo : lo + len(paths[kb]) - 1].argmin())
        best = (float(score[kb, i]), b, i, k)
        _, b, i, k = best
        x = ra.pop(i)
        self.routes[b].insert(k, int(x))
        self.costs[a] = self.cost(ra)
        self.costs[b] = self.cost(self.routes[b])
        return True

    def swap(self, a: int, b: int) -> bool:
        ra, rb = self.routes[a], self.routes[b]
        if not ra or not rb:
            return False
        pa = np.array([self.home, *ra, self.home])
        pb = np.array([self.home, *rb, self.home])
        d = self.d
        xa, xb = pa[1:-1], pb[1:-1]
        # cost change of putting y (from b) at x's place in a, and vice versa
        out_a = d[pa[:-2], xa] + d[xa, pa[2:]]
        out_b = d[pb[:-2], xb] + d[xb, pb[2:]]
        in_a = d[pa[:-2, None], xb[None, :]] + d[xb[None, :], pa[2:, None]]  # (na, nb)
        in_b = d[pb[:-2, None], xa[None, :]] + d[xa[None, :], pb[2:, None]]  # (nb, na)
        new_a = self.costs[a] + self.e_mo * (in_a - out_a[:, None])
        new_b = self.costs[b] + self.e_mo * (in_b.T - out_b[None, :])
        others = [c for g, c in enumerate(self.costs) if g not in (a, b)]
        rest_max = max(others) if others else 0.0
        rest_sum = self.rest_total(others)
        new_max = np.maximum(np.maximum(new_a, new_b), rest_max)
        new_sum = self.term(new_a) + self.term(new_b) + rest_sum
        score = self._score(new_max, new_sum)
        k = int(score.argmin())
        i, j = divmod(k, len(rb))
        if not score[i, j] < 0:
            return False
        ra[i], rb[j] = rb[j], ra[i]
        self.costs[a] = self.cost(ra)
        self.costs[b] = self.cost(rb)
        return True

    def two_opt_star(self, a: int, b: int) -> bool:
        ra, rb = self.routes[a], self.routes[b]
        pa = np.array([self.home, *ra, self.home])
        pb = np.array([self.home, *rb, self.home])
        d = self.d
        # prefix length up to node index i of the path, suffix from i
        la = np.concatenate([[0.0], np.cumsum(d[pa[:-1], pa[1:]])])
        lb = np.concatenate([[0.0], np.cumsum(d[pb[:-1], pb[1:]])])
        na, nb = len(ra), len(rb)
        # cut after path position i (0..na) in a, j (0..nb) in b
        i = np.arange(na + 1)[:, None]
        j = np.arange(nb + 1)[None, :]
        head_a, tail_a = la[i], la[-1] - la[i + 1]
        head_b, tail_b = lb[j], lb[-1] - lb[j + 1]
        new_len_a = head_a + d[pa[i], pb[j + 1]] + tail_b
        new_len_b = head_b + d[pb[j], pa[i + 1]] + tail_a
        cnt_a = i + (nb - j)
        cnt_b = j + (na - i)
        new_a = np.where(cnt_a > 0, self.e_mo * new_len_a + self.e_p * cnt_a, 0.0)
        new_b = np.where(cnt_b > 0, self.e_mo * new_len_b + self.e_p * cnt_b, 0.0)
        others = [c for g, c in enumerate(self.costs) if g not in (a, b)]
        rest_max = max(others) if others else 0.0
        new_max = np.maximum(np.maximum(new_a, new_b), rest_max)
        rest_sum = self.rest_total(others)
        new_sum = self.term(new_a) + self.term(new_b) + rest_sum
        score = self._score(new_max, new_sum)
        k = int(score.argmin())
        bi, bj = divmod(k, nb + 1)
        if not score[bi, bj] < 0:
            return False
        new_ra = ra[:bi] + rb[bj:]
        new_rb = rb[:bj] + ra[bi:]
        self.routes[a], self.routes[b] = new_ra, new_rb
        self.costs[a] = self.cost(new_ra)
        self.costs[b] = self.cost(new_rb)
        return True

    def local_search(self, should_stop: Callable[[], bool] | None = None) -> bool:
        """Descend to a local optimum; False if ``should_stop`` cut it short.

        2-opt runs only on routes changed since they were last optimised.
        Under (max, sum) the moves start from the costliest route; with a
        :attr:`cap`, from every route (each lowers the penalised total).
        """
        groups = range(len(self.routes))
        dirty = set(groups)
        while True:
            if should_stop is not None and should_stop():
                return False
            for g in sorted(dirty):
                while self.two_opt(g):
                    pass
            dirty.clear()
            before = [list(r) for r in self.routes]
            order = sorted(groups, key=lambda g: -self.costs[g])
            if self.cap is not None:
                # the penalised total: every route's moves can lower it
                # (swap and 2-opt* are symmetric: each pair once)
                moved = any(self.relocate(a) for a in order) or any(
                    self.swap(a, b) or self.two_opt_star(a, b)
                    for i, a in enumerate(order)
                    for b in order[i + 1 :]
                )
                if not moved:
                    return True
                dirty = {g for g in groups if self.routes[g] != before[g]}
                continue
            moved = self.relocate(order[0])
            if not moved:
                # Moves start from the costliest route: only it can lower the
                # maximum. (Also trying the second costliest, for the sum on
                # the maximum's plateau, cost 40 % more time per round and
                # gave no lower maximum on paper-style scenarios.)
                moved = any(
                    self.swap(order[0], b) or self.two_opt_star(order[0], b)
                    for b in groups
                    if b != order[0]
                )
            if not moved:
                return True
            dirty = {g for g in groups if self.routes[g] != before[g]}

    # -- perturbation --------------------------------------------------------
    def ruin_recreate(self, rng: np.random.Generator, size: int) -> None:
        m = self.home
        seed = int(rng.integers(0, m))
        near = np.argsort(self.d[seed, :m], kind="stable")[:size]
        removed = set(int(v) for v in near)
        self.routes = [[v for v in r if v not in removed] for r in self.routes]
        self.costs = [self.cost(r) for r in self.routes]
        # Per route its edges (a -> b) and their lengths, kept across the
        # insertions (only the route that gains a target changes): the
        # insertion cost of x on every edge is then d[a, x] + d[x, b] - d[a, b]
        # from x's column and row.
        edges = [self._edges(r) for r in self.routes]
        for x in rng.permutation(np.array(sorted(removed))):
            row = self.d[int(x)]
            col = row  # the distances are exactly symmetric
            best: tuple[float, float, int, int] | None = None
            if self.cap is not None:
                terms = [self.penalised([c]) for c in self.costs]
                total = sum(terms)
            for g, r in enumerate(self.routes):
                a, b, ab = edges[g]
                delta = col[a] + row[b] - ab
                k = int(delta.argmin())
                new = (
                    self.costs[g] + self.e_mo * float(delta[k]) + self.e_p
                    if r
                    else self.cost([int(x)])
                )
                if self.cap is None:
                    cand = list(self.costs)
                    cand[g] = new
                    key = (max(cand), sum(cand), g, k)
                else:
                    key = (total + self.penalised([new]) - terms[g], 0.0, g, k)
                if best is None or key < best:
                    best = key
            assert best is not None
            _, _, g, k = best
            self.routes[g].insert(k, int(x))
            self.costs[g] = self.cost(self.routes[g])
            edges[g] = self._edges(self.routes[g])

    def _edges(self, r: Sequence[int]) -> tuple[IntArray, IntArray, FloatArray]:
        """Route ``r``'s edges as (from, to, length), home at both ends."""
        path = np.array([self.home, *r, self.home])
        a, b = path[:-1], path[1:]
        return a, b, self.d[a, b]


class _Granular(_Search):
    """The search with granular neighbourhoods: moves only towards near targets.

    Each target keeps its ``k`` nearest targets (a neighbour list); relocate,
    swap and 2-opt* are scored only where they join a target to one of them,
    O(n k) per route instead of O(n M), and a local-search pass sweeps every
    route (costliest first) instead of only the costliest. Inside a route,
    2-opt and Or-opt run on the route's own distance block
    (:func:`planner.tours.improve_cycle`). Needs no dense matrix.
    """

    def __init__(
        self,
        d: Distances,
        energy: EnergyModel,
        routes: Sequence[Sequence[int]],
        near: IntArray,
        near_d: FloatArray | None = None,
    ) -> None:
        super().__init__(d, energy, routes)
        self.near = near
        # each target's distances to its near targets, read once (``d``'s own)
        rows = np.arange(len(near), dtype=np.int64)[:, None]
        self.near_d: FloatArray = d[rows, near] if near_d is None else near_d
        size = self.home + 1
        self.route_of = np.full(size, -1, dtype=np.int64)
        self.pos = np.zeros(size, dtype=np.int64)
        self.prev = np.zeros(size, dtype=np.int64)
        self.next = np.zeros(size, dtype=np.int64)
        self.pref = np.zeros(size)  # path length from home to the target
        self.leg_in = np.zeros(size)  # the leg from the target's predecessor
        self.leg_out = np.zeros(size)  # the leg to its successor
        self.total = np.zeros(len(self.routes))
        self.changed: set[int] = set()  # routes changed since the last search
        self.polished: dict[int, tuple[int, ...]] = {}  # route at its last intra
        # don't-look bits by route (:meth:`_looking`): a version per route,
        # raised when it changes, the routes as of those versions, and the
        # versions and the maximum at each route's last best_move
        self.version = np.zeros(len(self.routes), dtype=np.int64)
        self.versioned = [list(r) for r in self.routes]
        self.seen: dict[int, tuple[IntArray, float]] = {}

    def index(self, groups: Sequence[int] | None = None) -> None:
        """Refresh the per-target route, position, neighbours and prefix lengths."""
        for g in range(len(self.routes)) if groups is None else groups:
            r = self.routes[g]
            if not r:
                self.total[g] = 0.0
                continue
            x = np.array(r, dtype=np.int64)
            path = np.concatenate([[self.home], x, [self.home]])
            legs = self.d[path[:-1], path[1:]]
            self.route_of[x] = g
            self.pos[x] = np.arange(len(x))
            self.prev[x] = path[:-2]
            self.next[x] = path[2:]
            self.pref[x] = np.cumsum(legs)[:-1]
            self.leg_in[x] = legs[:-1]
            self.leg_out[x] = legs[1:]
            self.total[g] = float(legs.sum())

    def intra(self, g: int) -> bool:
        """2-opt + Or-opt inside route ``g``; True if it got shorter.

        After the first time only from the targets whose neighbours in the
        route changed since (don't-look bits).
        """
        r = self.routes[g]
        old = self.polished.get(g)
        focus = None if old is None else _changed(old, r, self.home)
        better = False if focus == [] else self.or_opt(g, focus)
        if better:
            self._bump(g)
        self.polished[g] = tuple(self.routes[g])
        return better

    def _rest_max(self, a: int, b: IntArray) -> FloatArray:
        """Per entry of ``b``, the largest cost of the routes other than a and b."""
        c = self.costs
        top = sorted(range(len(c)), key=lambda g: -c[g])[:3]  # stable, as argsort
        top_c = [c[g] for g in top] + [0.0, 0.0, 0.0]
        top += [-1, -1, -1]
        out = np.full(b.shape, top_c[2])
        for t in (1, 0):
            if top[t] != a:
                out = np.where(top[t] != b, top_c[t], out)
        return out

    def best_move(self, a: int) -> tuple[float, str, int, int, int] | None:
        """The best granular move from route ``a``: (score, kind, x, y, variant).

        All five moves (2-opt* both ways, relocate before and after, swap)
        are scored in one ``(5, n, k)`` array; ties go to the first in the
        order (kind, x, y, variant).
        """
        ra = self.routes[a]
        if not ra:
            return None
        d, e_mo, e_p = self.d, self.e_mo, self.e_p
        xs = np.array(ra, dtype=np.int64)
        na = len(xs)
        rows = self._looking(a, xs)
        if rows is not None:
            if len(rows) == 0:
                return None
            xs = xs[rows]
        px, qx = self.prev[xs], self.next[xs]
        ys = self.near[xs]  # (na, k)
        b = self.route_of[ys]
        valid = (b != a) & (b >= 0)
        if not valid.any():
            return None
        total_cost = sum(self.costs)
        costs = np.array(self.costs)
        rest = self._rest_max(a, b)
        X = xs[:, None]
        py, qy = self.prev[ys], self.next[ys]
        d_xy = self.near_d[xs]
        cost_a, cost_b = costs[a], costs[b]
        new_a = np.empty((5, *ys.shape))
        new_b = np.empty((5, *ys.shape))
        # 2-opt*: a[..x] + b[y..] and b[..prev y] + a[next x..] (variant 0), or
        # b[..y] + a[x..] and a[..prev x] + b[next y..] (variant 1)
        nb = self._sizes()[b]
        pos_x, pos_y = self.pos[xs][:, None], self.pos[ys]
        tot_a, tot_b = self.total[a], self.total[b]
        pref_x, pref_y = self.pref[xs][:, None], self.pref[ys]
        home = self.home
        pref_py = np.where(py == home, 0.0, self.pref[py])
        tail_qx = np.where(qx == home, 0.0, tot_a - self.pref[qx])[:, None]
        pref_px = np.where(px == home, 0.0, self.pref[px])[:, None]
        tail_qy = np.where(qy == home, 0.0, tot_b - self.pref[qy])
        len_a = pref_x + d_xy + (tot_b - pref_y)
        len_b = pref_py + d[py, qx[:, None]] + tail_qx
        cnt_a = pos_x + 1 + nb - pos_y
        cnt_b = pos_y + na - pos_x - 1
        new_a[0] = np.where(cnt_a > 0, e_mo * len_a + e_p * cnt_a, 0.0)
        new_b[0] = np.where(cnt_b > 0, e_mo * len_b + e_p * cnt_b, 0.0)
        len_a = pref_y + d_xy + (tot_a - pref_x)
        len_b = pref_px + d[px[:, None], qy] + tail_qy
        cnt_a = pos_y + 1 + na - pos_x
        cnt_b = pos_x + nb - pos_y - 1
        new_a[1] = np.where(cnt_a > 0, e_mo * len_a + e_p * cnt_a, 0.0)
        new_b[1] = np.where(cnt_b > 0, e_mo * len_b + e_p * cnt_b, 0.0)
        # relocate x next to y (before it, or after it)
        d_px_x, d_x_qx = self.leg_in[xs], self.leg_out[xs]
        removal = d_px_x + d_x_qx - d[px, qx]
        new_a[2:4] = np.where(na > 1, cost_a - e_mo * removal - e_p, 0.0)[:, None]
        d_py_y, d_y_qy = self.leg_in[ys], self.leg_out[ys]
        d_py_x, d_x_qy = d[py, X], d[X, qy]
        new_b[2] = cost_b + e_mo * (d_py_x + d_xy - d_py_y) + e_p
        new_b[3] = cost_b + e_mo * (d_xy + d_x_qy - d_y_qy) + e_p
        # swap x and y
        out_x = (d_px_x + d_x_qx)[:, None]
        out_y = d_py_y + d_y_qy
        in_y = d[px[:, None], ys] + d[ys, qx[:, None]]
        in_x = d_py_x + d_x_qy
        new_a[4] = cost_a + e_mo * (in_y - out_x)
        new_b[4] = cost_b + e_mo * (in_x - out_y)
        new_max = np.maximum(np.maximum(new_a, new_b), rest)
        new_sum = total_cost - cost_a - cost_b + new_a + new_b
        score = np.where(valid, self._score(new_max, new_sum), np.inf)
        k = int(np.argmin(score))
        best = float(score.flat[k])
        if not best < 0:
            return None
        c, i, j = np.nonzero(score == best)
        if len(c) > 1:  # a tie: the first in (kind, x, y, variant)
            o = np.lexsort((_VARIANT[c], j, i, _KIND[c]))[0]
            c, i, j = c[o : o + 1], i[o : o + 1], j[o : o + 1]
        ch, at = int(c[0]), int(i[0]) if rows is None else int(rows[i[0]])
        return (best, _KIND_NAME[ch], at, int(j[0]), int(_VARIANT[ch]))

    def _looking(self, a: int, xs: IntArray) -> IntArray | None:
        """The positions of route ``a`` whose moves may have changed since its
        last :meth:`best_move` (None: all of them): don't-look bits by route.

        All of them if ``a`` changed since, is the costliest or the maximum
        rose (a move into another route may then fit under it); else only
        the targets with a near target in a changed route or in the
        costliest (whose moves depend on the other routes' maximum). The
        others' moves lowered neither the maximum nor, under it, the sum then,
        and still do not (unless two routes tie at the maximum).
        """
        seen = self.seen.get(a)
        self.seen[a] = (self.version.copy(), max(self.costs))
        top = int(np.argmax(self.costs))
        if seen is None or seen[0][a] != self.version[a] or a == top:
            return None
        if self.costs[top] > seen[1] + _EPS:
            return None
        changed = self.version != seen[0]
        if not changed.any():
            return np.zeros(0, dtype=np.int64)
        changed[top] = True
        out: IntArray = np.flatnonzero(
            changed[self.route_of[self.near[xs]]].any(axis=1)
        )
        return out

    def _bump(self, g: int) -> None:
        """Route ``g`` changed."""
        self.version[g] += 1
        self.versioned[g] = list(self.routes[g])

    def _sizes(self) -> IntArray:
        return np.array([len(r) for r in self.routes], dtype=np.int64)

    def apply(self, a: int, move: tuple[float, str, int, int, int]) -> int:
        """Apply a move of :meth:`best_move`; returns the other route."""
        _, kind, i, j, v = move
        ra = self.routes[a]
        x = ra[i]
        y = int(self.near[x, j])
        b = int(self.route_of[y])
        rb = self.routes[b]
        k = int(self.pos[y])
        if kind == "relocate":
            ra.pop(i)
            rb.insert(k + v, x)
        elif kind == "swap":
            ra[i], rb[k] = y, x
        elif v == 0:
            self.routes[a], self.routes[b] = ra[: i + 1] + rb[k:], rb[:k] + ra[i + 1 :]
        else:
            self.routes[a], self.routes[b] = rb[: k + 1] + ra[i:], ra[:i] + rb[k + 1 :]
        for g in (a, b):
            self.costs[g] = self.cost(self.routes[g])
        self.index((a, b))
        self._bump(a)
        self._bump(b)
        return b

    def ruin_recreate(self, rng: np.random.Generator, size: int) -> None:
        before = [list(r) for r in self.routes]
        super().ruin_recreate(rng, size)
        self.changed = {g for g, r in enumerate(self.routes) if r != before[g]} or set(
            range(len(self.routes))
        )

    def _near_routes(self, groups: set[int]) -> set[int]:
        """The routes holding a near target of a target of ``groups``."""
        xs = [v for g in groups for v in self.routes[g]]
        if not xs:
            return set(groups)
        return {int(b) for b in np.unique(self.route_of[self.near[xs]])} | groups

    def local_search(self, should_stop: Callable[[], bool] | None = None) -> bool:
        """Sweeps of the granular moves; each sweep scores only the routes near
        a route that changed (all of them at first), costliest first."""
        self.index()
        for g, r in enumerate(self.routes):  # ruined, or set from outside
            if r != self.versioned[g]:
                self._bump(g)
        dirty = self.changed if self.changed else set(range(len(self.routes)))
        self.changed = set()
        while True:
            # costliest first: a search cut short has then shortened the
            # routes that set the maximum (the routes are independent here)
            for g in sorted(dirty, key=lambda g: (-self.costs[g], g)):
                if should_stop is not None and should_stop():
                    self.index(sorted(dirty))
                    return False
                self.intra(g)
            if dirty:
                self.index(sorted(dirty))
            active = self._near_routes(dirty) | {int(np.argmax(self.costs))}
            dirty = set()
            for a in sorted(active, key=lambda g: (-self.costs[g], g)):
                if should_stop is not None and should_stop():
                    return False
                move = self.best_move(a)
                if move is not None:
                    dirty |= {a, self.apply(a, move)}
            if not dirty:
                return True


def _changed(old: Sequence[int], new: Sequence[int], home: int) -> list[int]:
    """Positions in ``new`` (``len(new)`` for home) whose route neighbours differ."""
    if not new:
        return [] if not old else [0]
    size = home + 1
    p_new = np.array([home, *new, home], dtype=np.int64)
    lo = np.full(size, -1, dtype=np.int64)
    hi = np.full(size, -1, dtype=np.int64)
    if old:
        p_old = np.array([home, *old, home], dtype=np.int64)
        a, b = p_old[:-2], p_old[2:]
        lo[p_old[1:-1]], hi[p_old[1:-1]] = np.minimum(a, b), np.maximum(a, b)
        lo[home], hi[home] = min(old[0], old[-1]), max(old[0], old[-1])
    a, b = p_new[:-2], p_new[2:]
    x = p_new[1:-1]
    moved = (lo[x] != np.minimum(a, b)) | (hi[x] != np.maximum(a, b))
    out = [int(i) for i in np.flatnonzero(moved)]
    if lo[home] != min(new[0], new[-1]) or hi[home] != max(new[0], new[-1]):
        out.append(len(new))
    return out


def split_giant_tour(
    d: Distances, energy: EnergyModel, tours: Sequence[Sequence[int]]
) -> list[list[int]]:
    """Route first, cluster second: cut one giant tour into balanced routes.

    The giant tour is the given tours joined in the given order (the caller
    sorts them by bearing from home). It is cut into at most ``len(tours)``
    consecutive pieces, each closed through home, minimising the largest
    piece cost: bisection on that cost with greedy packing, which is exact
    because a piece's cost only grows when it gains a target at either end
    (triangle inequality).
    """
    n_groups = len(tours)
    giant = [v for t in tours for v in t]
    home = len(d) - 1
    if len(giant) < 2 or n_groups < 2:
        return [list(t) for t in tours]
    g = np.array(giant)
    step = np.concatenate([[0.0], np.cumsum(d[g[:-1], g[1:]])])  # path length to i
    from_home = [float(x) for x in d[home, g]]
    step_l = [float(x) for x in step]
    e_mo, e_p = energy.move_j_per_m, energy.measure_j

    def piece(i: int, j: int) -> float:  # cost of giant[i..j] inclusive
        length = from_home[i] + step_l[j] - step_l[i] + from_home[j]
        return e_mo * length + e_p * (j - i + 1)

    def pack(limit: float) -> list[tuple[int, int]] | None:
        pieces, i = [], 0
        while i < len(g):
            if piece(i, i) > limit:
                return None
            j = i
            while j + 1 < len(g) and piece(i, j + 1) <= limit:
                j += 1
            pieces.append((i, j))
            i = j + 1
            if len(pieces) > n_groups:
                return None
        return pieces

    lo = max(piece(i, i) for i in range(len(g)))
    hi = piece(0, len(g) - 1)
    best = pack(hi)
    for _ in range(60):
        mid = (lo + hi) / 2.0
        got = pack(mid)
        if got is None:
            lo = mid
        else:
            hi, best = mid, got
    assert best is not None
    routes = [giant[i : j + 1] for i, j in best]
    return routes + [[] for _ in range(n_groups - len(routes))]


def _lex_better(a: tuple[float, float], b: tuple[float, float]) -> bool:
    """``a`` lower than ``b`` on (max, sum), with the search's tolerance."""
    return a[0] < b[0] - _EPS or (abs(a[0] - b[0]) <= _EPS and a[1] < b[1] - _EPS)


def neighbour_lists(d: Distances, k: int = _NEAR) -> IntArray:
    """Each target's ``k`` nearest other targets, ``(M, k)`` (fewer if M <= k).

    From the dense matrix, exactly; on demand, the nearest by triple centroid
    (a KD-tree; the transport distance is at least the centroids' distance)
    among ``3 k``, re-ranked by the true distance.
    """
    m = len(d) - 1
    k = min(k, m - 1)
    if k < 1:
        return np.zeros((m, 0), dtype=np.int64)
    if isinstance(d, TripleDistances):
        from scipy.spatial import cKDTree  # loaded by TDCA at this size anyway

        c = d.triples.mean(axis=1)
        wide = min(3 * k + 1, m)
        _, cand = cKDTree(c).query(c, k=wide)
        cand = np.asarray(cand, dtype=np.int64)[:, 1:]
        rows = np.repeat(np.arange(m), wide - 1).reshape(m, wide - 1)
        dist = d.pairs(rows.ravel(), cand.ravel()).reshape(m, wide - 1)
        dist = np.where(cand == rows, np.inf, dist)
        pick = np.argsort(dist, axis=1, kind="stable")[:, :k]
        out: IntArray = np.take_along_axis(cand, pick, axis=1)
        return out
    block = np.array(d[:m, :m], dtype=np.float64)
    np.fill_diagonal(block, np.inf)
    near: IntArray = np.argsort(block, axis=1, kind="stable")[:, :k].astype(np.int64)
    return near


def fair_routes(
    d: Distances,
    energy: EnergyModel,
    start: Sequence[Sequence[int]],
    rng: np.random.Generator,
    *,
    max_rounds: int,
    stop: StopCriterion | None = None,
    on_local_optimum: Callable[[Sequence[Sequence[int]]], None] | None = None,
    until_stop: bool = False,
) -> FairResult:
    """Improve ``start`` routes on distance matrix ``d`` (home last).

    ``on_local_optimum`` (for analysis, e.g. ``scripts/route_pool.py``) sees
    the routes after every local search, before acceptance.
    """
    rounds = 0

    def seen() -> None:
        if on_local_optimum is not None:
            on_local_optimum(search.routes)

    def cut() -> bool:
        return stop is not None and stop(rounds)

    m = len(d) - 1
    if m >= GRANULAR_FROM:
        near = neighbour_lists(d)
        near_d = d[np.arange(m, dtype=np.int64)[:, None], near]

        def make(routes: Sequence[Sequence[int]]) -> _Search:
            return _Granular(d, energy, routes, near, near_d)
    else:

        def make(routes: Sequence[Sequence[int]]) -> _Search:
            return _Search(d, energy, routes)

    first = make(start)
    split = make(split_giant_tour(d, energy, start))
    search = split if split.objective() < first.objective() else first
    stopped_by = "converged" if m < 2 or len(start) < 2 else "iterations"
    if not search.local_search(cut):
        stopped_by = "stop"
    seen()
    best_routes = [list(r) for r in search.routes]
    best_obj = current_obj = search.objective()
    current_routes = best_routes
    # From PENALISED_FROM targets the small search's rounds lower a penalised
    # total: the sum of the route costs plus _OVER_WEIGHT times their excess
    # over a cap just below the best maximum (a distance-constrained problem;
    # a solution under the cap is a new best). The others keep (max, sum).
    penalise = m >= PENALISED_FROM and not isinstance(search, _Granular)

    def new_cap() -> float:
        """Set the cap below the best maximum; the current routes' total under it."""
        search.cap = best_obj[0] * (1.0 - _CAP_BELOW)
        return search.penalised([search.cost(r) for r in current_routes])

    current_total = new_cap() if penalise else 0.0
    # Ruin about a third of the targets (up to 25): on paper-style scenarios
    # (60 targets, 4 groups) this beat a quarter and an eighth.
    size = max(2, min(_RUIN_MAX, round(0.35 * m)))
    # The rounds run in cycles of about CYCLE_ROUNDS (the budget split
    # evenly), one annealing schedule each, each from the best routes found;
    # with `until_stop` (and a stop criterion) the cycles go on until it fires.
    anytime = until_stop and stop is not None and max_rounds > 0
    cycles = max(1, -(-max_rounds // CYCLE_ROUNDS))
    cycle = max(1, -(-max_rounds // cycles))
    while stopped_by == "iterations" and (anytime or rounds < max_rounds):
        if cut():
            stopped_by = "stop"
            break
        if rounds and rounds % cycle == 0:  # a new cycle, from the best
            current_routes, current_obj = best_routes, best_obj
            search.routes = [list(r) for r in current_routes]
            search.costs = [search.cost(r) for r in search.routes]
            if penalise:
                current_total = new_cap()
        search.ruin_recreate(rng, size)
        finished = search.local_search(cut)
        seen()
        # Simulated-annealing acceptance (the temperature falls geometrically
        # from 1 % to 0.05 % of the best maximum over a cycle): accepting
        # slightly worse solutions lets the search leave a local optimum that
        # ruin-and-recreate alone returns to.
        temperature = (
            best_obj[0] * _T_START * (_T_END / _T_START) ** ((rounds % cycle) / cycle)
        )
        slack = -temperature * np.log(max(float(rng.random()), 1e-300))
        rounds += 1
        obj = search.objective()
        if _lex_better(obj, best_obj):
            best_routes, best_obj = [list(r) for r in search.routes], obj
            if penalise:
                current_total = new_cap()
        if penalise:
            accept = search.penalised() < current_total + slack
        else:
            accept = _lex_better(obj, current_obj) or obj[0] < current_obj[0] + slack
        if accept:
            current_routes, current_obj = [list(r) for r in search.routes], obj
            if penalise:
                current_total = search.penalised()
        else:
            search.routes = [list(r) for r in current_routes]
            search.costs = [search.cost(r) for r in search.routes]
        if not finished:
            stopped_by = "stop"
    return FairResult(
        routes=tuple(tuple(r) for r in best_routes),
        rounds=rounds,
        stopped_by=stopped_by,
    )


def route_objective(
    d: Distances, energy: EnergyModel, routes: Sequence[Sequence[int]]
) -> tuple[float, float]:
    """``(max, sum)`` of Lemma 1's route costs on ``d`` (home last): the
    objective the search lowers, for choosing between starts."""
    return _Search(d, energy, routes).objective()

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
   split of them, whichever is better.
2. Local search to a local optimum of ``(max group cost, sum of costs)``
   (lexicographic; a group's cost is Lemma 1's ``e_mo · length + e_p · |tour|``
   on this distance), with these moves: 2-opt inside a route; relocate a
   target from the costliest route into the best position of another; swap
   two targets between the costliest route and another; 2-opt* (exchange the
   tails of the costliest route and another).
3. Ruin and recreate: remove a cluster of nearby targets (seeded choice) and
   reinsert each where it raises the objective least, then local search.
   The result is accepted by simulated annealing on the maximum (temperature
   falling over the round budget), and the best solution seen is kept.

On paper-style scenarios (60 targets, 4 groups, 100 rounds) annealing gave
about 0.5 % lower maximum energy than keeping only improvements; longer runs
(1000-3000 rounds) gained nothing more, so the round budget is not the limit.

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
from planner.triples import home_bottleneck, home_transport
from planner.types import EnergyModel, FloatArray

__all__ = ["FairResult", "StopCriterion", "fair_routes", "triple_matrix"]

IntArray = npt.NDArray[np.int64]
StopCriterion = Callable[[int], bool]
"""Called with the number of ruin-and-recreate rounds done; True to stop."""

_EPS = 1e-7
_BLOCK_LEGS = 2_000_000
_T_START, _T_END = 0.01, 0.0005  # annealing temperatures, share of the best max


def triple_matrix(
    triples: FloatArray, home_extra_m: FloatArray, *, metric: str = "transport"
) -> FloatArray:
    """``(M+1, M+1)`` distances between triples, home at index ``M``.

    ``metric`` is ``"transport"`` or ``"bottleneck"``; ``home_extra_m`` (M,) is
    added to each target's distance from home. Built in blocks of rows from
    the nine anchor-to-anchor legs of every pair (the six bijections reuse
    them), about 2·10^6 legs at a time: O(M^2) time, O(M) extra memory per row.
    """
    trip = np.asarray(triples, dtype=np.float64)
    m = len(trip)
    d = np.zeros((m + 1, m + 1))
    rows = max(1, _BLOCK_LEGS // (9 * max(m, 1)))
    for lo in range(0, m, rows):
        a = trip[lo : lo + rows]  # (r, 3, 2)
        diff = a[:, :, None, None, :] - trip[None, None, :, :, :]
        legs = np.sqrt((diff * diff).sum(axis=-1))  # (r, 3, m, 3): |a_k - b_l|
        best = np.full((len(a), m), np.inf)
        for p in PERMUTATIONS:  # slot k flies leg |a_k - b_p(k)|
            l0, l1, l2 = legs[:, 0, :, p[0]], legs[:, 1, :, p[1]], legs[:, 2, :, p[2]]
            if metric == "transport":
                np.minimum(best, l0 + l1 + l2, out=best)
            else:
                np.minimum(best, np.maximum(np.maximum(l0, l1), l2), out=best)
        d[lo : lo + len(a), :m] = best / 3.0 if metric == "transport" else best
    d[:m, :m] = np.minimum(d[:m, :m], d[:m, :m].T)  # exact symmetry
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
        self, d: FloatArray, energy: EnergyModel, routes: Sequence[Sequence[int]]
    ) -> None:
        self.d = d
        self.home = len(d) - 1
        self.e_mo = energy.move_j_per_m
        self.e_p = energy.measure_j
        self.routes = [list(r) for r in routes]
        self.costs = [self.cost(r) for r in self.routes]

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

    def _score(self, new_max: FloatArray, new_sum: FloatArray) -> FloatArray:
        """Lexicographic (max, sum) improvement as one number: < 0 is better."""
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
        best: tuple[float, int, int, int] | None = None
        for b in range(len(self.routes)):
            if b == a:
                continue
            pb = np.array([self.home, *self.routes[b], self.home])
            delta = (
                d[pb[None, :-1], xs[:, None]]
                + d[xs[:, None], pb[None, 1:]]
                - d[pb[None, :-1], pb[None, 1:]]
            )  # (na, nb + 1)
            pos = delta.argmin(axis=1)
            extra = delta[np.arange(len(xs)), pos]
            if self.routes[b]:
                new_b = self.costs[b] + self.e_mo * extra + self.e_p
            else:
                new_b = self.e_mo * 2.0 * d[self.home, xs] + self.e_p
            others = [c for g, c in enumerate(self.costs) if g not in (a, b)]
            rest_max = max(others) if others else 0.0
            new_max = np.maximum(np.maximum(new_a, new_b), rest_max)
            score = self._score(new_max, new_a + new_b + sum(others))
            i = int(score.argmin())
            if score[i] < 0 and (best is None or score[i] < best[0]):
                best = (float(score[i]), b, i, int(pos[i]))
        if best is None:
            return False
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
        rest_sum = sum(others)
        new_max = np.maximum(np.maximum(new_a, new_b), rest_max)
        new_sum = new_a + new_b + rest_sum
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
        new_sum = new_a + new_b + sum(others)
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
            col, row = self.d[:, int(x)], self.d[int(x)]
            best: tuple[float, float, int, int] | None = None
            for g, r in enumerate(self.routes):
                a, b, ab = edges[g]
                delta = col[a] + row[b] - ab
                k = int(delta.argmin())
                new = (
                    self.costs[g] + self.e_mo * float(delta[k]) + self.e_p
                    if r
                    else self.cost([int(x)])
                )
                cand = list(self.costs)
                cand[g] = new
                key = (max(cand), sum(cand), g, k)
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


def split_giant_tour(
    d: FloatArray, energy: EnergyModel, tours: Sequence[Sequence[int]]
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
    e_mo, e_p = energy.move_j_per_m, energy.measure_j

    def piece(i: int, j: int) -> float:  # cost of giant[i..j] inclusive
        length = float(d[home, g[i]] + step[j] - step[i] + d[g[j], home])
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


def fair_routes(
    d: FloatArray,
    energy: EnergyModel,
    start: Sequence[Sequence[int]],
    rng: np.random.Generator,
    *,
    max_rounds: int,
    stop: StopCriterion | None = None,
    on_local_optimum: Callable[[Sequence[Sequence[int]]], None] | None = None,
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

    first = _Search(d, energy, start)
    split = _Search(d, energy, split_giant_tour(d, energy, start))
    search = split if split.objective() < first.objective() else first
    m = len(d) - 1
    stopped_by = "converged" if m < 2 or len(start) < 2 else "iterations"
    if not search.local_search(cut):
        stopped_by = "stop"
    seen()
    best_routes = [list(r) for r in search.routes]
    best_obj = current_obj = search.objective()
    current_routes = best_routes
    # Ruin about a third of the targets (up to 25): on paper-style scenarios
    # (60 targets, 4 groups) this beat a quarter and an eighth.
    size = max(2, min(25, round(0.35 * m)))
    while stopped_by == "iterations" and rounds < max_rounds:
        if cut():
            stopped_by = "stop"
            break
        search.ruin_recreate(rng, size)
        finished = search.local_search(cut)
        seen()
        # Simulated-annealing acceptance on the maximum (the temperature falls
        # geometrically from 1 % to 0.05 % of the best maximum over the round
        # budget): accepting slightly worse solutions lets the search leave a
        # local optimum that ruin-and-recreate alone returns to.
        temperature = (
            best_obj[0]
            * _T_START
            * (_T_END / _T_START) ** (rounds / max(max_rounds, 1))
        )
        draw = float(rng.random())
        rounds += 1
        obj = search.objective()
        if _lex_better(obj, best_obj):
            best_routes, best_obj = [list(r) for r in search.routes], obj
        if _lex_better(obj, current_obj) or obj[0] < current_obj[0] - (
            temperature * np.log(max(draw, 1e-300))
        ):
            current_routes, current_obj = [list(r) for r in search.routes], obj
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

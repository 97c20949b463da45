"""Lower bounds on the maximum vehicle energy of any feasible plan.

Both hold for every plan that measures each anchor of the given anchor set
once (the anchors are fixed input, or placed by the planner before routing),
with closed tours from home, and for any allocation of targets to groups:

- ``farthest-anchor``: the vehicle that measures at anchor ``a`` flies from
  home to ``a`` and back, so its tour is at least ``2 |a|`` long (triangle
  inequality), and it measures at least once: ``2 e_mo |a| + e_p``.
- ``spanning-tree average``: the N closed tours all pass through home, so
  their union is a connected graph on home and every anchor and its total
  length is at least that of the Euclidean MST on those points; there are
  exactly 3M measurements; the maximum is at least the mean:
  ``(e_mo W(MST(home + anchors)) + 3 M e_p) / N``. (This is the paper's
  Lemma 3 with the vehicles' real points instead of the group centroids.)
- ``shared-pair``: among any N'+1 targets two share a group (pigeonhole), and
  each of that group's UAVs then flies home -> an anchor of one -> an anchor
  of the other -> home. So the maximum is at least the smallest, over the
  pairs of the set, of ``P(i, j) = min over bijections of the longest such
  triangle``, times e_mo, plus two measurements. Any set is valid; a greedy
  max-min choice makes the bound large.
- ``far-forest``: take the targets whose anchors are on average at least
  ``rho`` from home (set S). Per group, the mean of its three routes is at
  least the group's tour in the transport metric of anchor triples
  (:mod:`planner.triples`), hence at least ``2 rho`` plus a spanning tree of
  the S-targets it visits. If k groups share S, their trees form a spanning
  forest of S with k parts, at least the MST of S minus its k-1 heaviest
  edges (W_k); some group's mean UAV then costs at least
  ``e_mo (2 rho + W_k / k) + e_p |S| / k``. The bound is the minimum over
  k = 1..N', maximised over rho. With S a single target it is the
  farthest-target bound; with rho = 0 it is Lemma 3 on triples.
- ``far-partition``: restrict an optimal plan to a set K of targets. Each
  group g keeps the block ``Q_g`` of K it measures, and by the triangle
  inequality each of its UAVs flies at least its own route through its
  anchors of ``Q_g`` in the same order and slots; so its longest UAV flies at
  least ``L(Q)`` = the min over orders and slot bijections of the longest such
  route, which is at least ``L`` of any subset (exactly computed for subsets
  of at most three targets). Each UAV of g measures ``|G_g| >= |Q_g|`` times,
  and the ``|G_g|`` add up to M. So the optimum is at least
  ``max(max_g e_mo L(Q_g) + e_p |Q_g|, (e_mo sum_g L(Q_g) + e_p M) / N')``
  (the maximum is at least the mean) for the induced partition of K into at
  most N' blocks, hence at least the minimum of that over all partitions,
  which a branch and bound finds exactly. K is grown in a greedy max-min
  order under ``P`` from the farthest target while the search stays within a
  fixed node budget; the value of the largest K searched to the end is kept
  (deterministic). It contains the farthest-target bound (K of one target)
  and the pigeonhole of ``shared-pair`` on its own candidate set.

- ``far-tours``: the same far set S, with the groups' tours in full: if k
  groups visit S, their tours restricted to S and home (shortcuts, triangle
  inequality) are k closed tours from home through every S-target, whose
  length L is at least a Held-Karp relaxation (a spanning forest of S with k
  trees plus the 2k cheapest home edges, under Lagrangian node penalties
  that push every degree to 2, improved by subgradient steps). Each group's
  mean UAV flies at least its transport tour, so some group's mean UAV costs
  at least ``(e_mo L + e_p |S|) / k``; the bound is the minimum over k. Its
  value at zero penalties is at least far-forest's (home edges of S are at
  least ``rho`` long); subgradient steps run on the :data:`_LAGRANGE_SETS`
  best far sets. On paper-style scenarios (1 000 targets, 10 groups) it is
  the best bound, about 5 % above far-forest.

``shared-pair`` and ``far-partition`` use dense M x M pair triangles and are
skipped above :data:`DENSE_LIMIT` targets (they are never the best bound
there on paper-style scenarios); ``far-forest`` and ``far-tours`` use the
dense transport matrix and Prim's O(M^2) MST, and are skipped above
:data:`LAGRANGE_LIMIT`.

Under a time limit (``time_left``, :func:`lower_bounds`) the farthest-anchor
bound is always computed and each costlier one only when its estimated cost
(:func:`bound_costs_s`) fits in the time left or is below
:data:`FREE_BOUND_S`; the bounds computed then say in their ``why`` which
were skipped (the gap reported is then to a weaker bound).

Every vehicle also pays the sortie's climb and descent
(:func:`planner.energy.sortie_j`, the same constant for all), so each bound
above holds with that constant added; with the paper's model it is 0.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable

import numpy as np
import numpy.typing as npt

from planner.allocate import PERMUTATIONS
from planner.energy import sortie_j
from planner.tdca import minimum_spanning_tree
from planner.triples import TripleDistances, home_transport
from planner.types import EnergyModel, FloatArray, LowerBound

__all__ = [
    "DENSE_LIMIT",
    "FREE_BOUND_S",
    "LAGRANGE_LIMIT",
    "bound_costs_s",
    "lower_bounds",
]

IntArray = npt.NDArray[np.int64]

DENSE_LIMIT = 500
_RHO_STEPS = 40
_RHO_STEPS_LARGE = 20  # far sets tried above DENSE_LIMIT targets (Prim each)
_STARTS = 24
_PARTITION_MAX = 20  # candidate targets of far-partition at most
_PARTITION_NODES = 800  # branch-and-bound nodes, summed over the growing K
LAGRANGE_LIMIT = 1500
"""Up to this many targets far-forest and far-tours run (dense M x M distances)."""
_LAGRANGE_STEPS = 30
_LAGRANGE_WORK = 2.5e7  # fewer steps on big far sets: steps * |S|^2 at most this
_LAGRANGE_START = 0.05  # first step, share of the median nearest-target distance
_LAGRANGE_DECAY = 0.9
_LAGRANGE_SETS = 1  # far sets given subgradient steps
FREE_BOUND_S = 0.1
"""A bound estimated to cost less than this (s) is computed whatever the time
left: it fits in the time limit's margin (:data:`planner.stop.TIME_LIMIT_MARGIN`
of the default 1 s limit is 0.05 s; this is the bounds' whole share at 120
targets)."""
# Cost models (CPU seconds on the 2-core development machine, 2026-12-17,
# load 8-14): the MST of 3M + 1 points about 25 us a point (0.68 s at 10 000
# targets), shared-pair + far-partition 3.5 us x M^2 (0.3 s at 300, 0.65 s at
# 500), far-forest + far-tours 1.2 us x M^2 (1.1 s at 1 000, 2.1 s at 1 500).
_MST_S_PER_POINT = 25e-6
_DENSE_S_PER_PAIR = 3.5e-6
_FAR_S_PER_PAIR = 1.2e-6


def _pair_triangles(triples: FloatArray) -> FloatArray:
    """``P[i, j]``: min over bijections of the longest home-a-b-home triangle.

    The diagonal is infinite: a target is never a pair with itself.
    """
    m = len(triples)
    r = np.linalg.norm(triples, axis=-1)  # (m, 3)
    out = np.zeros((m, m))
    for i in range(m):
        b = triples[:, PERMUTATIONS, :]  # (m, 6, 3, 2)
        side = np.linalg.norm(b - triples[i][None, None, :, :], axis=-1)  # (m, 6, 3)
        tri = r[i][None, None, :] + side + r[:, PERMUTATIONS]
        out[i] = tri.max(axis=2).min(axis=1)
    out = np.minimum(out, out.T)
    np.fill_diagonal(out, np.inf)
    return out


def _dispersed(p: FloatArray, count: int, start: int) -> list[int]:
    """A greedy max-min set of ``count`` targets under ``p``, grown from ``start``."""
    chosen = [start]
    while len(chosen) < count:
        gain = p[:, chosen].min(axis=1)
        gain[chosen] = -1.0
        chosen.append(int(np.argmax(gain)))
    return chosen


def _shared_pair(p: FloatArray, n_groups: int, energy: EnergyModel) -> float:
    """Pigeonhole: of N'+1 targets two share a group (see the module docstring)."""
    m = len(p)
    if m <= n_groups:
        return 0.0
    # greedy dispersion from several starts (any set gives a valid bound)
    starts = np.argsort(-np.where(np.isinf(p), -1.0, p).max(axis=1))[:_STARTS]
    worst = 0.0
    for s in starts:
        chosen = _dispersed(p, n_groups + 1, int(s))
        worst = max(worst, float(p[np.ix_(chosen, chosen)].min()))
    return energy.move_j_per_m * worst + 2.0 * energy.measure_j


def _triple_lengths(tr: FloatArray) -> FloatArray:
    """``(n, 3, 3, 2)`` target triples -> min over orders and slots of the longest route.

    The three cyclic orders home -> A -> B -> C -> home (reversal gives the
    same lengths); UAV k takes anchor k of the first target (the UAVs are
    interchangeable), and every pair of bijections of the other two is tried.
    """
    best = np.full(len(tr), np.inf)
    for i, j, k in ((0, 1, 2), (0, 2, 1), (1, 0, 2)):
        a, b, c = tr[:, i], tr[:, j][:, PERMUTATIONS], tr[:, k][:, PERMUTATIONS]
        ab = np.linalg.norm(b - a[:, None], axis=-1)  # (n, 6, 3)
        bc = np.linalg.norm(c[:, None] - b[:, :, None], axis=-1)  # (n, 6, 6, 3)
        route = (
            np.linalg.norm(a, axis=-1)[:, None, None, :]
            + ab[:, :, None, :]
            + bc
            + np.linalg.norm(c, axis=-1)[:, None, :, :]
        )
        best = np.minimum(best, route.max(axis=3).min(axis=(1, 2)))
    return best


class _NodeBudget(Exception):
    """The branch and bound ran out of nodes (its result would not be exact)."""


def _min_partition(
    single: FloatArray,
    pair: FloatArray,
    triple: dict[tuple[int, int, int], float],
    n_groups: int,
    n_targets: int,
    energy: EnergyModel,
    budget: list[int],
) -> float:
    """Exact min over partitions of the candidates of the far-partition value."""
    e_mo, e_p = energy.move_j_per_m, energy.measure_j
    k_all = len(single)
    members: list[list[int]] = []
    lengths: list[float] = []
    best = np.inf

    def value(ls: list[float], sizes: list[int]) -> float:
        top = max(e_mo * x + e_p * n for x, n in zip(ls, sizes, strict=True))
        mean = (e_mo * sum(ls) + e_p * n_targets) / n_groups
        return max(top, mean)

    def grow(i: int) -> None:
        nonlocal best
        budget[0] -= 1
        if budget[0] < 0:
            raise _NodeBudget
        if i == k_all:
            best = min(best, value(lengths, [len(g) for g in members]))
            return
        options = []
        for g, group in enumerate(members):
            grown = max(
                lengths[g],
                single[i],
                *(pair[i, j] for j in group),
                *(triple[(j, h, i)] for j, h in itertools.combinations(group, 2)),
            )
            ls = [*lengths[:g], grown, *lengths[g + 1 :]]
            sizes = [len(x) + (h == g) for h, x in enumerate(members)]
            options.append((value(ls, sizes), g, grown))
        if len(members) < n_groups:
            ls = [*lengths, float(single[i])]
            options.append(
                (value(ls, [*(len(x) for x in members), 1]), -1, float(single[i]))
            )
        for v, g, grown in sorted(options):
            if v >= best:
                break
            if g < 0:
                members.append([i])
                lengths.append(grown)
                grow(i + 1)
                members.pop()
                lengths.pop()
            else:
                old = lengths[g]
                members[g].append(i)
                lengths[g] = grown
                grow(i + 1)
                members[g].pop()
                lengths[g] = old

    grow(0)
    return float(best)


def _far_partition(
    triples: FloatArray, p: FloatArray, n_groups: int, energy: EnergyModel
) -> float:
    """The far-partition bound (module docstring); ``p`` from :func:`_pair_triangles`."""
    m = len(triples)
    reach = np.linalg.norm(triples, axis=-1).max(axis=1)
    order = _dispersed(p, min(m, _PARTITION_MAX), int(np.argmax(reach)))
    tr = triples[order]
    single = 2.0 * reach[order]
    pair = p[np.ix_(order, order)]
    combos = list(itertools.combinations(range(len(order)), 3))
    lengths = _triple_lengths(tr[np.array(combos)]) if combos else np.zeros(0)
    triple = dict(zip(combos, (float(x) for x in lengths), strict=True))
    budget = [_PARTITION_NODES]
    best = energy.move_j_per_m * float(single[0]) + energy.measure_j
    for k in range(n_groups + 1, len(order) + 1):
        try:
            value = _min_partition(
                single[:k], pair[:k, :k], triple, n_groups, m, energy, budget
            )
        except _NodeBudget:
            break
        best = max(best, value)
    return best


def _prim_edges(d: FloatArray) -> FloatArray:
    """Edge weights of the MST of a dense symmetric matrix (Prim, O(n^2))."""
    n = len(d)
    if n < 2:
        return np.zeros(0)
    best = d[0].copy()
    used = np.zeros(n, dtype=bool)
    used[0] = True
    best[0] = np.inf
    edges = []
    for _ in range(n - 1):
        k = int(np.argmin(np.where(used, np.inf, best)))
        edges.append(best[k])
        used[k] = True
        best = np.minimum(best, d[k])
    return np.array(edges)


def _transport_matrix(triples: FloatArray) -> FloatArray:
    """Dense ``(M, M)`` transport distances (each pair computed once)."""
    m = len(triples)
    t = np.zeros((m, m))
    if m > 1:
        i, j = np.triu_indices(m, k=1)
        t[i, j] = TripleDistances(triples, np.zeros(m), metric="transport").pairs(i, j)
        t[j, i] = t[i, j]
    return t


def _far_bounds(
    triples: FloatArray, n_groups: int, energy: EnergyModel
) -> tuple[float, float]:
    """The far-forest and far-tours bounds (module docstring)."""
    m = len(triples)
    t = _transport_matrix(triples)
    reach = home_transport(triples)
    order = np.argsort(-reach, kind="stable")
    best = 0.0
    tours: list[tuple[float, int]] = []
    zero = np.zeros(m)
    # sorted(set()), not np.unique: that imports numpy.ma (30 ms) on first use
    steps = _RHO_STEPS if m <= DENSE_LIMIT else _RHO_STEPS_LARGE
    sizes = sorted(set(np.linspace(1, m, min(m, steps)).astype(int).tolist()))
    for size in sizes:
        members = order[:size]
        rho = float(reach[members].min())
        sub = t[np.ix_(members, members)]
        weights = np.sort(_prim_edges(sub))[::-1]
        total = float(weights.sum())
        value = np.inf
        for k in range(1, min(n_groups, size) + 1):
            forest = total - float(weights[: k - 1].sum())
            value = min(
                value,
                energy.move_j_per_m * (2.0 * rho + forest / k)
                + energy.measure_j * size / k,
            )
        best = max(best, float(value))
        if size > 1:
            home = reach[members]
            lengths = _tours_lengths(weights, home, zero[:size], n_groups)
            tours.append((_tours_value(lengths, size, energy), size))
    far_tours = max((v for v, _ in tours), default=0.0)
    # Held-Karp subgradient steps on the most promising far sets
    for _, size in sorted(tours, reverse=True)[:_LAGRANGE_SETS]:
        members = order[:size]
        far_tours = max(
            far_tours,
            _lagrangian_tours(
                t[np.ix_(members, members)], reach[members], n_groups, energy
            ),
        )
    return best, max(far_tours, best)


def _prim(c: FloatArray) -> tuple[IntArray, IntArray, FloatArray]:
    """MST of a dense symmetric matrix (Prim, O(n^2)): edges (u, v) and weights."""
    n = len(c)
    best = c[0].copy()
    parent = np.zeros(n, dtype=np.int64)
    used = np.zeros(n, dtype=bool)
    used[0] = True
    best[0] = np.inf
    us = np.zeros(n - 1, dtype=np.int64)
    vs = np.zeros(n - 1, dtype=np.int64)
    ws = np.zeros(n - 1)
    for e in range(n - 1):
        k = int(np.argmin(best))
        us[e], vs[e], ws[e] = parent[k], k, best[k]
        used[k] = True
        best[k] = np.inf
        row = c[k]
        better = (row < best) & ~used
        best[better] = row[better]
        parent[better] = k
    return us, vs, ws


def _tours_lengths(
    weights: FloatArray, home: FloatArray, pi: FloatArray, n_groups: int
) -> FloatArray:
    """Per k = 1..K, a lower bound of the length of k closed tours from home.

    ``weights`` are the MST edges under the penalised costs ``d_ij + pi_i +
    pi_j``. Without home, k tours are k paths covering every target: a
    spanning forest of k trees, at least that MST minus its k-1 heaviest
    edges; home adds 2k edges, at least the 2k cheapest (``home + pi``) with
    no target used more than twice. Every target has degree 2, so the value
    minus ``2 sum pi`` bounds the tours' length for any ``pi`` (Held-Karp).
    """
    heavy = np.sort(weights)[::-1]
    k_max = min(n_groups, len(home))
    cut = np.concatenate([[0.0], np.cumsum(heavy)])[:k_max]  # k-1 heaviest
    near = np.repeat(np.sort(home + pi), 2)
    depot = np.cumsum(near)[1 : 2 * k_max : 2]  # 2k cheapest home edges
    out: FloatArray = float(heavy.sum()) - cut + depot - 2.0 * float(pi.sum())
    return out


def _tours_value(lengths: FloatArray, n_targets: int, energy: EnergyModel) -> float:
    """min over k of ``(e_mo L_k + e_p |S|) / k``: some busy group's mean UAV."""
    k = np.arange(1, len(lengths) + 1)
    value = (energy.move_j_per_m * lengths + energy.measure_j * n_targets) / k
    return float(value.min())


def _lagrangian_tours(
    c: FloatArray, home: FloatArray, n_groups: int, energy: EnergyModel
) -> float:
    """far-tours on one far set: the best of up to :data:`_LAGRANGE_STEPS` subgradient steps.

    Each step moves the penalties by the degree excess (degree - 2) of the
    minimising k's relaxed structure, with a step that shrinks whenever the
    value falls.
    """
    m = len(c)
    e_mo, e_p = energy.move_j_per_m, energy.measure_j
    pi = np.zeros(m)
    best = 0.0
    off = c + np.diag(np.full(m, np.inf))
    step = _LAGRANGE_START * float(np.median(off.min(axis=1)))
    last = -np.inf
    k_all = np.arange(1, min(n_groups, m) + 1)
    steps = max(5, min(_LAGRANGE_STEPS, int(_LAGRANGE_WORK / max(m, 1) ** 2)))
    for _ in range(steps):
        us, vs, ws = _prim(c + pi[:, None] + pi[None, :])
        lengths = _tours_lengths(ws, home, pi, n_groups)
        value = (e_mo * lengths + e_p * m) / k_all
        k = int(np.argmin(value))
        best = max(best, float(value[k]))
        heavy = np.argsort(-ws, kind="stable")[k:]  # the forest's edges
        deg = np.bincount(us[heavy], minlength=m) + np.bincount(vs[heavy], minlength=m)
        near_home = np.repeat(np.argsort(home + pi, kind="stable"), 2)[: 2 * (k + 1)]
        deg += np.bincount(near_home, minlength=m)
        g = deg - 2
        if not g.any():
            break
        if value[k] < last:
            step *= _LAGRANGE_DECAY
        last = float(value[k])
        pi = pi + step * g
    return best


def bound_costs_s(n_targets: int) -> dict[str, float]:
    """Estimated seconds of each bound beyond ``farthest-anchor`` for
    ``n_targets`` targets (0 where it is not computed at that size)."""
    m = n_targets
    return {
        "spanning-tree average": _MST_S_PER_POINT * (3 * m + 1),
        "shared-pair and far-partition": _DENSE_S_PER_PAIR * m * m
        if m <= DENSE_LIMIT
        else 0.0,
        "far-forest and far-tours": _FAR_S_PER_PAIR * m * m
        if m <= LAGRANGE_LIMIT
        else 0.0,
    }


def lower_bounds(
    anchors_xy: FloatArray,
    n_uavs: int,
    energy: EnergyModel,
    *,
    altitude_m: float,
    time_left: Callable[[], float] | None = None,
) -> tuple[LowerBound, ...]:
    """Every bound for ``(M, 3, 2)`` anchors (home at the origin).

    ``altitude_m`` is the flight altitude: the sortie's vertical energy, paid
    by every vehicle, is added to each bound (nothing with the paper's model).
    ``time_left`` (seconds, e.g. :meth:`planner.stop.TimeLimit.remaining_s`):
    a bound beyond the farthest anchor's is computed only when its estimate
    (:func:`bound_costs_s`) is below :data:`FREE_BOUND_S` or fits in the time
    left; the others are named as skipped in each ``why``.
    """
    bounds = _horizontal_bounds(anchors_xy, n_uavs, energy, time_left)
    vertical = sortie_j(energy, altitude_m)
    if not vertical:
        return bounds
    return tuple(
        LowerBound(name=b.name, energy_j=b.energy_j + vertical, why=b.why)
        for b in bounds
    )


def _horizontal_bounds(
    anchors_xy: FloatArray,
    n_uavs: int,
    energy: EnergyModel,
    time_left: Callable[[], float] | None = None,
) -> tuple[LowerBound, ...]:
    """The bounds of the module docstring, without the sortie's vertical energy."""
    pts = np.asarray(anchors_xy, dtype=np.float64).reshape(-1, 2)
    if len(pts) == 0:
        return (LowerBound(name="empty", energy_j=0.0, why="no targets"),)
    costs = bound_costs_s(len(pts) // 3)
    skipped: list[str] = []

    def fits(name: str) -> bool:
        cost = costs[name]
        if time_left is None or cost < FREE_BOUND_S or cost <= time_left():
            return True
        skipped.append(name)
        return False

    bounds = _bounds_within(pts, n_uavs, energy, fits)
    if not skipped:
        return bounds
    note = (
        f" (weaker than it could be: {', '.join(skipped)} skipped to keep --time-limit)"
    )
    return tuple(
        LowerBound(name=b.name, energy_j=b.energy_j, why=b.why + note) for b in bounds
    )


def _bounds_within(
    pts: FloatArray,
    n_uavs: int,
    energy: EnergyModel,
    fits: Callable[[str], bool],
) -> tuple[LowerBound, ...]:
    """The bounds ``fits`` allows (asked once each, cheapest first), horizontal."""
    far = float(np.linalg.norm(pts, axis=1).max())
    farthest = LowerBound(
        name="farthest-anchor",
        energy_j=2.0 * energy.move_j_per_m * far + energy.measure_j,
        why="the vehicle measuring at the farthest anchor flies there and back "
        "and measures at least once",
    )
    bounds = [farthest]
    if fits("spanning-tree average"):
        mst = minimum_spanning_tree(np.vstack([np.zeros(2), pts]))
        w = sum(e[2] for e in mst)
        bounds.append(
            LowerBound(
                name="spanning-tree average",
                energy_j=(energy.move_j_per_m * w + energy.measure_j * len(pts))
                / n_uavs,
                why="all tours meet at home, so together they are at least as "
                "long as the MST of home and all anchors; the maximum is at "
                "least the mean",
            )
        )
    m = len(pts) // 3
    triples = pts.reshape(m, 3, 2)
    n_groups = n_uavs // 3
    dense = m <= DENSE_LIMIT and fits("shared-pair and far-partition")
    if dense:
        p = _pair_triangles(triples)
        bounds.append(
            LowerBound(
                name="shared-pair",
                energy_j=_shared_pair(p, n_groups, energy),
                why="of any N'+1 targets two share a group, whose UAVs each fly "
                "home -> both targets -> home",
            )
        )
    if m <= LAGRANGE_LIMIT and fits("far-forest and far-tours"):
        forest, tours = _far_bounds(triples, n_groups, energy)
        bounds.append(
            LowerBound(
                name="far-forest",
                energy_j=forest,
                why="groups reaching the far targets fly out and back and span "
                "those targets with a forest in the anchor-triple metric",
            )
        )
        bounds.append(
            LowerBound(
                name="far-tours",
                energy_j=tours,
                why="the groups reaching the far targets fly closed tours through "
                "them from home, at least their Held-Karp (Lagrangian) bound in "
                "the anchor-triple metric; some group's mean UAV flies 1/k of it",
            )
        )
    if dense:
        bounds.append(
            LowerBound(
                name="far-partition",
                energy_j=_far_partition(triples, p, n_groups, energy),
                why="an optimal plan splits a set of far targets among the groups; "
                "each block costs its group at least its best route through the "
                "block, and the groups' hover adds up to M measurements",
            )
        )
    return tuple(bounds)

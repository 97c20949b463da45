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

The last two use dense M x M distances and are skipped above
:data:`DENSE_LIMIT` targets.
"""

from __future__ import annotations

import numpy as np

from planner.allocate import PERMUTATIONS
from planner.tdca import minimum_spanning_tree
from planner.triples import home_transport, transport
from planner.types import EnergyModel, FloatArray, LowerBound

__all__ = ["DENSE_LIMIT", "lower_bounds"]

DENSE_LIMIT = 1500
_RHO_STEPS = 40
_STARTS = 24


def _pair_triangles(triples: FloatArray) -> FloatArray:
    """``P[i, j]``: min over bijections of the longest home-a-b-home triangle."""
    m = len(triples)
    r = np.linalg.norm(triples, axis=-1)  # (m, 3)
    out = np.zeros((m, m))
    for i in range(m):
        b = triples[:, PERMUTATIONS, :]  # (m, 6, 3, 2)
        side = np.linalg.norm(b - triples[i][None, None, :, :], axis=-1)  # (m, 6, 3)
        tri = r[i][None, None, :] + side + r[:, PERMUTATIONS]
        out[i] = tri.max(axis=2).min(axis=1)
    return np.minimum(out, out.T)


def _dispersed(p: FloatArray, count: int, start: int) -> list[int]:
    """A greedy max-min set of ``count`` targets under ``p``, grown from ``start``."""
    chosen = [start]
    while len(chosen) < count:
        gain = p[:, chosen].min(axis=1)
        gain[chosen] = -1.0
        chosen.append(int(np.argmax(gain)))
    return chosen


def _shared_pair(triples: FloatArray, n_groups: int, energy: EnergyModel) -> float:
    """Pigeonhole: of N'+1 targets two share a group (see the module docstring)."""
    m = len(triples)
    if m <= n_groups:
        return 0.0
    p = _pair_triangles(triples)
    np.fill_diagonal(p, np.inf)
    # greedy dispersion from several starts (any set gives a valid bound)
    starts = np.argsort(-np.where(np.isinf(p), -1.0, p).max(axis=1))[:_STARTS]
    worst = 0.0
    for s in starts:
        chosen = _dispersed(p, n_groups + 1, int(s))
        worst = max(worst, float(p[np.ix_(chosen, chosen)].min()))
    return energy.move_j_per_m * worst + 2.0 * energy.measure_j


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


def _far_forest(triples: FloatArray, n_groups: int, energy: EnergyModel) -> float:
    m = len(triples)
    t = np.zeros((m, m))
    for i in range(m):
        t[i] = transport(triples[i], triples)
    t = np.minimum(t, t.T)
    reach = home_transport(triples)
    order = np.argsort(-reach)
    best = 0.0
    sizes = np.unique(np.linspace(1, m, min(m, _RHO_STEPS)).astype(int))
    for size in sizes:
        members = order[:size]
        rho = float(reach[members].min())
        weights = np.sort(_prim_edges(t[np.ix_(members, members)]))[::-1]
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
    return best


def lower_bounds(
    anchors_xy: FloatArray, n_uavs: int, energy: EnergyModel
) -> tuple[LowerBound, ...]:
    """Both bounds for ``(M, 3, 2)`` anchors (home at the origin)."""
    pts = np.asarray(anchors_xy, dtype=np.float64).reshape(-1, 2)
    if len(pts) == 0:
        return (LowerBound(name="empty", energy_j=0.0, why="no targets"),)
    far = float(np.linalg.norm(pts, axis=1).max())
    farthest = LowerBound(
        name="farthest-anchor",
        energy_j=2.0 * energy.move_j_per_m * far + energy.measure_j,
        why="the vehicle measuring at the farthest anchor flies there and back "
        "and measures at least once",
    )
    mst = minimum_spanning_tree(np.vstack([np.zeros(2), pts]))
    w = sum(e[2] for e in mst)
    average = LowerBound(
        name="spanning-tree average",
        energy_j=(energy.move_j_per_m * w + energy.measure_j * len(pts)) / n_uavs,
        why="all tours meet at home, so together they are at least as long as "
        "the MST of home and all anchors; the maximum is at least the mean",
    )
    bounds = [farthest, average]
    m = len(pts) // 3
    if m <= DENSE_LIMIT:
        triples = pts.reshape(m, 3, 2)
        n_groups = n_uavs // 3
        bounds.append(
            LowerBound(
                name="shared-pair",
                energy_j=_shared_pair(triples, n_groups, energy),
                why="of any N'+1 targets two share a group, whose UAVs each fly "
                "home -> both targets -> home",
            )
        )
        bounds.append(
            LowerBound(
                name="far-forest",
                energy_j=_far_forest(triples, n_groups, energy),
                why="groups reaching the far targets fly out and back and span "
                "those targets with a forest in the anchor-triple metric",
            )
        )
    return tuple(bounds)

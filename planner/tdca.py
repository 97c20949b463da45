"""Subproblem 1 by TDCA: tree decomposition (paper Alg. 1) + Christofides (Alg. 2).

The cities are the targets' anchor centroids; each group flies a closed tour
home -> its cities -> home.

Reading of Alg. 1 (the pseudocode is ambiguous; these are our choices):

1. The MST is computed on the Delaunay graph of the centroids (the Euclidean
   MST is a subgraph of the Delaunay triangulation, so nothing is lost). Home
   is not a tree vertex: it joins each subtree's tour in Alg. 2, as in the
   proof of Lemma 1.
2. Edges are tried in descending weight order; cutting one splits a subtree in
   two, and the cut is kept only if both parts keep at least ``I`` vertices
   (line 8, ``min(num(n)) > I`` read with ``I`` counted from 0, so the first
   round allows single-target subtrees). Cutting stops at N' subtrees (line 13).
3. The rounds ``I = 1 .. (M-1)/N'`` (line 4) raise that size floor while the
   balance test of line 5 fails, and the last decomposition is the result.
   We evaluate the test on the decomposition the round produced (otherwise
   the first round, with no subtrees yet, could never cut for N' = 2), with
   the subtree cost of Lemma 1, ``W(tr) = e_mo * w(tr) + e_p * |tr|`` (edge
   weight plus vertex weight): "unbalanced" means ``max W > sum W / (N' - 1)``.
   For N' = 2 the test always passes, so the first round's cut is kept.
4. Fewer targets than groups: every target becomes its own subtree and the
   remaining groups stay home (empty tours).

Alg. 2 is Christofides on the complete graph of home + the subtree, the
cycle rotated to start at home. Up to :data:`EXACT_CHRISTOFIDES_LIMIT`
targets it is networkx's (exact minimum-weight matching of the odd vertices,
the 3/2 guarantee); larger subtrees, where networkx's pure-Python blossom
costs seconds each, get :mod:`planner.christofides` (numpy MST, greedy +
2-opt matching: an approximation, no 3/2 guarantee, tours within a few per
cent of the exact path's either way; on neighbour lists past
:data:`planner.christofides.DENSE_LIMIT` targets).

Alg. 1 runs each round as one vectorised scan (:func:`_cut`); the rounds
stop at the first balanced decomposition, or after ``(M-1)/N'`` of them.

The paper's approximation ratio (Theorems 1-2) is not claimed: its proof drops
the legs from home, and one far target already breaks it.

The MST is first computed without scipy (``import scipy.spatial`` takes about
0.45 s, as long as a default plan's search): :func:`minimum_spanning_tree`
explains why that gives the same edges whenever it is used; past
:data:`_DENSE_MST_LIMIT` points Kruskal runs on the Delaunay edges, in the
reference's order (:func:`_delaunay_mst`). networkx stays
imported here, at the top: Christofides needs it in nearly every plan, and an
import inside :func:`planner.solve.plan` would eat into ``--time-limit``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import networkx as nx
import numpy as np
import numpy.typing as npt

from planner.christofides import christofides_cycle
from planner.tours import quick_tour
from planner.types import EnergyModel, FloatArray, GroupTour

__all__ = [
    "EXACT_CHRISTOFIDES_LIMIT",
    "QUICK_TOUR_S_PER_PAIR",
    "candidate_edges",
    "christofides_order",
    "decompose_tree",
    "minimum_spanning_tree",
    "tdca",
    "tdca_within",
]

EXACT_CHRISTOFIDES_LIMIT = 100
"""Subtrees up to this many targets get Christofides with the exact matching
(networkx's blossom: 0.1 s at 100 targets, cubic: 2-3 s at 250); larger ones
the numpy Christofides with an approximate matching (:mod:`planner.christofides`,
about 20 ms at 250). Paper-sized plans (60-120 targets, 4 groups: subtrees of
at most 63 in ten seeds) stay on the exact path."""
QUICK_TOUR_S_PER_PAIR = 2.5e-6
"""Estimated seconds of :func:`planner.tours.quick_tour` per squared target
count (CPU on the 2-core development machine: 0.04 s at 125 targets, 20 s
for one subtree of about 3 000)."""
_COMPLETE_GRAPH_LIMIT = 2000
# Up to this many points the MST is tried without Delaunay (O(n^2) memory).
_DENSE_MST_LIMIT = 1000
# Clearances (relative to an edge's squared length, and to the squared extent
# of the points) that a Gabriel edge must keep for Qhull to be certain to
# have it: far above Qhull's rounding, which is ~1e-13 of the squared extent.
_GABRIEL_REL = 1e-6
_GABRIEL_ABS = 1e-10
# No two points may be closer than this (squared, relative to the extent).
_DISTINCT_REL = 1e-9


def candidate_edges(points_xy: FloatArray) -> list[tuple[int, int]]:
    """Edges that contain a Euclidean MST: Delaunay edges, or all pairs.

    Points Qhull drops as coincident or coplanar are joined to their nearest
    triangulation vertex. Collinear or tiny inputs fall back to the complete
    graph (or a joggled triangulation past a few thousand points).
    """
    return [(int(a), int(b)) for a, b in _candidate_array(points_xy).tolist()]


def _candidate_array(points_xy: FloatArray) -> npt.NDArray[np.int64]:
    """:func:`candidate_edges` as a sorted ``(E, 2)`` array, ``a < b`` per row."""
    from scipy.spatial import Delaunay, QhullError  # ~0.45 s: only when needed

    n = len(points_xy)
    if n < 2:
        return np.zeros((0, 2), dtype=np.int64)
    if n <= 3:
        return np.array(np.triu_indices(n, 1), dtype=np.int64).T
    try:
        tri = Delaunay(points_xy)
    except QhullError:
        if n <= _COMPLETE_GRAPH_LIMIT:
            return np.array(np.triu_indices(n, 1), dtype=np.int64).T
        tri = Delaunay(points_xy, qhull_options="QJ")
    simplices = np.asarray(tri.simplices, dtype=np.int64)
    coplanar = np.asarray(tri.coplanar, dtype=np.int64).reshape(-1, 3)
    pairs = np.vstack(
        [
            simplices[:, [0, 1]],
            simplices[:, [1, 2]],
            simplices[:, [0, 2]],
            coplanar[:, [0, 2]],  # (point, simplex, nearest vertex)
        ]
    )
    pairs.sort(axis=1)
    code = np.unique(pairs[:, 0] * n + pairs[:, 1])  # sorted by (a, b)
    return np.column_stack([code // n, code % n])


def minimum_spanning_tree(points_xy: FloatArray) -> list[tuple[int, int, float]]:
    """Euclidean MST (a forest only if there is a single point) as weighted edges.

    The reference is Kruskal (networkx, :func:`_networkx_mst`) on
    :func:`candidate_edges`: edges
    sorted by weight, ties in ``(a, b)`` order, i.e. the unique MST under the
    strict order ``(weight, a, b)``. :func:`_dense_mst` finds the unique MST
    of *all* pairs under that same order, with the same weights. The two
    agree whenever the dense tree's edges are all candidate edges (a spanning
    tree of the candidates that is minimum among all pairs is minimum among
    the candidates), and that is certain when each of its edges is a Gabriel
    edge with a clear margin (no other point in or near the circle on the
    edge as diameter): such an edge is in every Delaunay triangulation Qhull
    can compute, and no point is then near enough to another for Qhull to
    drop it. Otherwise (duplicates, near-cocircular points, more than
    :data:`_DENSE_MST_LIMIT` points) Kruskal on the candidates runs
    (:func:`_delaunay_mst`: the reference's order and weights, compiled).
    """
    dense = _dense_mst(points_xy)
    return dense if dense is not None else _delaunay_mst(points_xy)


def _dense_mst(points_xy: FloatArray) -> list[tuple[int, int, float]] | None:
    """Prim under the order ``(weight, a, b)`` on all pairs, or None (see above)."""
    pts = np.asarray(points_xy, dtype=np.float64)
    n = len(pts)
    if n < 2:
        return []
    if n > _DENSE_MST_LIMIT:
        return None
    dx = pts[:, None, 0] - pts[None, :, 0]
    dy = pts[:, None, 1] - pts[None, :, 1]
    d2 = dx * dx + dy * dy
    extent2 = float(np.max(np.sum(pts * pts, axis=1))) + 1.0
    if float((d2 + np.diag(np.full(n, np.inf))).min()) <= _DISTINCT_REL * extent2:
        return None  # points this close may be merged by Qhull
    dist = np.sqrt(d2)  # |p - q| as _edge_length computes it
    inside = np.zeros(n, dtype=bool)
    inside[0] = True
    best_w = dist[0].copy()  # lightest edge from the tree to each vertex ...
    best_u = np.zeros(n, dtype=np.int64)  # ... and its tree end
    idx = np.arange(n)
    edges: list[tuple[int, int]] = []
    for _ in range(n - 1):
        out = idx[~inside]
        w = best_w[out]
        tied = out[w == w.min()]
        if len(tied) > 1:  # the smallest (min end, max end) among equal weights
            lo = np.minimum(best_u[tied], tied)
            hi = np.maximum(best_u[tied], tied)
            tied = tied[np.lexsort((hi, lo))[:1]]
        v = int(tied[0])
        u = int(best_u[v])
        edges.append((min(u, v), max(u, v)))
        inside[v] = True
        # does the edge (v, x) come before the current best edge of x?
        w_new = dist[v]
        lo_new, hi_new = np.minimum(v, idx), np.maximum(v, idx)
        lo_old, hi_old = np.minimum(best_u, idx), np.maximum(best_u, idx)
        better = (w_new < best_w) | (
            (w_new == best_w)
            & ((lo_new < lo_old) | ((lo_new == lo_old) & (hi_new < hi_old)))
        )
        better &= ~inside
        best_w[better] = w_new[better]
        best_u[better] = v
    a = np.array([e[0] for e in edges], dtype=np.int64)
    b = np.array([e[1] for e in edges], dtype=np.int64)
    # Gabriel with a margin: |p - r|^2 + |q - r|^2 - |p - q|^2 is twice the
    # clearance of r outside the circle on pq as diameter.
    clear = d2[a] + d2[b] - d2[a, b][:, None]
    clear[np.arange(n - 1), a] = np.inf
    clear[np.arange(n - 1), b] = np.inf
    margin = _GABRIEL_REL * d2[a, b] + _GABRIEL_ABS * extent2
    if not bool(np.all(clear > margin[:, None])):
        return None
    out_edges = []
    for p, q in sorted(edges):
        w = _edge_length(pts, p, q)  # the reference's weight
        if w != float(dist[p, q]):
            return None  # this numpy's norm rounds differently: no shortcut
        out_edges.append((p, q, w))
    return out_edges


def _delaunay_mst(points_xy: FloatArray) -> list[tuple[int, int, float]]:
    """Kruskal on the Delaunay candidate edges, exactly as :func:`_networkx_mst`.

    The same order ``(weight, a, b)`` and the same weights: numpy's row-wise
    norm, checked bit for bit against :func:`_edge_length`, the reference's,
    on every tree edge (any mismatch: the reference runs).
    With all weights distinct the MST is unique and scipy's compiled Kruskal
    finds it; with ties, union-find in that order here.
    """
    pts = np.asarray(points_xy, dtype=np.float64)
    n = len(pts)
    cand = _candidate_array(pts)
    if n < 2 or len(cand) == 0:
        return []
    a, b = cand[:, 0], cand[:, 1]
    w = np.linalg.norm(pts[a] - pts[b], axis=1)
    order = np.lexsort((b, a, w))
    ws = w[order]
    chosen: npt.NDArray[np.int64]
    if bool(np.all(ws[1:] > ws[:-1])) and ws[0] > 0.0:
        from scipy.sparse import coo_matrix
        from scipy.sparse.csgraph import minimum_spanning_tree as sparse_mst

        tree = sparse_mst(coo_matrix((w, (a, b)), shape=(n, n))).tocoo()
        chosen = np.lexsort((tree.col, tree.row))
        ta = np.asarray(tree.row, dtype=np.int64)[chosen]
        tb = np.asarray(tree.col, dtype=np.int64)[chosen]
        if len(ta) != n - 1:  # disconnected candidates: cannot happen, be safe
            return _networkx_mst(points_xy)
    else:
        parent = list(range(n))

        def find(x: int) -> int:
            while parent[x] != x:
                parent[x] = parent[parent[x]]
                x = parent[x]
            return x

        picked: list[tuple[int, int]] = []
        for p, q in zip(a[order].tolist(), b[order].tolist(), strict=True):
            rp, rq = find(p), find(q)
            if rp != rq:
                parent[rp] = rq
                picked.append((p, q))
                if len(picked) == n - 1:
                    break
        picked.sort()
        ta = np.array([e[0] for e in picked], dtype=np.int64)
        tb = np.array([e[1] for e in picked], dtype=np.int64)
    out: list[tuple[int, int, float]] = []
    tw = np.linalg.norm(pts[ta] - pts[tb], axis=1)
    for p, q, wv in zip(ta.tolist(), tb.tolist(), tw.tolist(), strict=True):
        ref = _edge_length(points_xy, p, q)
        if ref != wv:
            return _networkx_mst(points_xy)  # this numpy rounds differently
        out.append((p, q, ref))
    return out


def _edge_length(points_xy: FloatArray, a: int, b: int) -> float:
    """``|p_a - p_b|`` as the row-wise :func:`numpy.linalg.norm` computes it:
    ``sqrt(dx * dx + dy * dy)``, each step rounded. The 1-D norm is BLAS's dot
    product, whose rounding (a fused multiply-add or not) depends on the
    machine, so it would make the reference's weights machine-dependent."""
    dx = float(points_xy[a][0]) - float(points_xy[b][0])
    dy = float(points_xy[a][1]) - float(points_xy[b][1])
    return math.sqrt(dx * dx + dy * dy)


def _networkx_mst(points_xy: FloatArray) -> list[tuple[int, int, float]]:
    """The reference: networkx Kruskal on the Delaunay candidate edges."""
    g = nx.Graph()
    g.add_nodes_from(range(len(points_xy)))
    for a, b in candidate_edges(points_xy):
        g.add_edge(a, b, weight=_edge_length(points_xy, a, b))
    tree = nx.minimum_spanning_tree(g, weight="weight", algorithm="kruskal")
    return sorted(
        (min(a, b), max(a, b), float(w)) for a, b, w in tree.edges(data="weight")
    )


@dataclass(frozen=True, slots=True)
class _RootedTree:
    """The MST rooted at vertex 0: parents, Euler-tour intervals, subtree sizes."""

    parent: npt.NDArray[np.int64]
    tin: npt.NDArray[np.int64]
    tout: npt.NDArray[np.int64]
    size: npt.NDArray[np.int64]

    @classmethod
    def build(cls, n: int, edges: Sequence[tuple[int, int, float]]) -> _RootedTree:
        adj: list[list[int]] = [[] for _ in range(n)]
        for a, b, _ in edges:
            adj[a].append(b)
            adj[b].append(a)
        parent = np.full(n, -1, dtype=np.int64)
        tin = np.zeros(n, dtype=np.int64)
        tout = np.zeros(n, dtype=np.int64)
        size = np.ones(n, dtype=np.int64)
        order: list[int] = []
        stack = [0]
        seen = np.zeros(n, dtype=bool)
        seen[0] = True
        while stack:  # iterative preorder
            v = stack.pop()
            tin[v] = len(order)
            order.append(v)
            for w in sorted(adj[v], reverse=True):
                if not seen[w]:
                    seen[w] = True
                    parent[w] = v
                    stack.append(w)
        for v in reversed(order):
            if parent[v] >= 0:
                size[parent[v]] += size[v]
        tout[:] = tin + size - 1
        return cls(parent, tin, tout, size)


@dataclass(frozen=True, slots=True)
class _Edges:
    """The MST's edges in Alg. 1's scan order (descending ``(-weight, a, b)``).

    ``child`` is each edge's lower end in the rooted tree (cutting the edge
    cuts off the child's subtree) and ``side`` the smaller side it could
    leave, ``min(size, n - size)``: no floor above it can cut the edge.
    """

    child: npt.NDArray[np.int64]
    side: npt.NDArray[np.int64]

    @classmethod
    def build(
        cls, n: int, edges_desc: Sequence[tuple[int, int, float]], tree: _RootedTree
    ) -> _Edges:
        a = np.array([e[0] for e in edges_desc], dtype=np.int64)
        b = np.array([e[1] for e in edges_desc], dtype=np.int64)
        child = np.where(tree.parent[b] == a, b, a)
        size = tree.size[child]
        return cls(child, np.minimum(size, n - size))


def _cut(
    n: int,
    edges: _Edges,
    n_groups: int,
    floor: int,
    tree: _RootedTree,
) -> npt.NDArray[np.int64]:
    """Cut heaviest-first while both sides keep >= ``floor`` vertices (Alg. 1, 6-14).

    Returns, per vertex, the cut root (top vertex) of its subtree.

    The scan is the paper's: edges in descending weight order, each tested
    once against the cuts made before it. It runs vectorised from one cut to
    the next: the edges that ``floor`` cannot reject outright (``side``) are
    tested together under the current cuts, and the first that passes is
    cut. Each edge keeps ``inner``, the vertices of its child's subtree cut
    off below it, so the part it would cut off is ``size - inner``; its
    component is the cut root above its child (``owner``, per Euler index).
    Cost per round: O(K * cuts) numpy for the K edges with ``side >= floor``.
    """
    tin, tout, size = tree.tin, tree.tout, tree.size
    keep = np.flatnonzero(edges.side >= floor)
    c = edges.child[keep]
    c_tin, c_tout, c_size = tin[c], tout[c], size[c]
    inner = np.zeros(len(c), dtype=np.int64)
    owner = np.zeros(n, dtype=np.int64)  # by Euler index: cut root above
    comp = np.zeros(n, dtype=np.int64)  # by cut root: vertices in its component
    comp[0] = n
    roots, pos = 1, 0
    while roots < n_groups and pos < len(c):
        top = owner[c_tin[pos:]]
        below = c_size[pos:] - inner[pos:]
        hits = np.flatnonzero((below >= floor) & (comp[top] - below >= floor))
        if len(hits) == 0:
            break
        h = int(hits[0])
        v, t, cut_off = int(c[pos + h]), int(top[h]), int(below[h])
        seg = owner[tin[v] : tout[v] + 1]  # a view: the cut subtree's part of t
        seg[seg == t] = v
        comp[v] = cut_off
        comp[t] -= cut_off
        # edges on the path from t down to v (exclusive) now hold v's part below
        rest = slice(pos + h + 1, None)
        path = (
            (c_tin[rest] >= tin[t]) & (c_tin[rest] < tin[v]) & (c_tout[rest] >= tout[v])
        )
        inner[rest][path] += cut_off
        roots += 1
        pos += h + 1
    by_vertex: npt.NDArray[np.int64] = owner[tin]  # owner was indexed by tin
    return by_vertex


def decompose_tree(
    points_xy: FloatArray,
    mst: Sequence[tuple[int, int, float]],
    n_groups: int,
    energy: EnergyModel,
) -> list[list[int]]:
    """Alg. 1: split the MST into at most ``n_groups`` subtrees (vertex lists)."""
    parts = _decompose(points_xy, mst, n_groups, energy)
    assert parts is not None  # no stop criterion: never cut
    return parts


def _decompose(
    points_xy: FloatArray,
    mst: Sequence[tuple[int, int, float]],
    n_groups: int,
    energy: EnergyModel,
    stop: Callable[[], bool] | None = None,
) -> list[list[int]] | None:
    """:func:`decompose_tree`, with ``stop`` polled before each round (None: cut)."""
    n = len(points_xy)
    if n == 0:
        return []
    if n_groups == 1:
        return [list(range(n))]
    edges_desc = sorted(mst, key=lambda e: (-e[2], e[0], e[1]))
    tree = _RootedTree.build(n, mst)
    scan = _Edges.build(n, edges_desc, tree)
    ea = np.array([e[0] for e in mst], dtype=np.int64)
    eb = np.array([e[1] for e in mst], dtype=np.int64)
    ew = np.array([e[2] for e in mst])
    owner = np.zeros(n, dtype=np.int64)
    for floor in range(1, max(1, (n - 1) // n_groups) + 1):
        if stop is not None and stop():
            return None
        owner = _cut(n, scan, n_groups, floor, tree)
        kept = owner[ea] == owner[eb]
        w = np.bincount(owner[ea][kept], weights=ew[kept], minlength=n)
        count = np.bincount(owner, minlength=n)
        used = count > 0
        cost = energy.move_j_per_m * w[used] + energy.measure_j * count[used]
        if cost.max() <= cost.sum() / (n_groups - 1):
            break
    order = np.argsort(owner, kind="stable")
    bounds = np.flatnonzero(np.diff(owner[order])) + 1
    return sorted(part.tolist() for part in np.split(order, bounds))


def christofides_order(
    points_xy: FloatArray,
    members: Sequence[int],
    *,
    exact_limit: int = EXACT_CHRISTOFIDES_LIMIT,
) -> tuple[int, ...]:
    """Alg. 2: closed tour home -> members -> home; returns the members in order.

    Up to ``exact_limit`` members: networkx's Christofides (exact matching,
    the 3/2 guarantee). Above: :func:`planner.christofides.christofides_cycle`
    (numpy; greedy + 2-opt matching, no guarantee claimed).
    """
    if len(members) <= 2:
        return tuple(members)
    nodes = [-1, *members]  # -1 is home at the origin
    xy = np.vstack([np.zeros(2), points_xy[list(members)]])
    if len(members) > exact_limit:
        return tuple(nodes[i] for i in christofides_cycle(xy)[1:])
    g = nx.complete_graph(len(nodes))
    d = np.linalg.norm(xy[:, None, :] - xy[None, :, :], axis=-1)
    for a, b in g.edges:
        g[a][b]["weight"] = float(d[a, b])
    cycle = nx.approximation.christofides(g, weight="weight")[:-1]
    start = cycle.index(0)
    cycle = cycle[start:] + cycle[:start]
    return tuple(nodes[i] for i in cycle[1:])


def tdca(
    centroids_xy: FloatArray,
    n_groups: int,
    energy: EnergyModel,
    *,
    christofides_limit: int | None = None,
) -> tuple[GroupTour, ...]:
    """TDCA for Subproblem 1: one closed tour per group (empty for idle groups).

    Groups are numbered by their subtree's smallest target index, so the
    result does not depend on set iteration order. ``christofides_limit``
    (None: no limit, the paper's Alg. 2 everywhere: exact matching up to
    :data:`EXACT_CHRISTOFIDES_LIMIT` targets, approximate above, see
    :func:`christofides_order`) hands subtrees larger than it
    :func:`planner.tours.quick_tour` (nearest neighbour + 2-opt + Or-opt)
    instead of Christofides; only ``fair``'s start uses it.
    """
    found = tdca_within(
        centroids_xy, n_groups, energy, christofides_limit=christofides_limit
    )
    assert found is not None  # no stop criterion: never cut
    return found[0]


def tdca_within(
    centroids_xy: FloatArray,
    n_groups: int,
    energy: EnergyModel,
    *,
    christofides_limit: int | None = None,
    stop: Callable[[], bool] | None = None,
    time_left: Callable[[], float] | None = None,
) -> tuple[tuple[GroupTour, ...], int] | None:
    """:func:`tdca` under a stop criterion, polled before each round of
    Alg. 1 and before each subtree's tour.

    None: ``stop`` came during Alg. 1 (no decomposition yet). Otherwise the
    tours, and how many subtrees got their tour after ``stop`` came: those
    get the numpy Christofides (:mod:`planner.christofides`, a few ms per
    hundred targets) instead of the quick tour or the exact matching. So
    does a subtree whose quick tour is estimated (:data:`QUICK_TOUR_S_PER_PAIR`)
    to take longer than ``time_left()`` (the quick tour cannot be cut: 20 s
    of CPU for one subtree of a few thousand targets). The MST before Alg. 1
    is one step (0.2 s at 10 000 targets).
    """
    mst = minimum_spanning_tree(centroids_xy)
    parts = _decompose(centroids_xy, mst, n_groups, energy, stop)
    if parts is None:
        return None
    tours: list[tuple[int, ...]] = []
    late = 0
    for part in sorted(parts):
        if late or (stop is not None and stop()):
            late += 1
            tours.append(christofides_order(centroids_xy, part, exact_limit=0))
        elif christofides_limit is not None and len(part) > christofides_limit:
            if time_left is not None and QUICK_TOUR_S_PER_PAIR * len(part) ** 2 > (
                time_left()
            ):
                tours.append(christofides_order(centroids_xy, part, exact_limit=0))
            else:
                tours.append(quick_tour(centroids_xy, part))
        else:
            tours.append(christofides_order(centroids_xy, part))
    tours += [()] * (n_groups - len(tours))
    groups = tuple(GroupTour(group=g, target_order=t) for g, t in enumerate(tours))
    return groups, late

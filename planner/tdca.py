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

Alg. 2 is networkx's Christofides on the complete graph of home + the subtree
(networkx needs the complete graph for the odd-vertex matching; the subtrees
are small). The cycle is rotated to start at home.

The paper's approximation ratio (Theorems 1-2) is not claimed: its proof drops
the legs from home, and one far target already breaks it.

The MST is first computed without scipy (``import scipy.spatial`` takes about
0.45 s, as long as a default plan's search): :func:`minimum_spanning_tree`
explains why that gives the same edges whenever it is used. networkx stays
imported here, at the top: Christofides needs it in nearly every plan, and an
import inside :func:`planner.solve.plan` would eat into ``--time-limit``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import networkx as nx
import numpy as np
import numpy.typing as npt

from planner.tours import quick_tour
from planner.types import EnergyModel, FloatArray, GroupTour

__all__ = [
    "candidate_edges",
    "christofides_order",
    "decompose_tree",
    "minimum_spanning_tree",
    "tdca",
]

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
    from scipy.spatial import Delaunay, QhullError  # ~0.45 s: only when needed

    n = len(points_xy)
    if n < 2:
        return []
    if n <= 3:
        return [(i, j) for i in range(n) for j in range(i + 1, n)]
    try:
        tri = Delaunay(points_xy)
    except QhullError:
        if n <= _COMPLETE_GRAPH_LIMIT:
            return [(i, j) for i in range(n) for j in range(i + 1, n)]
        tri = Delaunay(points_xy, qhull_options="QJ")
    simplices = np.asarray(tri.simplices)
    pairs = np.vstack(
        [simplices[:, [0, 1]], simplices[:, [1, 2]], simplices[:, [0, 2]]]
    )
    pairs.sort(axis=1)
    edges = {(int(a), int(b)) for a, b in np.unique(pairs, axis=0)}
    for point, _, vertex in np.asarray(tri.coplanar).reshape(-1, 3):
        a, b = sorted((int(point), int(vertex)))
        edges.add((a, b))
    return sorted(edges)


def minimum_spanning_tree(points_xy: FloatArray) -> list[tuple[int, int, float]]:
    """Euclidean MST (a forest only if there is a single point) as weighted edges.

    The reference is Kruskal (networkx) on :func:`candidate_edges`: edges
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
    :data:`_DENSE_MST_LIMIT` points) the reference itself runs.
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
    dist = np.sqrt(d2)  # |p - q| as np.linalg.norm computes it for one pair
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
        w = float(np.linalg.norm(pts[p] - pts[q]))  # the reference's weight
        if w != float(dist[p, q]):
            return None  # this numpy's norm rounds differently: no shortcut
        out_edges.append((p, q, w))
    return out_edges


def _delaunay_mst(points_xy: FloatArray) -> list[tuple[int, int, float]]:
    """The reference: networkx Kruskal on the Delaunay candidate edges."""
    g = nx.Graph()
    g.add_nodes_from(range(len(points_xy)))
    for a, b in candidate_edges(points_xy):
        g.add_edge(a, b, weight=float(np.linalg.norm(points_xy[a] - points_xy[b])))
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


def _cut(
    n: int,
    edges_desc: Sequence[tuple[int, int, float]],
    n_groups: int,
    floor: int,
    tree: _RootedTree,
) -> npt.NDArray[np.int64]:
    """Cut heaviest-first while both sides keep >= ``floor`` vertices (Alg. 1, 6-14).

    Returns, per vertex, the cut root (top vertex) of its subtree.

    Components are tracked by their top vertex ("cut roots"): the part below
    a candidate edge is its child's subtree minus the subtrees already cut
    off inside it, so each test costs O(cuts), not a traversal.
    """
    tin, tout, size = tree.tin, tree.tout, tree.size
    roots: list[int] = [0]
    above: dict[int, int] = {0: -1}  # cut root -> the cut root it hangs from
    comp: dict[int, int] = {0: n}  # cut root -> vertices in its component
    for a, b, _ in edges_desc:
        if len(roots) >= n_groups:
            break
        c = b if tree.parent[b] == a else a
        top = max(
            (r for r in roots if tin[r] <= tin[c] <= tout[r]), key=lambda r: tin[r]
        )
        inside = [r for r in roots if tin[c] < tin[r] <= tout[c] and above[r] == top]
        below = int(size[c]) - sum(int(size[r]) for r in inside)
        if below >= floor and comp[top] - below >= floor:
            roots.append(c)
            above[c] = top
            for r in inside:
                above[r] = c
            comp[c] = below
            comp[top] -= below
    # each vertex belongs to its nearest cut root on the way up
    owner = np.full(n, -1, dtype=np.int64)
    for r in sorted(roots, key=lambda r: tin[r]):
        owner[tin[r] : tout[r] + 1] = r  # later (deeper) roots overwrite
    by_vertex: npt.NDArray[np.int64] = owner[tin]  # owner was indexed by tin
    return by_vertex


def decompose_tree(
    points_xy: FloatArray,
    mst: Sequence[tuple[int, int, float]],
    n_groups: int,
    energy: EnergyModel,
) -> list[list[int]]:
    """Alg. 1: split the MST into at most ``n_groups`` subtrees (vertex lists)."""
    n = len(points_xy)
    if n == 0:
        return []
    if n_groups == 1:
        return [list(range(n))]
    edges_desc = sorted(mst, key=lambda e: (-e[2], e[0], e[1]))
    tree = _RootedTree.build(n, mst)
    ea = np.array([e[0] for e in mst], dtype=np.int64)
    eb = np.array([e[1] for e in mst], dtype=np.int64)
    ew = np.array([e[2] for e in mst])
    owner = np.zeros(n, dtype=np.int64)
    for floor in range(1, max(1, (n - 1) // n_groups) + 1):
        owner = _cut(n, edges_desc, n_groups, floor, tree)
        kept = owner[ea] == owner[eb]
        w = np.bincount(owner[ea][kept], weights=ew[kept], minlength=n)
        count = np.bincount(owner, minlength=n)
        used = count > 0
        cost = energy.move_j_per_m * w[used] + energy.measure_j * count[used]
        if cost.max() <= cost.sum() / (n_groups - 1):
            break
    groups: dict[int, list[int]] = {}
    for v, r in enumerate(owner.tolist()):
        groups.setdefault(r, []).append(v)
    return sorted(groups.values())


def christofides_order(
    points_xy: FloatArray, members: Sequence[int]
) -> tuple[int, ...]:
    """Alg. 2: closed tour home -> members -> home; returns the members in order."""
    if len(members) <= 2:
        return tuple(members)
    nodes = [-1, *members]  # -1 is home at the origin
    xy = np.vstack([np.zeros(2), points_xy[list(members)]])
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
    (None: no limit, the paper's Alg. 2 everywhere) hands subtrees larger
    than it :func:`planner.tours.quick_tour` (nearest neighbour + 2-opt +
    Or-opt) instead of Christofides, whose matching grows as O(n^3); only
    ``fair``'s start uses it.
    """
    mst = minimum_spanning_tree(centroids_xy)
    parts = sorted(decompose_tree(centroids_xy, mst, n_groups, energy))
    tours = [
        quick_tour(centroids_xy, part)
        if christofides_limit is not None and len(part) > christofides_limit
        else christofides_order(centroids_xy, part)
        for part in parts
    ]
    tours += [()] * (n_groups - len(tours))
    return tuple(GroupTour(group=g, target_order=t) for g, t in enumerate(tours))

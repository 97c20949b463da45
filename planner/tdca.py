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
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence

import networkx as nx
import numpy as np
from scipy.spatial import Delaunay, QhullError

from planner.types import EnergyModel, FloatArray, GroupTour

__all__ = [
    "candidate_edges",
    "christofides_order",
    "decompose_tree",
    "minimum_spanning_tree",
    "tdca",
]

_COMPLETE_GRAPH_LIMIT = 2000


def candidate_edges(points_xy: FloatArray) -> list[tuple[int, int]]:
    """Edges that contain a Euclidean MST: Delaunay edges, or all pairs.

    Points Qhull drops as coincident or coplanar are joined to their nearest
    triangulation vertex. Collinear or tiny inputs fall back to the complete
    graph (or a joggled triangulation past a few thousand points).
    """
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
    """Euclidean MST (a forest only if there is a single point) as weighted edges."""
    g = nx.Graph()
    g.add_nodes_from(range(len(points_xy)))
    for a, b in candidate_edges(points_xy):
        g.add_edge(a, b, weight=float(np.linalg.norm(points_xy[a] - points_xy[b])))
    tree = nx.minimum_spanning_tree(g, weight="weight", algorithm="kruskal")
    return sorted(
        (min(a, b), max(a, b), float(w)) for a, b, w in tree.edges(data="weight")
    )


def _side_has(adj: list[set[int]], start: int, blocked: int, floor: int) -> bool:
    """Whether the part containing ``start`` (edge to ``blocked`` cut) has >= floor nodes."""
    seen = {start, blocked}
    queue = deque([start])
    count = 1
    while queue and count < floor:
        v = queue.popleft()
        for w in adj[v]:
            if w not in seen:
                seen.add(w)
                queue.append(w)
                count += 1
    return count >= floor


def _components(n: int, adj: list[set[int]]) -> list[list[int]]:
    seen = [False] * n
    parts: list[list[int]] = []
    for s in range(n):
        if seen[s]:
            continue
        seen[s] = True
        part, queue = [s], deque([s])
        while queue:
            v = queue.popleft()
            for w in adj[v]:
                if not seen[w]:
                    seen[w] = True
                    part.append(w)
                    queue.append(w)
        parts.append(sorted(part))
    return parts


def _cut(
    n: int, edges_desc: Sequence[tuple[int, int, float]], n_groups: int, floor: int
) -> tuple[list[list[int]], list[set[int]]]:
    adj: list[set[int]] = [set() for _ in range(n)]
    for a, b, _ in edges_desc:
        adj[a].add(b)
        adj[b].add(a)
    parts = 1 if n else 0
    for a, b, _ in edges_desc:
        if parts >= n_groups:
            break
        adj[a].discard(b)
        adj[b].discard(a)
        if _side_has(adj, a, b, floor) and _side_has(adj, b, a, floor):
            parts += 1
        else:
            adj[a].add(b)
            adj[b].add(a)
    return _components(n, adj), adj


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
    parts: list[list[int]] = [list(range(n))]
    for floor in range(1, max(1, (n - 1) // n_groups) + 1):
        parts, adj = _cut(n, edges_desc, n_groups, floor)
        cost = []
        for part in parts:
            members = set(part)
            w = sum(
                float(np.linalg.norm(points_xy[v] - points_xy[u]))
                for v in part
                for u in adj[v]
                if u in members and u > v
            )
            cost.append(energy.move_j_per_m * w + energy.measure_j * len(part))
        if max(cost) <= sum(cost) / (n_groups - 1):
            break
    return parts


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
    centroids_xy: FloatArray, n_groups: int, energy: EnergyModel
) -> tuple[GroupTour, ...]:
    """TDCA for Subproblem 1: one closed tour per group (empty for idle groups).

    Groups are numbered by their subtree's smallest target index, so the
    result does not depend on set iteration order.
    """
    mst = minimum_spanning_tree(centroids_xy)
    parts = sorted(decompose_tree(centroids_xy, mst, n_groups, energy))
    tours = [christofides_order(centroids_xy, part) for part in parts]
    tours += [()] * (n_groups - len(tours))
    return tuple(GroupTour(group=g, target_order=t) for g, t in enumerate(tours))

"""Christofides' tour (paper Alg. 2) in numpy, for subtrees too large for networkx.

Christofides (1976): a minimum spanning tree, a minimum-weight perfect
matching on its odd-degree vertices, an Eulerian circuit of the union, and
the circuit shortcut to a Hamiltonian cycle. :func:`christofides_cycle` does
each step on a dense distance matrix up to :data:`DENSE_LIMIT` cities (the
subtrees of Alg. 1 hold a few hundred at 100-125 targets per group), and on
nearest-neighbour lists above (a few groups over thousands of targets):

1. MST: Prim, O(n^2) in numpy.
2. Matching: **approximate**. :func:`greedy_matching` (cheapest pair first),
   then :func:`improve_matching` (2-opt on pairs of matched edges: swap
   ``{a-b, c-d}`` to ``{a-c, b-d}`` or ``{a-d, b-c}`` while that is shorter),
   O(k^2) per round on ``k`` odd vertices. The exact matching (blossom, what
   networkx runs) is cubic in pure Python: 0.1 s at 100 cities, 2-3 s at
   250. Christofides' 3/2 guarantee needs the exact matching, so it is not
   claimed for this path: the matching is at most the greedy one's weight,
   and under the triangle inequality greedy is within ``(4/3) k^0.585`` of
   the optimum (Reingold and Tarjan, 1981), so the tour is within
   ``1 + (2/3) k^0.585`` of the optimal tour; measured tours, against the
   exact path, are in ``docs/benchmarks.md``.
3. Eulerian circuit: Hierholzer from vertex 0, neighbours in index order.
4. Shortcut: first visits, in circuit order.

Deterministic: ties go to the smaller index everywhere.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from planner.types import FloatArray

__all__ = [
    "christofides_cycle",
    "greedy_matching",
    "improve_matching",
    "prim_mst",
]

IntArray = npt.NDArray[np.int64]

_CHUNK = 4096
"""Candidate pairs the greedy matching converts to Python at a time."""
_MIN_GAIN_REL = 1e-12
"""A 2-opt swap must shorten the matching by more than this share of its
weight: floating-point noise never swaps back and forth."""


def prim_mst(dist: FloatArray) -> IntArray:
    """Prim's MST of the complete graph ``dist`` (``(n, n)``); ``(n-1, 2)`` edges."""
    n = len(dist)
    edges = np.zeros((max(n - 1, 0), 2), dtype=np.int64)
    if n < 2:
        return edges
    inside = np.zeros(n, dtype=bool)
    inside[0] = True
    best = dist[0].astype(np.float64, copy=True)
    best[0] = np.inf
    link = np.zeros(n, dtype=np.int64)
    for k in range(n - 1):
        v = int(np.argmin(best))
        edges[k] = (link[v], v)
        inside[v] = True
        best[v] = np.inf
        closer = (dist[v] < best) & ~inside
        best[closer] = dist[v][closer]
        link[closer] = v
    return edges


def greedy_matching(dist: FloatArray, nodes: IntArray) -> IntArray:
    """Cheapest-pair-first perfect matching of ``nodes`` (even count); ``(k/2, 2)``."""
    k = len(nodes)
    if k % 2:
        raise ValueError(f"a perfect matching needs an even vertex count, got {k}")
    if k == 0:
        return np.zeros((0, 2), dtype=np.int64)
    sub = dist[np.ix_(nodes, nodes)]
    i, j = np.triu_indices(k, 1)
    order = np.lexsort((j, i, sub[i, j]))
    free = [True] * k
    pairs: list[tuple[int, int]] = []
    for at in range(0, len(order), _CHUNK):  # chunks: no list of all k^2/2 pairs
        part = order[at : at + _CHUNK]
        for a, b in zip(i[part].tolist(), j[part].tolist(), strict=True):
            if free[a] and free[b]:
                free[a] = free[b] = False
                pairs.append((int(nodes[a]), int(nodes[b])))
        if len(pairs) == k // 2:
            break
    return np.array(pairs, dtype=np.int64)


def improve_matching(dist: FloatArray, pairs: IntArray) -> IntArray:
    """2-opt on a perfect matching: improving swaps of two matched edges, repeated.

    Each round scores every pair of matched edges and applies the improving
    swaps in order of gain, each edge at most once per round (so the gains
    add up). Never heavier than ``pairs``; a local optimum under the swap.
    """
    p = np.array(pairs, dtype=np.int64, copy=True)
    m = len(p)
    if m < 2:
        return p
    iu, ju = np.triu_indices(m, 1)
    while True:
        a, b = p[:, 0], p[:, 1]
        now = dist[a, b]
        cross = dist[a[iu], a[ju]] + dist[b[iu], b[ju]]  # {a-c, b-d}
        twist = dist[a[iu], b[ju]] + dist[b[iu], a[ju]]  # {a-d, b-c}
        gain = now[iu] + now[ju] - np.minimum(cross, twist)
        good = np.flatnonzero(gain > _MIN_GAIN_REL * float(now.sum()))
        if len(good) == 0:
            return p
        touched = np.zeros(m, dtype=bool)
        for s in good[np.argsort(-gain[good], kind="stable")].tolist():
            x, y = int(iu[s]), int(ju[s])
            if touched[x] or touched[y]:
                continue
            touched[x] = touched[y] = True
            ax, bx, ay, by = int(p[x, 0]), int(p[x, 1]), int(p[y, 0]), int(p[y, 1])
            if cross[s] <= twist[s]:
                p[x], p[y] = (ax, ay), (bx, by)
            else:
                p[x], p[y] = (ax, by), (bx, ay)


def _euler_shortcut(n: int, edges: IntArray) -> list[int]:
    """Hierholzer's circuit of the multigraph ``edges`` from 0, shortcut to first visits."""
    adj: list[list[tuple[int, int]]] = [[] for _ in range(n)]
    for e, (u, v) in enumerate(edges.tolist()):
        adj[u].append((v, e))
        adj[v].append((u, e))
    for row in adj:
        row.sort(reverse=True)  # pop() takes the smallest neighbour first
    used = np.zeros(len(edges), dtype=bool)
    stack, circuit = [0], []
    while stack:
        v = stack[-1]
        row = adj[v]
        while row and used[row[-1][1]]:
            row.pop()
        if row:
            w, e = row.pop()
            used[e] = True
            stack.append(w)
        else:
            circuit.append(stack.pop())
    circuit.reverse()
    seen = np.zeros(n, dtype=bool)
    order: list[int] = []
    for v in circuit:
        if not seen[v]:
            seen[v] = True
            order.append(v)
    return order


def christofides_cycle(points_xy: FloatArray) -> list[int]:
    """Christofides' cycle through ``points_xy`` (``(n, 2)``), from point 0.

    Returns the visiting order, a permutation of ``range(n)`` starting at 0
    (the closing leg back to 0 implied). Matching approximate: see the module.
    Past :data:`DENSE_LIMIT` points no ``(n, n)`` matrix is built
    (:func:`_sparse_cycle`).
    """
    pts = np.asarray(points_xy, dtype=np.float64)
    n = len(pts)
    if n <= 3:
        return list(range(n))
    if n > DENSE_LIMIT:
        return _sparse_cycle(pts)
    from scipy.spatial.distance import cdist  # loaded with scipy.spatial by the MST

    dist = cdist(pts, pts)  # one (n, n) array, no (n, n, 2) difference
    tree = prim_mst(dist)
    degree = np.bincount(tree.ravel(), minlength=n)
    odd = np.flatnonzero(degree % 2).astype(np.int64)
    matching = improve_matching(dist, greedy_matching(dist, odd))
    return _euler_shortcut(n, np.vstack([tree, matching]))


def _sparse_cycle(pts: FloatArray) -> list[int]:
    """:func:`christofides_cycle` on neighbour lists: memory O(n), not O(n^2).

    The MST from the Delaunay graph (it contains the Euclidean MST; Qhull
    joggles the input, so duplicates and collinear points stay in); the
    greedy matching over each odd vertex's :data:`_NEIGHBOURS` nearest odd
    vertices (the few left unmatched are matched again among themselves);
    2-opt only between matched edges whose ends are such neighbours.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import minimum_spanning_tree
    from scipy.spatial import Delaunay

    n = len(pts)
    tri = np.asarray(Delaunay(pts, qhull_options="QJ").simplices, dtype=np.int64)
    e = np.vstack([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [0, 2]]])
    e.sort(axis=1)
    code = np.unique(e[:, 0] * n + e[:, 1])
    a, b = code // n, code % n
    w = np.linalg.norm(pts[a] - pts[b], axis=1)
    mst = minimum_spanning_tree(coo_matrix((w + 1e-300, (a, b)), shape=(n, n)))
    t = mst.tocoo()
    tree = np.column_stack([t.row, t.col]).astype(np.int64)
    if len(tree) != n - 1:  # joggled Qhull lost a point: the dense path is exact
        from scipy.spatial.distance import cdist

        tree = prim_mst(cdist(pts, pts))
    odd = np.flatnonzero(np.bincount(tree.ravel(), minlength=n) % 2)
    pairs = _neighbour_greedy(pts, odd)
    pairs = _neighbour_2opt(pts, pairs)
    return _euler_shortcut(n, np.vstack([tree, pairs]))


_NEIGHBOURS = 10
"""Nearest odd vertices per odd vertex the sparse matching considers."""
DENSE_LIMIT = 2500
"""Up to this many points :func:`christofides_cycle` works on an ``(n, n)``
distance matrix (50 MiB at the limit); above, on neighbour lists."""


def _neighbour_greedy(pts: FloatArray, nodes: IntArray) -> IntArray:
    """Cheapest-pair-first matching of ``nodes`` over nearest-neighbour pairs."""
    from scipy.spatial import KDTree

    out: list[IntArray] = []
    left = np.asarray(nodes, dtype=np.int64)
    while len(left):
        k = min(_NEIGHBOURS, len(left) - 1)
        dist, idx = KDTree(pts[left]).query(pts[left], k=k + 1)
        i = np.repeat(np.arange(len(left)), k)
        j = np.asarray(idx)[:, 1:].ravel()
        d = np.asarray(dist)[:, 1:].ravel()
        lo, hi = np.minimum(i, j), np.maximum(i, j)
        order = np.lexsort((hi, lo, d))
        free = [True] * len(left)
        got: list[tuple[int, int]] = []
        for p, q in zip(lo[order].tolist(), hi[order].tolist(), strict=True):
            if p != q and free[p] and free[q]:
                free[p] = free[q] = False
                got.append((int(left[p]), int(left[q])))
        if not got:  # cannot happen (the closest pair is always free): be safe
            got = [(int(left[0]), int(left[1]))]
        out.append(np.array(got, dtype=np.int64))
        matched = np.isin(left, out[-1].ravel())
        left = left[~matched]
    return np.vstack(out) if out else np.zeros((0, 2), dtype=np.int64)


def _neighbour_2opt(pts: FloatArray, pairs: IntArray) -> IntArray:
    """:func:`improve_matching` between matched edges with neighbouring ends."""
    from scipy.spatial import KDTree

    p = np.array(pairs, dtype=np.int64, copy=True)
    m = len(p)
    if m < 2:
        return p
    verts = p.ravel().copy()  # the matched vertices: a fixed set
    k = min(_NEIGHBOURS, len(verts) - 1)
    _, idx = KDTree(pts[verts]).query(pts[verts], k=k + 1)
    near = np.asarray(idx, dtype=np.int64)[:, 1:].ravel()  # indices into verts
    slot = np.zeros(int(verts.max()) + 1, dtype=np.int64)
    slot[verts] = np.arange(len(verts))  # vertex -> index into verts

    def length(u: IntArray, v: IntArray) -> FloatArray:
        out: FloatArray = np.linalg.norm(pts[u] - pts[v], axis=-1)
        return out

    while True:
        edge_of = np.zeros(len(verts), dtype=np.int64)  # verts index -> edge
        edge_of[slot[p[:, 0]]] = np.arange(m)
        edge_of[slot[p[:, 1]]] = np.arange(m)
        x = np.repeat(edge_of, k)
        y = edge_of[near]
        xy = np.unique(np.minimum(x, y) * m + np.maximum(x, y))
        xs, ys = xy // m, xy % m
        keep = xs != ys
        xs, ys = xs[keep], ys[keep]
        ax, bx, ay, by = p[xs, 0], p[xs, 1], p[ys, 0], p[ys, 1]
        now = length(ax, bx) + length(ay, by)
        cross = length(ax, ay) + length(bx, by)
        twist = length(ax, by) + length(bx, ay)
        gain = now - np.minimum(cross, twist)
        total = float(length(p[:, 0], p[:, 1]).sum())
        good = np.flatnonzero(gain > _MIN_GAIN_REL * total)
        if len(good) == 0:
            return p
        touched = np.zeros(m, dtype=bool)
        for s in good[np.argsort(-gain[good], kind="stable")].tolist():
            u, v = int(xs[s]), int(ys[s])
            if touched[u] or touched[v]:
                continue
            touched[u] = touched[v] = True
            a1, b1, a2, b2 = int(p[u, 0]), int(p[u, 1]), int(p[v, 0]), int(p[v, 1])
            if cross[s] <= twist[s]:
                p[u], p[v] = (a1, a2), (b1, b2)
            else:
                p[u], p[v] = (a1, b2), (b1, a2)

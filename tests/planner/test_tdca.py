"""TDCA pieces: Delaunay MST, Alg. 1 decomposition, Christofides, degenerate input."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy.sparse.csgraph import minimum_spanning_tree as dense_mst
from scipy.spatial.distance import cdist

from planner import tdca as tdca_module
from planner.tdca import christofides_order, decompose_tree, minimum_spanning_tree, tdca
from planner.types import EnergyModel

E = EnergyModel()


@given(st.integers(2, 80), st.integers(0, 10_000))
def test_delaunay_mst_weighs_the_same_as_the_dense_mst(n: int, seed: int) -> None:
    pts = np.random.default_rng(seed).random((n, 2)) * 5000
    ours = sum(w for _, _, w in minimum_spanning_tree(pts))
    ref = dense_mst(cdist(pts, pts)).sum()
    assert ours == pytest.approx(ref, rel=1e-9)


@given(
    st.integers(2, 120),
    st.integers(0, 10_000),
    st.sampled_from(["uniform", "grid", "clustered", "circle"]),
)
def test_the_fast_mst_is_exactly_the_delaunay_reference(
    n: int, seed: int, layout: str
) -> None:
    """The spanning tree computed without scipy is used only where it equals
    Kruskal on the Delaunay candidates edge for edge (same ties, same
    weights), so plans stay byte for byte what they were; awkward layouts
    (grids: equal weights; circles: co-circular points) included."""
    rng = np.random.default_rng(seed)
    if layout == "uniform":
        pts = rng.random((n, 2)) * 5000
    elif layout == "grid":
        side = int(np.ceil(np.sqrt(n)))
        pts = 100.0 * np.array([(i % side, i // side) for i in range(n)], float)
    elif layout == "clustered":
        pts = rng.normal(0, 30, (n, 2)) + rng.integers(0, 4, (n, 1)) * 2000.0
    else:
        a = 2 * np.pi * np.arange(n) / n
        pts = 800.0 * np.c_[np.cos(a), np.sin(a)]
    assert minimum_spanning_tree(pts) == tdca_module._networkx_mst(pts)
    if layout == "uniform":  # the fast path is really taken, not only the fallback
        assert tdca_module._dense_mst(pts) is not None


@pytest.mark.parametrize(
    "pts",
    [
        np.array([[0.0, 0.0]]),
        np.array([[0.0, 0.0], [10.0, 0.0]]),
        np.array(
            [[0.0, 0.0], [1.0, 1.0], [2.0, 2.0], [3.0, 3.0], [7.0, 7.0]]
        ),  # collinear
        np.array([[5.0, 5.0]] * 4 + [[9.0, 1.0]]),  # duplicates
    ],
    ids=["one", "two", "collinear", "duplicates"],
)
def test_mst_spans_degenerate_inputs(pts: np.ndarray) -> None:
    edges = minimum_spanning_tree(pts)
    assert len(edges) == len(pts) - 1
    # scipy's dense MST treats a zero distance as "no edge", so the oracle
    # runs on the distinct points (duplicates join their twin at weight 0).
    distinct = np.unique(pts, axis=0)
    ref = dense_mst(cdist(distinct, distinct)).sum() if len(distinct) > 1 else 0.0
    assert sum(w for _, _, w in edges) == pytest.approx(ref)
    nodes = {v for a, b, _ in edges for v in (a, b)}
    assert len(pts) == 1 or nodes == set(range(len(pts)))


def test_two_groups_keep_the_first_cut() -> None:
    # Two clusters joined by one long edge: Alg. 1 cuts the heaviest MST edge.
    pts = np.array(
        [[0.0, 0.0], [100.0, 0.0], [200.0, 0.0], [5000.0, 0.0], [5100.0, 0.0]]
    )
    parts = decompose_tree(pts, minimum_spanning_tree(pts), 2, E)
    assert sorted(parts) == [[0, 1, 2], [3, 4]]


def test_unbalanced_first_round_raises_the_size_floor() -> None:
    # One far outlier: round 1 cuts it off alone (unbalanced for N' = 3), so
    # the next rounds forbid single-vertex subtrees.
    line = [[100.0 * i, 0.0] for i in range(12)]
    pts = np.array([*line, [100_000.0, 0.0]])
    parts = decompose_tree(pts, minimum_spanning_tree(pts), 3, E)
    assert min(len(p) for p in parts) >= 2
    assert sorted(v for p in parts for v in p) == list(range(13))


@given(st.integers(1, 40), st.integers(1, 8), st.integers(0, 1000))
def test_decomposition_partitions_the_targets(m: int, groups: int, seed: int) -> None:
    pts = np.random.default_rng(seed).random((m, 2)) * 5000
    parts = decompose_tree(pts, minimum_spanning_tree(pts), groups, E)
    assert 1 <= len(parts) <= groups
    assert sorted(v for p in parts for v in p) == list(range(m))
    if m >= groups:
        assert len(parts) == groups or min(len(p) for p in parts) > 1


def test_christofides_visits_every_member_once() -> None:
    pts = np.random.default_rng(4).random((15, 2)) * 3000
    members = [1, 3, 4, 7, 8, 9, 14]
    order = christofides_order(pts, members)
    assert sorted(order) == members


def test_christofides_is_optimal_on_a_square() -> None:
    pts = np.array([[0.0, 1000.0], [1000.0, 1000.0], [1000.0, 0.0]])
    order = christofides_order(pts, [0, 1, 2])
    assert order in ((0, 1, 2), (2, 1, 0))


def test_tdca_idle_groups_when_fewer_targets() -> None:
    tours = tdca(np.array([[10.0, 0.0], [0.0, 10.0]]), 4, E)
    assert len(tours) == 4
    assert sorted(len(t.target_order) for t in tours) == [0, 0, 1, 1]


def _reference_cut(
    n: int, edges_desc: list[tuple[int, int, float]], groups: int, floor: int
) -> list[list[int]]:
    """Alg. 1 lines 6-14 the slow, obvious way: cut, count both sides by BFS."""
    import networkx as nx

    g = nx.Graph()
    g.add_nodes_from(range(n))
    g.add_edges_from((a, b) for a, b, _ in edges_desc)
    parts = 1
    for a, b, _ in edges_desc:
        if parts >= groups:
            break
        g.remove_edge(a, b)
        if len(nx.node_connected_component(g, a)) >= floor and (
            len(nx.node_connected_component(g, b)) >= floor
        ):
            parts += 1
        else:
            g.add_edge(a, b)
    return sorted(sorted(c) for c in nx.connected_components(g))


@given(st.integers(2, 60), st.integers(2, 7), st.integers(1, 6), st.integers(0, 999))
def test_fast_cut_matches_the_obvious_one(
    m: int, groups: int, floor: int, seed: int
) -> None:
    from planner.tdca import _cut, _Edges, _RootedTree

    pts = np.random.default_rng(seed).random((m, 2)) * 5000
    mst = minimum_spanning_tree(pts)
    edges_desc = sorted(mst, key=lambda e: (-e[2], e[0], e[1]))
    tree = _RootedTree.build(m, mst)
    owner = _cut(m, _Edges.build(m, edges_desc, tree), groups, floor, tree)
    fast: dict[int, list[int]] = {}
    for v, r in enumerate(owner.tolist()):
        fast.setdefault(r, []).append(v)
    assert sorted(fast.values()) == _reference_cut(m, edges_desc, groups, floor)

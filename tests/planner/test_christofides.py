"""The numpy Christofides (approximate matching) and TDCA at scale."""

from __future__ import annotations

import networkx as nx
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.sparse.csgraph import minimum_spanning_tree as dense_mst
from scipy.spatial.distance import cdist

from planner import tdca as tdca_module
from planner.allocate import (
    PERMUTATIONS,
    allocation_lengths_m,
    greedy,
    local_adjustment,
)
from planner.christofides import (
    christofides_cycle,
    greedy_matching,
    improve_matching,
    prim_mst,
)
from planner.tdca import (
    EXACT_CHRISTOFIDES_LIMIT,
    christofides_order,
    decompose_tree,
    minimum_spanning_tree,
)
from planner.types import EnergyModel

E = EnergyModel()


def _closed_length(xy: np.ndarray, order: list[int]) -> float:
    path = xy[[*order, order[0]]]
    return float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())


@given(st.integers(2, 60), st.integers(0, 10_000))
def test_prim_is_a_minimum_spanning_tree(n: int, seed: int) -> None:
    pts = np.random.default_rng(seed).random((n, 2)) * 5000
    d = cdist(pts, pts)
    edges = prim_mst(d)
    assert len(edges) == n - 1
    g = nx.Graph()
    g.add_edges_from(edges.tolist())
    assert nx.is_tree(g)
    assert g.number_of_nodes() == n
    assert d[edges[:, 0], edges[:, 1]].sum() == pytest.approx(dense_mst(d).sum())


@given(st.integers(1, 12), st.integers(0, 10_000))
def test_matching_is_perfect_and_2opt_never_heavier(half: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    pts = rng.random((2 * half + 3, 2)) * 3000
    d = cdist(pts, pts)
    nodes = np.sort(rng.choice(len(pts), size=2 * half, replace=False))
    greedy_pairs = greedy_matching(d, nodes)
    better = improve_matching(d, greedy_pairs)
    for pairs in (greedy_pairs, better):
        assert sorted(pairs.ravel().tolist()) == nodes.tolist()
    w_greedy = d[greedy_pairs[:, 0], greedy_pairs[:, 1]].sum()
    w_better = d[better[:, 0], better[:, 1]].sum()
    assert w_better <= w_greedy + 1e-9
    # never below the exact minimum (networkx's blossom)
    g = nx.Graph()
    for i, a in enumerate(nodes.tolist()):
        for b in nodes.tolist()[i + 1 :]:
            g.add_edge(a, b, weight=float(d[a, b]))
    exact = sum(d[a, b] for a, b in nx.min_weight_matching(g))
    assert w_better >= exact - 1e-6


def test_2opt_untangles_a_crossing() -> None:
    # a square: greedy could take the two diagonals only if forced; give it them
    d = cdist(*(2 * [np.array([[0.0, 0], [10, 0], [10, 10], [0, 10]])]))
    crossed = np.array([[0, 2], [1, 3]])
    fixed = improve_matching(d, crossed)
    assert d[fixed[:, 0], fixed[:, 1]].sum() == pytest.approx(20.0)


def test_odd_vertex_count_is_refused() -> None:
    with pytest.raises(ValueError, match="even"):
        greedy_matching(np.zeros((3, 3)), np.arange(3))


@settings(max_examples=40)
@given(st.integers(4, 150), st.integers(0, 10_000))
def test_cycle_visits_every_point_once_within_the_christofides_bound(
    n: int, seed: int
) -> None:
    """The shortcut tour is at most MST + matching (triangle inequality)."""
    pts = np.random.default_rng(seed).random((n, 2)) * 4000
    order = christofides_cycle(pts)
    assert order[0] == 0
    assert sorted(order) == list(range(n))
    d = cdist(pts, pts)
    tree = prim_mst(d)
    odd = np.flatnonzero(np.bincount(tree.ravel(), minlength=n) % 2)
    pairs = improve_matching(d, greedy_matching(d, odd))
    bound = d[tree[:, 0], tree[:, 1]].sum() + d[pairs[:, 0], pairs[:, 1]].sum()
    assert _closed_length(pts, order) <= bound + 1e-6


def test_large_subtrees_take_the_numpy_path_and_small_ones_networkx() -> None:
    rng = np.random.default_rng(7)
    pts = rng.random((EXACT_CHRISTOFIDES_LIMIT + 30, 2)) * 3000
    members = list(range(len(pts)))
    xy = np.vstack([np.zeros(2), pts])
    fast = christofides_order(pts, members)
    assert fast == tuple(v - 1 for v in christofides_cycle(xy)[1:])
    small = members[:12]
    ref = christofides_order(pts, small, exact_limit=len(pts))
    assert christofides_order(pts, small) == ref  # the exact path, unchanged
    forced = christofides_order(pts, small, exact_limit=5)
    assert sorted(forced) == small


def test_numpy_tours_are_close_to_the_exact_path() -> None:
    """Measured, not guaranteed: within 10 % of networkx's on 120 random cities."""
    ratios = []
    for seed in range(4):
        pts = np.random.default_rng(seed).random((120, 2)) * 1500 + 1000.0
        members = list(range(120))
        exact = christofides_order(pts, members, exact_limit=1000)
        fast = christofides_order(pts, members, exact_limit=10)
        xy = np.vstack([np.zeros(2), pts])
        ratios.append(
            _closed_length(xy, [0, *(v + 1 for v in fast)])
            / _closed_length(xy, [0, *(v + 1 for v in exact)])
        )
    assert max(ratios) < 1.1


@pytest.mark.parametrize("layout", ["uniform", "grid", "duplicates"])
def test_the_compiled_kruskal_is_the_networkx_reference(layout: str) -> None:
    """Past the dense limit, the MST is still edge for edge the reference's."""
    rng = np.random.default_rng(3)
    n = 1300
    if layout == "uniform":
        pts = rng.random((n, 2)) * 5000
    elif layout == "grid":  # equal weights everywhere: the union-find order
        side = 37
        pts = 100.0 * np.array([(i % side, i // side) for i in range(n)], float)
    else:
        base = rng.random((n - 50, 2)) * 5000
        pts = np.vstack([base, base[:50]])
    assert minimum_spanning_tree(pts) == tdca_module._networkx_mst(pts)


def _reference_cut_sizes(
    n: int, edges_desc: list[tuple[int, int, float]], groups: int, floor: int
) -> list[list[int]]:
    g = nx.Graph()
    g.add_nodes_from(range(n))
    g.add_edges_from((a, b) for a, b, _ in edges_desc)
    parts = 1
    for a, b, _ in edges_desc:
        if parts >= groups:
            break
        g.remove_edge(a, b)
        if (
            len(nx.node_connected_component(g, a)) >= floor
            and len(nx.node_connected_component(g, b)) >= floor
        ):
            parts += 1
        else:
            g.add_edge(a, b)
    return sorted(sorted(c) for c in nx.connected_components(g))


@settings(max_examples=15, deadline=None)
@given(st.integers(100, 400), st.integers(2, 12), st.integers(0, 999))
def test_vectorised_cut_matches_the_obvious_one_on_larger_trees(
    m: int, groups: int, seed: int
) -> None:
    from planner.tdca import _cut, _Edges, _RootedTree

    pts = np.random.default_rng(seed).random((m, 2)) * 5000
    mst = minimum_spanning_tree(pts)
    edges_desc = sorted(mst, key=lambda e: (-e[2], e[0], e[1]))
    tree = _RootedTree.build(m, mst)
    scan = _Edges.build(m, edges_desc, tree)
    for floor in (1, 2, (m - 1) // groups // 2 + 1, (m - 1) // groups):
        owner = _cut(m, scan, groups, floor, tree)
        fast: dict[int, list[int]] = {}
        for v, r in enumerate(owner.tolist()):
            fast.setdefault(r, []).append(v)
        assert sorted(fast.values()) == _reference_cut_sizes(
            m, edges_desc, groups, floor
        )


def test_decomposition_partitions_thousands_of_targets() -> None:
    pts = np.random.default_rng(0).random((3000, 2)) * 5000
    parts = decompose_tree(pts, minimum_spanning_tree(pts), 30, E)
    assert sorted(v for p in parts for v in p) == list(range(3000))
    assert len(parts) <= 30


def _obvious_local_adjustment(anchors: np.ndarray, start: np.ndarray) -> np.ndarray:
    """Alg. 4 recomputing every closed tour afresh at each target."""
    alloc = start.copy()
    for i in range(len(alloc)):
        best, best_worst = None, None
        for j, perm in enumerate(PERMUTATIONS):
            trial = alloc.copy()
            trial[i] = perm
            worst = float(allocation_lengths_m(anchors, trial).max())
            if best_worst is None or worst < best_worst - 1e-9:
                best, best_worst = j, worst
        current = float(allocation_lengths_m(anchors, alloc).max())
        assert best is not None
        assert best_worst is not None
        if best_worst < current - 1e-9:
            alloc[i] = PERMUTATIONS[best]
    return alloc


@given(st.integers(1, 25), st.integers(0, 10_000))
def test_incremental_local_adjustment_is_alg4(m: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    anchors = rng.random((m, 1, 2)) * 3000 + rng.normal(0, 80, (m, 3, 2))
    start = greedy(anchors)
    fast = local_adjustment(anchors, start)
    ref = _obvious_local_adjustment(anchors, start)
    assert np.allclose(
        allocation_lengths_m(anchors, fast).max(),
        allocation_lengths_m(anchors, ref).max(),
    )
    assert allocation_lengths_m(anchors, fast).max() <= (
        allocation_lengths_m(anchors, start).max() + 1e-9
    )


def _recomputing_local_adjustment(anchors: np.ndarray, start: np.ndarray) -> np.ndarray:
    """Alg. 4 as it was written before the legs were kept: every tour afresh."""
    alloc = start.copy()
    m = len(alloc)
    home = np.zeros(2)
    for i in range(m):
        pos = anchors[np.arange(m)[:, None], alloc].transpose(1, 0, 2)
        total = allocation_lengths_m(anchors, alloc)
        before = pos[:, i - 1] if i > 0 else np.tile(home, (3, 1))
        after = pos[:, i + 1] if i + 1 < m else np.tile(home, (3, 1))
        old = np.linalg.norm(pos[:, i] - before, axis=1) + np.linalg.norm(
            after - pos[:, i], axis=1
        )
        cand = anchors[i][PERMUTATIONS]
        new = np.linalg.norm(cand - before[None], axis=2) + np.linalg.norm(
            after[None] - cand, axis=2
        )
        worst = (total[None, :] - old[None, :] + new).max(axis=1)
        current = int(np.flatnonzero((alloc[i] == PERMUTATIONS).all(axis=1))[0])
        best = int(np.argmin(worst))
        if worst[best] < worst[current]:
            alloc[i] = PERMUTATIONS[best]
    return alloc


@given(st.integers(1, 40), st.integers(0, 10_000), st.booleans())
def test_kept_legs_give_bit_for_bit_the_recomputed_choices(
    m: int, seed: int, grid: bool
) -> None:
    rng = np.random.default_rng(seed)
    centre = rng.random((m, 1, 2)) * 3000
    if grid:  # equal legs: ties between choices
        anchors = (
            np.round(centre / 100) * 100 + np.round(rng.normal(0, 2, (m, 3, 2))) * 25
        )
    else:
        anchors = centre + rng.normal(0, 80, (m, 3, 2))
    start = greedy(anchors)
    assert np.array_equal(
        local_adjustment(anchors, start), _recomputing_local_adjustment(anchors, start)
    )


def _sequential_greedy(anchors: np.ndarray) -> np.ndarray:
    """Alg. 3 one segment at a time, as it was written first."""
    m = len(anchors)
    alloc = np.zeros((m, 3), dtype=np.int64)
    if m == 0:
        return alloc
    alloc[0] = PERMUTATIONS[0]
    for i in range(1, m):
        prev = anchors[i - 1][alloc[i - 1]]
        legs = np.linalg.norm(anchors[i][PERMUTATIONS] - prev[None, :, :], axis=2)
        alloc[i] = PERMUTATIONS[int(np.argmin(legs.max(axis=1)))]
    return alloc


@given(
    st.integers(0, 40),
    st.integers(0, 10_000),
    st.sampled_from(["disk", "grid", "point"]),
)
def test_batched_greedy_is_the_sequential_alg3(m: int, seed: int, layout: str) -> None:
    rng = np.random.default_rng(seed)
    centre = rng.random((m, 1, 2)) * 3000
    if layout == "disk":
        anchors = centre + rng.normal(0, 80, (m, 3, 2))
    elif layout == "grid":  # equal legs: ties between choices
        anchors = (
            np.round(centre / 100) * 100 + np.round(rng.normal(0, 2, (m, 3, 2))) * 25
        )
    else:  # a target's three anchors at one point: all six choices tie
        anchors = np.repeat(centre, 3, axis=1)
    assert np.array_equal(greedy(anchors), _sequential_greedy(anchors))


def test_tdca_at_scale_visits_every_target_once_on_the_numpy_path() -> None:
    from planner.tdca import tdca

    pts = np.random.default_rng(1).random((2500, 2)) * 5000
    tours = tdca(pts, 10, E)
    assert len(tours) == 10
    assert max(len(t.target_order) for t in tours) > EXACT_CHRISTOFIDES_LIMIT
    assert sorted(v for t in tours for v in t.target_order) == list(range(2500))


@pytest.mark.parametrize("layout", ["uniform", "duplicates", "collinear"])
def test_the_neighbour_list_path_tours_every_point(layout: str) -> None:
    from planner import christofides as chris

    rng = np.random.default_rng(11)
    n = chris.DENSE_LIMIT + 100
    if layout == "uniform":
        pts = rng.random((n, 2)) * 5000
    elif layout == "duplicates":
        base = rng.random((n // 2, 2)) * 5000
        pts = np.vstack([base, base])
    else:
        t = rng.random(n) * 5000
        pts = np.column_stack([t, 0.3 * t])
    order = christofides_cycle(pts)
    assert order[0] == 0
    assert sorted(order) == list(range(n))


def test_the_neighbour_list_path_matches_the_dense_one_in_length() -> None:
    from planner import christofides as chris

    pts = np.random.default_rng(2).random((1500, 2)) * 5000
    sparse = _closed_length(pts, chris._sparse_cycle(pts))
    dense = _closed_length(pts, christofides_cycle(pts))
    assert sparse / dense == pytest.approx(1.0, abs=0.05)

"""Anchor placement, eq. 3-5 energy by hand, and lower-bound validity."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.allocate import PERMUTATIONS
from planner.anchors import best_orientation, circle_anchors, random_anchors
from planner.bounds import (
    _lagrangian_tours,
    _prim,
    _tours_lengths,
    _transport_matrix,
    _triple_lengths,
    lower_bounds,
)
from planner.energy import closed_tour_length_m, route_energy_j
from planner.triples import home_transport
from planner.types import EnergyModel


def test_one_km_out_and_back_costs_e_mo_times_2000_plus_e_p() -> None:
    e = EnergyModel()
    length = closed_tour_length_m([[1000.0, 0.0, 100.0]])
    assert length == pytest.approx(2000.0)
    assert route_energy_j(length, 1, e, altitude_m=100.0) == pytest.approx(
        13.19 * 2000 + 308.71
    )


def test_random_anchors_uniform_in_disk() -> None:
    pts = random_anchors(np.zeros((4000, 2)), 100.0, np.random.default_rng(0))
    r = np.linalg.norm(pts, axis=2)
    assert (r <= 100.0).all()
    # uniform in area: half the points inside radius 100/sqrt(2)
    assert np.mean(r < 100 / np.sqrt(2)) == pytest.approx(0.5, abs=0.02)


def test_best_orientation_beats_every_grid_angle() -> None:
    first, last = np.array([1200.0, 300.0]), np.array([-400.0, 2500.0])

    def worst(theta: float) -> float:
        tri = circle_anchors(np.array([first, last]), 100.0, theta)
        return float(
            (np.linalg.norm(tri[0], axis=1) + np.linalg.norm(tri[1], axis=1)).max()
        )

    best = worst(best_orientation(first, last, 100.0))
    assert all(best <= worst(t) + 1e-6 for t in np.linspace(0, 2 * np.pi, 721))


def _brute_min_max(anchors: np.ndarray) -> float:
    """The exact min-max closed tour over every allocation, all at once: an
    oracle independent of the planner's own length code (home at the origin)."""
    n = len(anchors)
    rows = np.array(list(itertools.product(range(6), repeat=n)), dtype=np.int64)
    alloc = PERMUTATIONS[rows]  # (6**n, n, 3): anchor of each target per slot
    pos = anchors[np.arange(n)[None, :, None], alloc]  # (6**n, n, 3, 2)
    home = np.zeros((len(rows), 1, 3, 2))
    path = np.concatenate([home, pos, home], axis=1)
    lengths = np.linalg.norm(np.diff(path, axis=1), axis=3).sum(axis=1)  # (6**n, 3)
    return float(lengths.max(axis=1).min())


@pytest.mark.parametrize("seed", range(5))
def test_bounds_hold_against_the_exact_optimum_of_a_single_group(seed: int) -> None:
    rng = np.random.default_rng(seed)
    anchors = rng.random((4, 1, 2)) * 3000 + rng.normal(0, 100, size=(4, 3, 2))
    e = EnergyModel()
    opt = e.move_j_per_m * _brute_min_max(anchors) + e.measure_j * 4
    for b in lower_bounds(anchors, 3, e, altitude_m=100.0):
        assert b.energy_j <= opt + 1e-6, b.name


@pytest.mark.parametrize("seed", range(8))
def test_shared_pair_and_forest_bounds_hold_against_brute_force(seed: int) -> None:
    """Two groups, four targets: every split, order and allocation enumerated."""
    rng = np.random.default_rng(seed)
    anchors = rng.random((4, 1, 2)) * 4000 + rng.normal(0, 100, size=(4, 3, 2))
    e = EnergyModel()
    best = np.inf
    for mask in range(2**4):
        sides = [
            [i for i in range(4) if mask >> i & 1],
            [i for i in range(4) if not mask >> i & 1],
        ]
        worst = 0.0
        for side in sides:
            group = 0.0 if not side else np.inf
            for order in itertools.permutations(side):
                group = min(group, _brute_min_max(anchors[list(order)]))
            worst = max(worst, e.move_j_per_m * group + e.measure_j * len(side))
        best = min(best, worst)
    bounds = {b.name: b.energy_j for b in lower_bounds(anchors, 6, e, altitude_m=100.0)}
    assert set(bounds) == {
        "farthest-anchor",
        "spanning-tree average",
        "shared-pair",
        "far-forest",
        "far-tours",
        "far-partition",
    }
    for name, value in bounds.items():
        assert value <= best + 1e-6, name


@settings(max_examples=15, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_triple_lengths_are_the_exact_min_max_route_of_three_targets(seed: int) -> None:
    rng = np.random.default_rng(seed)
    anchors = rng.random((3, 1, 2)) * 3000 + rng.normal(0, 150, size=(3, 3, 2))
    brute = min(
        _brute_min_max(anchors[list(order)])
        for order in itertools.permutations(range(3))
    )
    assert _triple_lengths(anchors[None])[0] == pytest.approx(brute)


@settings(max_examples=10, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_bounds_hold_against_brute_force_for_three_groups_of_four_targets(
    seed: int,
) -> None:
    """Three groups, four targets (one group shares two): every split enumerated."""
    rng = np.random.default_rng(seed)
    anchors = rng.random((4, 1, 2)) * 5000 + rng.normal(0, 100, size=(4, 3, 2))
    e = EnergyModel()
    cost = {}
    for r in range(1, 5):
        for side in itertools.combinations(range(4), r):
            group = min(
                _brute_min_max(anchors[list(order)])
                for order in itertools.permutations(side)
            )
            cost[side] = e.move_j_per_m * group + e.measure_j * len(side)
    best = np.inf
    for labels in itertools.product(range(3), repeat=4):
        blocks = [tuple(i for i in range(4) if labels[i] == g) for g in range(3)]
        best = min(best, max(cost[b] for b in blocks if b))
    for b in lower_bounds(anchors, 9, e, altitude_m=100.0):
        assert b.energy_j <= best + 1e-6, b.name


def _k_tours_exact(d: np.ndarray, home: np.ndarray, k: int) -> float:
    """Brute force: the shortest k non-empty closed tours from home covering all."""
    n = len(d)

    def tour(block: tuple[int, ...]) -> float:
        best = np.inf
        for order in itertools.permutations(block):
            inner = sum(d[a, b] for a, b in itertools.pairwise(order))
            best = min(best, home[order[0]] + inner + home[order[-1]])
        return float(best)

    best = np.inf
    for labels in itertools.product(range(k), repeat=n):
        if len(set(labels)) < k or labels[0] != 0:
            continue
        blocks = [tuple(i for i in range(n) if labels[i] == g) for g in range(k)]
        best = min(best, sum(tour(b) for b in blocks))
    return float(best)


@settings(max_examples=12, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_far_tours_relaxation_is_below_the_exact_k_tours(seed: int) -> None:
    """Held-Karp on k tours: every k's relaxed length, at any penalties, and the
    bound itself stay below the brute-force optimum (6 targets, k <= 3)."""
    rng = np.random.default_rng(seed)
    triples = rng.random((6, 1, 2)) * 4000 + rng.normal(0, 100, size=(6, 3, 2))
    d = _transport_matrix(triples)
    home = home_transport(triples)
    e = EnergyModel()
    exact = [_k_tours_exact(d, home, k) for k in (1, 2, 3)]
    for pi in (np.zeros(6), rng.normal(0, 300, size=6)):
        _, _, w = _prim(d + pi[:, None] + pi[None, :])
        relaxed = _tours_lengths(w, home, pi, 3)
        assert np.all(relaxed <= np.array(exact) + 1e-6)
    optimum = min(
        (e.move_j_per_m * x + e.measure_j * 6) / k for k, x in enumerate(exact, start=1)
    )
    assert _lagrangian_tours(d, home, 3, e) <= optimum + 1e-6

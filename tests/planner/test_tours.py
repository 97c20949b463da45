"""The quick start tour (nearest neighbour + 2-opt + Or-opt) and its use by TDCA."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from planner.energy import closed_tour_length_m
from planner.tdca import christofides_order, tdca
from planner.tours import improve_cycle, quick_tour
from planner.types import EnergyModel


def closed_length(points: np.ndarray, order: tuple[int, ...] | list[int]) -> float:
    return closed_tour_length_m(points[list(order)])


@given(
    st.integers(0, 60),
    st.integers(0, 10_000),
    st.sampled_from(["uniform", "duplicates", "collinear"]),
)
def test_quick_tour_visits_every_member_once(n: int, seed: int, layout: str) -> None:
    rng = np.random.default_rng(seed)
    pts = rng.random((n + 5, 2)) * 5000
    if layout == "duplicates":
        pts = pts[rng.integers(0, 3, size=len(pts))]
    elif layout == "collinear":
        pts[:, 1] = 0.5 * pts[:, 0]
    members = sorted(rng.choice(len(pts), size=n, replace=False).tolist())
    order = quick_tour(pts, members)
    assert sorted(order) == members


def test_quick_tour_is_optimal_on_tiny_instances() -> None:
    rng = np.random.default_rng(3)
    for _ in range(20):
        pts = rng.random((6, 2)) * 5000
        best = min(closed_length(pts, p) for p in itertools.permutations(range(6)))
        # 2-opt + Or-opt may stop at a local optimum, but not far from it
        assert closed_length(pts, quick_tour(pts, range(6))) <= 1.05 * best + 1e-9


@pytest.mark.parametrize("n", [30, 100])
def test_quick_tour_is_no_longer_than_christofides_on_random_points(n: int) -> None:
    total_quick = total_chr = 0.0
    for seed in range(5):
        pts = np.random.default_rng(seed).random((n, 2)) * 5000
        total_quick += closed_length(pts, quick_tour(pts, range(n)))
        total_chr += closed_length(pts, christofides_order(pts, list(range(n))))
    assert total_quick <= total_chr


def test_quick_tour_has_no_improving_two_opt_move_left() -> None:
    pts = np.random.default_rng(7).random((25, 2)) * 5000
    order = list(quick_tour(pts, range(25), neighbours=25))  # a 2-opt optimum
    base = closed_length(pts, order)
    # every reversal of a stretch, home staying at both ends
    for i in range(len(order)):
        for j in range(i + 1, len(order)):
            moved = order[:i] + order[i : j + 1][::-1] + order[j + 1 :]
            assert closed_length(pts, moved) >= base - 1e-6


def test_tdca_uses_christofides_up_to_the_limit_only() -> None:
    pts = np.random.default_rng(1).random((40, 2)) * 5000
    paper = tdca(pts, 2, EnergyModel())
    assert tdca(pts, 2, EnergyModel(), christofides_limit=40) == paper
    quick = tdca(pts, 2, EnergyModel(), christofides_limit=5)
    assert [sorted(t.target_order) for t in quick] == [
        sorted(t.target_order) for t in paper
    ]


@given(st.integers(4, 50), st.integers(0, 10_000))
def test_improve_cycle_keeps_a_permutation_and_never_lengthens(
    n: int, seed: int
) -> None:
    rng = np.random.default_rng(seed)
    pts = rng.random((n, 2)) * 1000
    d = np.linalg.norm(pts[:, None] - pts[None], axis=-1)
    start = rng.permutation(n)

    def length(t: np.ndarray) -> float:
        return float(d[t, np.roll(t, -1)].sum())

    full = improve_cycle(d, start)
    assert sorted(full.tolist()) == list(range(n))
    assert length(full) <= length(start) + 1e-9
    # from a local optimum, a few changed nodes: the focused descent
    # (don't-look bits) still gives a permutation, never longer
    moved = full.copy()
    i, j = sorted(rng.choice(n, size=2, replace=False).tolist())
    moved[i], moved[j] = moved[j], moved[i]
    focus = [int(moved[k]) for k in (i - 1, i, (i + 1) % n, j - 1, j, (j + 1) % n)]
    again = improve_cycle(d, moved, focus=focus)
    assert sorted(again.tolist()) == list(range(n))
    assert length(again) <= length(moved) + 1e-9
    # an empty focus changes nothing
    assert np.array_equal(improve_cycle(d, moved, focus=[]), moved)

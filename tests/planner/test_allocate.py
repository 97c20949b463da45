"""Subproblem 2: Alg. 3 greedy, Alg. 4 local adjustment, random allocation."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from planner.allocate import (
    PERMUTATIONS,
    allocation_lengths_m,
    greedy,
    local_adjustment,
    random_allocation,
)


def _anchors(m: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    c = rng.random((m, 2)) * 5000
    return c[:, None, :] + rng.normal(0, 80, size=(m, 3, 2))


def test_six_choices() -> None:
    assert sorted(map(tuple, PERMUTATIONS)) == list(itertools.permutations(range(3)))


@given(st.integers(1, 30), st.integers(0, 10_000))
def test_rows_are_permutations(m: int, seed: int) -> None:
    a = _anchors(m, seed)
    for alloc in (
        greedy(a),
        local_adjustment(a, greedy(a)),
        random_allocation(m, np.random.default_rng(seed)),
    ):
        assert alloc.shape == (m, 3)
        assert all(sorted(row) == [0, 1, 2] for row in alloc.tolist())


@given(st.integers(1, 30), st.integers(0, 10_000))
def test_local_adjustment_never_raises_the_maximum(m: int, seed: int) -> None:
    a = _anchors(m, seed)
    start = greedy(a)
    adjusted = local_adjustment(a, start)
    assert (
        allocation_lengths_m(a, adjusted).max()
        <= allocation_lengths_m(a, start).max() + 1e-9
    )
    # and from a random start too
    rnd = random_allocation(m, np.random.default_rng(seed))
    assert allocation_lengths_m(a, local_adjustment(a, rnd)).max() <= (
        allocation_lengths_m(a, rnd).max() + 1e-9
    )


def test_greedy_picks_the_segment_with_the_shortest_longest_leg() -> None:
    # Second target is the first shifted 1 km east, with anchors listed in
    # another order: the translation mapping has all legs exactly 1 km.
    first = np.array([[0.0, 100.0], [86.6, -50.0], [-86.6, -50.0]])
    second = first[[2, 0, 1]] + [1000.0, 0.0]
    alloc = greedy(np.array([first, second]))
    assert alloc[0].tolist() == [0, 1, 2]
    assert alloc[1].tolist() == [1, 2, 0]


def test_lengths_by_hand() -> None:
    a = np.array([[[1000.0, 0.0], [0.0, 1000.0], [-1000.0, 0.0]]])
    lengths = allocation_lengths_m(a, np.array([[0, 1, 2]]))
    assert lengths.tolist() == pytest.approx([2000.0, 2000.0, 2000.0])


def test_empty_group() -> None:
    a = np.zeros((0, 3, 2))
    assert greedy(a).shape == (0, 3)
    assert allocation_lengths_m(a, greedy(a)).tolist() == [0.0, 0.0, 0.0]

"""planner.separation in blocks: the pruning's near pairs and near segments
are computed a block of candidate pairs at a time (so a fleet of 240 vehicles
needs no temporaries over every pair); any block size gives what one block
per neighbour cell does, in the same order."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import planner.separation as sep
from planner.separation import (
    PLAN_MARGIN_M,
    Knots,
    SafetyParams,
    _near_pairs,
    _NearSegments,
    _Pieces,
    _staggered,
    closest_and_under,
)
from tests.planner.test_separation_pruning import _fleet

_WHOLE = 10**12
"""A block size no test fleet reaches: one block per neighbour cell."""


def _near(
    pcs: _Pieces, kn: Knots, reach_m: float, within_m: float
) -> tuple[np.ndarray, ...]:
    got = _NearSegments.find(pcs, kn, reach_m, within_m)
    return (got.owner_a, got.owner_b, got.knot_a, got.knot_b, got.lo_s, got.hi_s)


@settings(max_examples=20, deadline=None)
@given(
    st.integers(0, 10_000),
    st.integers(2, 8),
    st.sampled_from([30.0, 150.0]),
    st.sampled_from([1, 3, 17, 500]),
    st.sampled_from([None, 2.0]),
)
def test_any_block_size_gives_the_same_pairs_and_segments(
    seed: int, n: int, spread_m: float, block: int, piece_s: float | None
) -> None:
    trs = _fleet(seed, n, spread_m)
    params = SafetyParams()
    piece_m = params.min_separation_m
    reach_m = params.min_separation_m + PLAN_MARGIN_M + piece_m
    within_m = params.min_separation_m + PLAN_MARGIN_M
    pcs = _Pieces.cut(trs, piece_m) if piece_s is None else _Pieces.cut(trs, 5.0, 2.0)
    kn = Knots.of(trs)
    mp = pytest.MonkeyPatch()
    try:
        mp.setattr(sep, "_BLOCK_PAIRS", _WHOLE)
        whole_pairs = _near_pairs(pcs, reach_m, piece_s)
        whole_near = _near(pcs, kn, reach_m, within_m)
        whole_delays = _staggered(trs, params)
        mp.setattr(sep, "_BLOCK_PAIRS", block)
        pairs = _near_pairs(pcs, reach_m, piece_s)
        near = _near(pcs, kn, reach_m, within_m)
        delays = _staggered(trs, params)
        closest = closest_and_under(trs, params.min_separation_m)
        mp.setattr(sep, "_BLOCK_PAIRS", _WHOLE)
        assert closest == closest_and_under(trs, params.min_separation_m)
    finally:
        mp.undo()
    for got, want in zip((*pairs, *near), (*whole_pairs, *whole_near), strict=True):
        assert got.dtype == want.dtype
        np.testing.assert_array_equal(got, want)
    assert delays == whole_delays


def test_no_near_pairs_gives_empty_arrays_of_the_usual_types() -> None:
    far = _fleet(1, 1, 30.0)  # one vehicle: nothing to pair
    pcs = _Pieces.cut(far, 10.0)
    later, earlier = _near_pairs(pcs, 20.5)
    assert later.dtype == earlier.dtype == np.int64
    assert len(later) == 0
    got = _NearSegments.find(pcs, Knots.of(far), 20.5, 10.5)
    assert len(got.owner_a) == 0
    assert got.knot_a.dtype == np.int64
    assert got.lo_s.dtype == np.float64

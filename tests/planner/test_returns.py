"""planner.returns: the ways home of a held fleet and when each one leaves."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.errors import InvalidScenarioError
from planner.returns import (
    RTL_ALT_M,
    RTL_CONE_SLOPE,
    return_trajectory,
    schedule_returns,
)
from planner.separation import (
    AIRBORNE_ABOVE_M,
    PLAN_MARGIN_M,
    SafetyParams,
    Trajectory,
    closest_approach,
    fleet_closest,
    launch_grid,
)
from planner.timing import Timing

TIMING = Timing(
    speed_m_s=10.0,
    hover_s=5.0,
    climb_m_s=2.5,
    descent_m_s=1.5,
    vehicles=(),
    spread_s=(),
    land_speed_m_s=0.5,
    land_alt_low_m=10.0,
    rtl_loiter_s=5.0,
)
PARAMS = SafetyParams()
SEP = PARAMS.min_separation_m


def _grid(n: int) -> dict[int, tuple[float, float, float]]:
    g = launch_grid(n, PARAMS.launch_spacing_m)
    return {i + 1: (float(g[i, 0]), float(g[i, 1]), 0.0) for i in range(n)}


def _ring(n: int, seed: int) -> dict[int, tuple[float, float, float]]:
    """``n`` vehicles held 100-1 500 m out at random bearings, on two layers."""
    rng = np.random.default_rng(seed)
    out = {}
    for i in range(n):
        r, a = rng.uniform(100, 1500), rng.uniform(0, 2 * math.pi)
        out[i + 1] = (r * math.cos(a), r * math.sin(a), 100.0 + 10.0 * (i % 2))
    return out


def test_the_way_home_is_an_arducopter_rtl() -> None:
    """Straight over the launch point at the height held, the loiter, the
    landing (fast, then slow below LAND_ALT_LOW); down to the airborne
    height over the launch point."""
    tr = return_trajectory(1, (300.0, 400.0, 100.0), (5.0, 0.0, 0.0), TIMING)
    fly_s = math.hypot(295.0, 400.0) / 10.0
    assert tr.times_s.tolist() == pytest.approx(
        [0.0, fly_s, fly_s + 5.0, fly_s + 5.0 + 90.0 / 1.5, fly_s + 5 + 60 + 8 / 0.5]
    )
    assert tr.points_enu[1].tolist() == pytest.approx([5.0, 0.0, 100.0])
    assert tr.points_enu[-1].tolist() == pytest.approx([5.0, 0.0, AIRBORNE_ABOVE_M])


def test_a_vehicle_below_rtl_alt_climbs_first_and_land_comes_straight_down() -> None:
    low = return_trajectory(1, (50.0, 0.0, 6.0), (0.0, 0.0, 0.0), TIMING)
    assert low.points_enu[1].tolist() == pytest.approx([50.0, 0.0, RTL_ALT_M])
    assert low.times_s[1] == pytest.approx((RTL_ALT_M - 6.0) / 2.5)
    # ArduCopter's cone: 3 m from its launch point it climbs to 9 m, not 15;
    # straight over it, not at all
    near = return_trajectory(1, (3.0, 0.0, 6.0), (0.0, 0.0, 0.0), TIMING)
    assert near.points_enu[1].tolist() == pytest.approx([3.0, 0.0, 3 * RTL_CONE_SLOPE])
    over = return_trajectory(1, (0.0, 0.0, 6.0), (0.0, 0.0, 0.0), TIMING)
    assert over.points_enu[:, 2].max() == pytest.approx(6.0)
    down = return_trajectory(1, (50.0, 20.0, 40.0), (0.0, 0.0, 0.0), TIMING, land=True)
    assert {tuple(p[:2]) for p in down.points_enu.tolist()} == {(50.0, 20.0)}
    assert down.times_s[-1] == pytest.approx(30.0 / 1.5 + 8.0 / 0.5)


def test_the_far_vehicle_waits_for_the_one_its_way_passes() -> None:
    """Both on one layer on one bearing: the far one's way runs over the near
    one, so the near one is timed first (the far one, following it at the
    same speed, needs no delay)."""
    starts = {1: (400.0, 0.0, 100.0), 2: (200.0, 0.0, 100.0)}
    launch = _grid(2)
    far = return_trajectory(1, starts[1], launch[1], TIMING)
    held = Trajectory(
        sysid=2, times_s=np.array([-10.0, 1e4]), points_enu=np.array([starts[2]] * 2)
    )
    near = closest_approach(far, held)
    assert near is not None
    assert near.distance_m < SEP
    r = schedule_returns(starts, launch, TIMING, PARAMS)
    assert r.order == (2, 1)
    assert r.delays_s == {1: 0.0, 2: 0.0}
    assert r.conflicts == ()
    assert r.closest is not None
    assert r.closest.distance_m >= SEP


def test_all_at_once_conflicts_and_the_schedule_keeps_the_minimum() -> None:
    starts, launch = _ring(12, seed=0), _grid(12)
    r = schedule_returns(starts, launch, TIMING, PARAMS)
    at_once = fleet_closest(
        [return_trajectory(s, starts[s], launch[s], TIMING) for s in starts]
    )
    assert at_once[0].distance_m < SEP  # what the schedule is for
    assert r.conflicts == ()
    assert r.closest is not None
    assert r.closest.distance_m >= SEP
    # every delay is a whole number of steps; the first to go leaves at once
    assert all(d / PARAMS.delay_step_s == round(d) for d in r.delays_s.values())
    assert r.delays_s[r.order[0]] == 0.0
    assert r.end_s == max(float(t.times_s[-1]) for t in r.trajectories.values())


def test_landing_in_place_is_timed_too() -> None:
    """One held 10 m straight above another: landing at once would bring the
    upper one down onto the lower one."""
    starts = {1: (100.0, 0.0, 100.0), 2: (100.0, 0.0, 110.0), 3: (400.0, 0.0, 100.0)}
    r = schedule_returns(starts, _grid(3), TIMING, PARAMS, land=True)
    assert r.delays_s[3] == 0.0  # far from both
    assert r.delays_s[2] > r.delays_s[1] == 0.0  # the lower one first
    assert r.closest is not None
    assert r.closest.distance_m >= SEP - PLAN_MARGIN_M
    assert [c for c in r.conflicts if c.distance_m < SEP - 1.0] == []


def test_a_cycle_is_reported() -> None:
    """Each vehicle's way home runs over the other holding: no order keeps
    them apart, and the closing check names the pair."""
    starts = {1: (0.0, 0.0, 100.0), 2: (200.0, 0.0, 100.0)}
    launch = {1: (300.0, 0.0, 0.0), 2: (-100.0, 0.0, 0.0)}
    r = schedule_returns(starts, launch, TIMING, PARAMS)
    assert sorted(r.delays_s) == [1, 2]
    assert [(c.sysid_a, c.sysid_b) for c in r.conflicts] == [(1, 2)]
    assert r.conflicts[0].distance_m < SEP


def test_a_vehicle_on_the_ground_is_sent_at_once_and_is_no_obstacle() -> None:
    starts = {1: (0.0, 0.0, 0.5), 2: (300.0, 0.0, 100.0)}
    r = schedule_returns(starts, _grid(2), TIMING, PARAMS)
    assert r.on_ground == frozenset({1})
    assert r.delays_s == {1: 0.0, 2: 0.0}
    assert list(r.trajectories) == [2]
    assert r.closest is None


def test_bad_positions_are_refused_by_name() -> None:
    with pytest.raises(InvalidScenarioError, match="sysid 3: no launch point"):
        schedule_returns({3: (0.0, 0.0, 50.0)}, _grid(2), TIMING, PARAMS)
    with pytest.raises(InvalidScenarioError, match=r"sysid 1: position .* not finite"):
        schedule_returns({1: (math.nan, 0.0, 50.0)}, _grid(1), TIMING, PARAMS)


@settings(max_examples=25, deadline=None)
@given(n=st.integers(2, 8), seed=st.integers(0, 10_000), land=st.booleans())
def test_the_closing_check_is_every_pair_and_free_ways_keep_the_minimum(
    n: int, seed: int, land: bool
) -> None:
    """The reported conflicts are exactly the pairs a check of every pair
    finds under the minimum; without them every pair keeps it."""
    starts = _ring(n, seed)
    r = schedule_returns(starts, _grid(n), TIMING, PARAMS, land=land)
    trs = list(r.trajectories.values())
    every = [
        a
        for i, x in enumerate(trs)
        for y in trs[i + 1 :]
        if (a := closest_approach(x, y)) is not None
    ]
    under = sorted((a.sysid_a, a.sysid_b) for a in every if a.distance_m < SEP - 1e-9)
    assert sorted((c.sysid_a, c.sysid_b) for c in r.conflicts) == under
    assert min(a.distance_m for a in every) == pytest.approx(r.closest.distance_m)  # type: ignore[union-attr]
    # the holds start before any way home leaves, a tolerance early
    assert all(t.times_s[0] < -PARAMS.takeoff_tolerance_s for t in trs)


@settings(max_examples=40, deadline=None)
@given(
    n=st.integers(1, 6),
    seed=st.integers(0, 10_000),
    shift_s=st.floats(-200.0, 400.0),
)
def test_the_delay_search_sees_each_pairs_closest_approach(
    n: int, seed: int, shift_s: float
) -> None:
    """The delay search's clearance (the stagger's kernel on every pair of
    segments) is what closest_approach gives pair by pair, holds and knot
    counts mixed."""
    from planner.returns import _held, _Placed

    starts = _ring(n + 1, seed)
    launch = _grid(n + 1)
    rng = np.random.default_rng(seed)
    ways = {
        s: return_trajectory(
            s, starts[s], launch[s], TIMING, land=bool(rng.random() < 0.3)
        )
        for s in starts
    }
    placed = _Placed()
    trs = []
    for s in range(1, n + 1):
        tr = _held(ways[s], 3.5, float(rng.integers(0, 120)))
        placed.add(tr)
        trs.append(tr)
    way = ways[n + 1].shifted(shift_s)
    pairs = [a.distance_m for t in trs if (a := closest_approach(way, t)) is not None]
    want = min(pairs, default=math.inf)
    got = placed.against(ways[n + 1], 1e9)(shift_s)  # every pair: exact
    assert got == pytest.approx(want, rel=1e-9, abs=1e-9)
    near = placed.against(ways[n + 1], SEP)(shift_s)  # exact under the reach
    if want < SEP:
        assert near == pytest.approx(want, rel=1e-9, abs=1e-9)
    else:
        assert near >= SEP


def test_the_abort_energy_is_the_hold_the_way_and_the_landing() -> None:
    """300 m at e_mo, a 40 s hold and the 5 s loiter at the hover power, the
    climb-free landing from 100 m at the hover power over its time (or per
    metre with a fitted vertical constant)."""
    starts = {1: (300.0, 0.0, 100.0), 2: (0.0, 300.0, 100.0)}
    launch = {1: (0.0, 0.0, 0.0), 2: (0.0, 0.0, 0.0)}
    r = schedule_returns(starts, launch, TIMING, PARAMS)
    s = max(r.delays_s, key=lambda k: r.delays_s[k])
    d = r.delays_s[s]
    assert d > 0  # the same landing spot: one waits
    from planner.returns import abort_energy_j

    landing_s = 90.0 / 1.5 + 8.0 / 0.5
    e = abort_energy_j(r.trajectories[s], d, move_j_per_m=13.19, hover_w=150.0)
    assert e == pytest.approx(13.19 * 300 + 150.0 * (d + 5.0 + landing_s))
    fitted = abort_energy_j(
        r.trajectories[s], d, move_j_per_m=13.19, hover_w=150.0, vertical_j_per_m=40.0
    )
    assert fitted == pytest.approx(13.19 * 300 + 150.0 * (d + 5.0) + 40.0 * 98.0)

"""planner.separation at scale: the pruned stagger and closing check give the
brute-force results, and the stop criterion bounds the stagger safely."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.separation import (
    SHIFT_STEP_S,
    SafetyParams,
    Trajectory,
    _stagger,
    _staggered,
    closest_and_under,
    closest_approach,
    deconflict,
    fleet_closest,
    trajectory,
)
from planner.timing import plan_timing
from tests.planner.test_separation import _random_two_group_plan


def _brute_delays(trs: list[Trajectory], params: SafetyParams) -> list[float]:
    """The reference: every vehicle against every earlier one, every shift."""
    placed: list[Trajectory] = []
    delays = []
    for tr in trs:
        d = _stagger(tr, placed, params)
        delays.append(d)
        placed.append(tr.shifted(d))
    return delays


def _at(tr: Trajectory, t_s: float) -> np.ndarray:
    """Where ``tr`` is at ``t_s`` (linear between its knots)."""
    return np.array([np.interp(t_s, tr.times_s, tr.points_enu[:, i]) for i in range(3)])


def _fleet(seed: int, n: int, spread_m: float) -> list[Trajectory]:
    """Random vehicles climbing from launch points 5 m apart near home, a few
    legs and hovers out to ``spread_m``, and back down: many near pairs."""
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        x0, y0 = 5.0 * (k % 4), 5.0 * (k // 4)
        layer = 20.0 + 10.0 * (k % 2)
        pts = [(x0, y0, 2.0), (x0, y0, layer)]
        times = [0.4, layer / 5.0]
        t = times[-1]
        for _ in range(int(rng.integers(1, 4))):
            p = (*rng.uniform(-spread_m, spread_m, 2), layer)
            t += float(np.linalg.norm(np.subtract(p, pts[-1]))) / 10.0 + 1e-3
            pts.append(p)
            times.append(t)
            t += float(rng.uniform(0.0, 3.0))
            pts.append(p)
            times.append(t)
        t += float(np.linalg.norm(np.subtract((x0, y0, layer), pts[-1]))) / 10.0 + 1e-3
        pts += [(x0, y0, layer), (x0, y0, 2.0)]
        times += [t, t + (layer - 2.0) / 3.0]
        out.append(
            Trajectory(
                sysid=k + 1,
                times_s=np.array(times) + float(rng.uniform(0.0, 2.0)),
                points_enu=np.array(pts, dtype=np.float64),
            )
        )
    return out


@settings(max_examples=25, deadline=None)
@given(
    st.integers(0, 10_000),
    st.integers(2, 7),
    st.sampled_from([30.0, 150.0]),
    st.sampled_from([0.0, 1.0, 3.0]),
    st.sampled_from([None, 0.0, 4.0]),
    st.sampled_from([1.0, 0.5]),
)
def test_the_pruned_stagger_gives_the_brute_force_delays(
    seed: int,
    n: int,
    spread_m: float,
    tol: float,
    max_delay: float | None,
    step: float,
) -> None:
    trs = _fleet(seed, n, spread_m)
    params = SafetyParams(
        takeoff_tolerance_s=tol, max_delay_s=max_delay, delay_step_s=step
    )
    found, cut = _staggered(trs, params)
    assert cut is None
    assert found == _brute_delays(trs, params)


@settings(max_examples=25, deadline=None)
@given(
    st.integers(0, 10_000),
    st.integers(2, 7),
    st.sampled_from([30.0, 150.0]),
    st.sampled_from([0.0, 2.0]),
)
def test_the_pruned_closing_check_gives_the_brute_force_pairs(
    seed: int, n: int, spread_m: float, delay_each_s: float
) -> None:
    """Closest pair and every pair under the minimum, as fleet_closest finds
    them (delays from none, where nearly all pairs conflict, to a few s)."""
    trs = [
        tr.shifted(delay_each_s * k) for k, tr in enumerate(_fleet(seed, n, spread_m))
    ]
    every = fleet_closest(trs)
    closest, under = closest_and_under(trs, 10.0)
    if not every:
        assert closest is None
        return
    assert closest is not None
    assert closest.distance_m == np.float64(every[0].distance_m) or math.isclose(
        closest.distance_m, every[0].distance_m, abs_tol=1e-9
    )
    assert (closest.sysid_a, closest.sysid_b) == (every[0].sysid_a, every[0].sysid_b)
    brute = [x for x in every if x.distance_m < 10.0 - 1e-9]
    assert [(x.sysid_a, x.sysid_b) for x in under] == [
        (x.sysid_a, x.sysid_b) for x in brute
    ]
    for got, ref in zip(under, brute, strict=True):
        assert math.isclose(got.distance_m, ref.distance_m, abs_tol=1e-9)
        # The same moment, or another as close (a pair can come equally near
        # twice, on the way out and back): the pair is that far apart then.
        if not math.isclose(got.time_s, ref.time_s, abs_tol=1e-6):
            a, b = (
                next(t for t in trs if t.sysid == s) for s in (got.sysid_a, got.sysid_b)
            )
            apart = np.linalg.norm(_at(a, got.time_s) - _at(b, got.time_s), axis=0)
            assert math.isclose(float(apart), ref.distance_m, abs_tol=1e-6)
    baseline, _ = closest_and_under(trs, None)
    assert baseline is not None
    assert math.isclose(baseline.distance_m, every[0].distance_m, abs_tol=1e-9)


def test_the_stagger_polls_its_stop_once_per_vehicle_and_falls_back_safely() -> None:
    """A stop true from the third vehicle on: those take off one after
    another's landing, which keeps the minimum under every takeoff error
    within the tolerance, and the closing check finds no conflict."""
    p = _random_two_group_plan(3)
    polls: list[int] = []

    def stop() -> bool:
        polls.append(1)
        return len(polls) >= 3

    sf = deconflict(p, plan_timing(p), SafetyParams(), stop=stop)
    assert len(polls) == 3  # polled until it said stop, then not again
    assert sf.stagger_cut_sysid == 3
    assert not sf.conflicts
    takeoff = sf.takeoff_s
    full = deconflict(p, plan_timing(p), SafetyParams())
    assert full.stagger_cut_sysid is None
    assert [takeoff[s] for s in (1, 2)] == [full.takeoff_s[s] for s in (1, 2)]
    # each late vehicle is airborne only after every earlier one is down,
    # even taking off the whole tolerance early
    trs = {
        s: trajectory(
            p, sf.timing, s, launch_enu=sf.launch_enu[s], altitude_m=sf.altitudes_m[s]
        )
        for s in takeoff
    }
    tol = SafetyParams().takeoff_tolerance_s
    for s in range(3, 7):
        down = max(float(trs[k].times_s[-1]) for k in range(1, s))
        assert float(trs[s].times_s[0]) - tol > down
    assert max(takeoff.values()) > max(full.takeoff_s.values())


def test_a_shift_grid_step_is_what_the_brute_force_checks() -> None:
    """The pruned search looks up the same grid of shifts (SHIFT_STEP_S)."""
    trs = _fleet(1, 3, 30.0)
    params = SafetyParams(takeoff_tolerance_s=1.0)
    found, _ = _staggered(trs, params)
    for k, d in enumerate(found):
        for j in range(k):
            for shift in np.arange(-1.0, 1.0 + 1e-9, SHIFT_STEP_S):
                got = closest_approach(
                    trs[k].shifted(d + float(shift)), trs[j].shifted(found[j])
                )
                assert got is None or got.distance_m >= 10.5 - 1e-6

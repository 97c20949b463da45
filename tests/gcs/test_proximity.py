"""gcs.proximity: the closest approach of a fleet from its position reports,
checked against a brute-force sampler of the interpolated tracks."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gcs.proximity import Approach, FlatFrame, ProximityMonitor, approach_text
from planner.geo import LocalFrame
from planner.types import GeoPoint

Track = list[tuple[float, tuple[float, float, float], float]]


def _tracks() -> st.SearchStrategy[dict[int, Track]]:
    coord = st.floats(-60.0, 60.0, allow_nan=False)
    height = st.floats(0.0, 12.0, allow_nan=False)

    def track(n: int) -> st.SearchStrategy[Track]:
        steps = st.lists(st.floats(0.1, 3.0), min_size=n, max_size=n)
        start = st.floats(0.0, 5.0)
        points = st.lists(
            st.tuples(st.tuples(coord, coord, coord), height), min_size=n, max_size=n
        )
        return st.builds(
            lambda t0, dts, ps: [
                (t0 + sum(dts[: i + 1]), p, h) for i, (p, h) in enumerate(ps)
            ],
            start,
            steps,
            points,
        )

    one = st.integers(2, 8).flatmap(track)
    return st.dictionaries(st.integers(1, 5), one, min_size=2, max_size=4)


K = 400
"""Samples per interval between report times in the brute force."""


def brute_force(tracks: dict[int, Track], floor: float) -> tuple[float, float]:
    """The smallest distance of any pair at the same time, sampled densely on
    the interpolated tracks (np.interp) where both are above ``floor``; and
    how far the true minimum can lie below it (relative speed x half a
    sample spacing)."""
    best, slack = math.inf, 0.0
    ids = sorted(tracks)
    for i, a in enumerate(ids):
        for b in ids[i + 1 :]:
            ta = np.array([t for t, _, _ in tracks[a]])
            tb = np.array([t for t, _, _ in tracks[b]])
            lo, hi = max(ta[0], tb[0]), min(ta[-1], tb[-1])
            if hi <= lo:
                continue
            knots = np.unique(np.concatenate([[lo, hi], ta, tb]))
            knots = knots[(knots >= lo) & (knots <= hi)]
            ts = np.unique(
                np.concatenate(
                    [np.linspace(x, y, K) for x, y in itertools.pairwise(knots)]
                )
            )

            def at(tr: Track, times: np.ndarray, ts: np.ndarray = ts) -> np.ndarray:
                cols = [np.array([p[k] for _, p, _ in tr]) for k in range(3)]
                cols.append(np.array([h for _, _, h in tr]))
                return np.stack([np.interp(ts, times, c) for c in cols], axis=1)

            pa, pb = at(tracks[a], ta), at(tracks[b], tb)
            up = (pa[:, 3] > floor) & (pb[:, 3] > floor)
            d = np.linalg.norm(pa[:, :3] - pb[:, :3], axis=1)
            if up.any():
                best = min(best, float(d[up].min()))
            dt = np.diff(ts)
            if len(dt):
                speed = np.abs(np.diff(d)) / np.where(dt > 0, dt, 1)
                slack = max(slack, float((speed * dt).max()))
    return best, slack


def step(
    m: ProximityMonitor, sysid: int, t: float, p: tuple[float, float, float], h: float
) -> list[Approach]:
    """One report, then an update (as ``gcs fly`` does after each poll)."""
    m.feed(sysid, t, p, h)
    return m.update()


def feed_all(
    monitor: ProximityMonitor, tracks: dict[int, Track], every: int = 1
) -> list[Approach]:
    """Every report, in time order across the vehicles (as received), with
    an update after every ``every`` reports and at the end."""
    reports = sorted((t, s, p, h) for s, tr in tracks.items() for t, p, h in tr)
    warnings: list[Approach] = []
    for k, (t, s, p, h) in enumerate(reports):
        monitor.feed(s, t, p, h)
        if k % every == 0:
            warnings += monitor.update()
    return warnings + monitor.update()


@settings(max_examples=150, deadline=None)
@given(_tracks(), st.integers(1, 7))
def test_closest_approach_is_the_brute_force_minimum(
    tracks: dict[int, Track], every: int
) -> None:
    monitor = ProximityMonitor(min_separation_m=10.0, max_gap_s=math.inf)
    warnings = feed_all(monitor, tracks, every)
    best, slack = brute_force(tracks, floor=2.0)
    if monitor.closest is None:
        assert best == math.inf
        assert warnings == []
        return
    got = monitor.closest.distance_m
    # The monitor's is the exact minimum of the interpolated tracks: never
    # above a sample of them, and below the samples' minimum by at most what
    # the pair can close between two samples.
    assert got <= best + 1e-6
    assert got >= best - slack - 1e-6
    # the flight's closest is a pair's closest, and no pair came closer (two
    # pairs may tie: the monitor keeps the one that got there first)
    assert monitor.closest == monitor.pair_closest[monitor.closest.sysids]
    assert got == min(a.distance_m for a in monitor.pair_closest.values())
    # A warning for every pair that came within 1.5 x the minimum.
    warned = {w.sysids for w in warnings}
    near = {k for k, a in monitor.pair_closest.items() if a.distance_m < 15.0}
    assert warned == near


@settings(max_examples=60, deadline=None)
@given(_tracks(), st.randoms(use_true_random=False))
def test_vehicles_reports_may_interleave_in_any_order(
    tracks: dict[int, Track], rnd: object
) -> None:
    """Each vehicle's reports in order, the vehicles interleaved at random
    once each has reported: the same closest approach as in time order."""
    import random

    assert isinstance(rnd, random.Random)
    in_order = ProximityMonitor(min_separation_m=10.0, max_gap_s=math.inf)
    feed_all(in_order, tracks)
    mixed = ProximityMonitor(min_separation_m=10.0, max_gap_s=math.inf)
    queues = {s: list(tr) for s, tr in tracks.items()}
    # Every vehicle known first (its first report), as in a flight: the
    # vehicles report long before two of them are airborne.
    for s in sorted(queues, key=lambda s: queues[s][0][0]):
        t, p, h = queues[s].pop(0)
        step(mixed, s, t, p, h)
    queues = {s: q for s, q in queues.items() if q}
    while queues:
        s = rnd.choice(sorted(queues))
        t, p, h = queues[s].pop(0)
        step(mixed, s, t, p, h)
        if not queues[s]:
            del queues[s]
    if in_order.closest is None:
        assert mixed.closest is None
    else:
        assert mixed.closest is not None
        assert mixed.closest.distance_m == pytest.approx(
            in_order.closest.distance_m, abs=1e-9
        )


def test_two_vehicles_crossing_between_reports() -> None:
    """Head-on at 10 m/s each on parallel lines 3 m apart, reported once a
    second: they pass at t = 5.5 s, between two reports, 3 m apart (the
    minimum to the millimetre); warned within 15 m, then again below 10 m."""
    m = ProximityMonitor(min_separation_m=10.0)
    warnings = []
    for k in range(12):
        t = float(k)
        warnings += step(m, 1, t, (-55.0 + 10 * t, 0.0, 100.0), 100.0)
        warnings += step(m, 2, t, (55.0 - 10 * t, 3.0, 100.0), 100.0)
    assert m.closest is not None
    assert m.closest.sysids == (1, 2)
    assert m.closest.distance_m == pytest.approx(3.0, abs=1e-9)
    assert m.closest.time_s == pytest.approx(5.5)
    assert m.closest.midpoint_enu == pytest.approx((0.0, 1.5, 100.0))
    assert [round(w.distance_m, 1) for w in warnings] == [10.4, 3.0]


def test_on_the_ground_and_across_a_dropout_nothing_counts() -> None:
    m = ProximityMonitor(min_separation_m=10.0, max_gap_s=2.0)
    # Side by side on the ground, 1 m apart, then up to 1.9 m: not airborne.
    for t in range(5):
        step(m, 1, float(t), (0.0, 0.0, 0.0), 1.9 * t / 4)
        step(m, 2, float(t), (1.0, 0.0, 0.0), 1.9 * t / 4)
    assert m.closest is None
    # Both at 50 m; vehicle 2 silent for 5 s while 1 flies through its spot.
    step(m, 1, 10.0, (0.0, 0.0, 50.0), 50.0)
    step(m, 2, 10.0, (100.0, 0.0, 50.0), 50.0)
    step(m, 1, 12.0, (100.0, 0.0, 50.0), 50.0)
    step(m, 2, 15.0, (100.0, 0.0, 50.0), 50.0)
    step(m, 1, 15.0, (200.0, 0.0, 50.0), 50.0)
    assert m.closest is None  # 1 passed where 2 was, but 2's track has a hole
    step(m, 2, 16.0, (100.0, 0.0, 50.0), 50.0)
    step(m, 1, 16.0, (300.0, 0.0, 50.0), 50.0)
    assert m.closest is not None
    assert m.closest.distance_m == pytest.approx(100.0)  # at t = 15


def test_a_pair_is_warned_again_only_after_it_opened_up() -> None:
    m = ProximityMonitor(min_separation_m=10.0)
    gaps = [30, 14, 13, 14, 16, 30, 12, 30]  # metres apart, once a second
    said = []
    for t, gap in enumerate(gaps):
        step(m, 1, float(t), (0.0, 0.0, 50.0), 50.0)
        said += [
            (t, round(w.distance_m))
            for w in step(m, 2, float(t), (gap, 0.0, 50.0), 50.0)
        ]
    assert said == [(1, 14), (6, 12)]


def test_flat_frame_agrees_with_the_local_frame_and_inverts() -> None:
    home = GeoPoint(lat_deg=47.397742, lon_deg=8.545594, alt_m=488.0)
    flat, exact = FlatFrame(home), LocalFrame(home)
    a = (47.4012, 8.5521, 588.0)
    b = (47.40125, 8.55215, 590.0)
    pa, pb = flat.to_enu(*a), flat.to_enu(*b)
    ea, eb = exact.to_enu(list(a)), exact.to_enu(list(b))
    assert math.dist(pa, pb) == pytest.approx(float(np.linalg.norm(ea - eb)), abs=0.01)
    assert flat.to_geodetic(pa) == pytest.approx(a, abs=1e-9)
    text = approach_text(
        Approach(sysids=(1, 2), distance_m=7.94, time_s=12.3, midpoint_enu=pa),
        flat,
        t0_s=2.0,
    )
    assert (
        text
        == "sysid 1 and 2: 7.9 m apart at t+10.3 s over 47.4012000, 8.5521000, 588.0 m AMSL"
    )


def test_bad_parameters_are_refused() -> None:
    with pytest.raises(ValueError, match="min_separation_m"):
        ProximityMonitor(min_separation_m=0.0)
    with pytest.raises(ValueError, match="warn_factor"):
        ProximityMonitor(min_separation_m=10.0, warn_factor=math.nan)


def test_beside_a_silent_vehicle_a_track_stays_short() -> None:
    m = ProximityMonitor(min_separation_m=10.0, max_gap_s=2.0)
    step(m, 2, 0.0, (0.0, 0.0, 50.0), 50.0)  # then never again
    for k in range(1, 2000):
        step(m, 1, k * 0.2, (100.0, 0.0, 50.0), 50.0)
    assert len(m._tracks[1]) <= 12  # 2 s of reports, not 400 s

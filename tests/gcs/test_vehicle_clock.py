"""A vehicle's clock on the gcs's: fitted through jittered arrivals."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gcs.vehicle_clock import BootClock


def test_before_the_fit_the_arrival_time_is_used() -> None:
    c = BootClock()
    assert c.boot_ms_now(5.0) is None
    c.observe(1000, 5.0)
    assert c.at(1000, 5.0) == 5.0
    assert c.boot_ms_now(6.0) == 1000.0  # no rate yet: the latest heard


@settings(max_examples=40, deadline=None)
@given(
    speedup=st.sampled_from([1.0, 20.0, 100.0]),
    seed=st.integers(0, 2**16),
)
def test_the_line_removes_arrival_jitter(speedup: float, seed: int) -> None:
    """Reports every 2 s of vehicle time arrive 0-10 ms late (wall): mapped
    back onto the gcs clock the error is far below the jitter, in vehicle
    time a fraction of what the arrival times alone would give at 100 x."""
    rng = np.random.default_rng(seed)
    c = BootClock()
    t0 = 1234.5
    boots = np.arange(0, 400_000, 2000)
    true_s = t0 + boots / 1000.0 / speedup
    arrived = true_s + rng.uniform(0.0, 0.010, len(boots))
    for b, r in zip(boots, arrived, strict=True):
        c.observe(int(b), float(r))
    mapped = np.array(
        [c.at(int(b), float(r)) for b, r in zip(boots, arrived, strict=True)]
    )
    # The line passes through the mean delay (5 ms); what is left is its spread.
    err = mapped - true_s - 0.005
    assert np.max(np.abs(err)) < 0.002
    # The vehicle's time now, predicted from its recent reports.
    later = float(arrived[-1]) + 0.5 / speedup
    got = c.boot_ms_now(later)
    assert got is not None
    true_ms = (later - t0) * speedup * 1000.0
    # Late by about the least delay of the recent reports (of 0-10 ms of wall
    # time: the newest report alone could be 10 ms late), give or take the
    # fitted rate's error over the extrapolation (0.5 ms of wall time).
    least_ms = float(np.min((arrived - true_s)[true_s > later - 1.0])) * 1000.0
    assert true_ms - (least_ms + 0.5) * speedup <= got <= true_ms + 0.5 * speedup


def test_a_clock_that_goes_back_starts_over() -> None:
    c = BootClock()
    for k in range(10):
        c.observe(1000 * k, 100.0 + k)
    assert c.at(5000, 0.0) == pytest.approx(105.0)
    c.observe(500, 200.0)  # rebooted
    assert c.at(500, 200.0) == 200.0  # not fitted again yet
    for k in range(1, 10):
        c.observe(500 + 1000 * k, 200.0 + 2.0 * k)  # now at half speed
    assert c.at(2500, 0.0) == pytest.approx(204.0)


def test_a_backlog_read_in_one_go_does_not_set_the_clock_back() -> None:
    """At 100 x the position stream comes at 25 Hz of wall time (a report per
    4 s of flight). The gcs stalls 100 ms and reads the reports queued
    meanwhile at once: the vehicle's time now stays within a report of the
    truth, where the latest report read alone says 10 s (100 ms) less."""
    c = BootClock()
    period_ms, wall_s = 4000, 0.04
    for k in range(400):  # 16 s of gcs time
        c.observe(period_ms * k, 10.0 + wall_s * k)
    late = 10.0 + wall_s * 399 + 0.1  # stalled: reports 400 and 401 queued
    true_ms = period_ms * 399 + 0.1 * 100 * 1000.0
    for k in (400, 401):
        c.observe(period_ms * k, late)
        got = c.boot_ms_now(late)
        assert got is not None
        assert true_ms - period_ms <= got <= true_ms + 50.0


def test_a_backlog_heard_first_does_not_run_the_clock_ahead() -> None:
    """A loaded gcs reads its first 40 reports of a vehicle at 100 x (8 s of
    flight) in one go: they span 8 vehicle seconds but no gcs time, so their
    line would say the vehicle runs thousands of times faster than the gcs.
    The vehicle's time 10 ms later stays near the latest report (the gcs
    that anchored a takeoff on it waited half an hour of vehicle time)."""
    c = BootClock()
    for k in range(40):
        c.observe(1_000_000 + 200 * k, 8.112 + 1e-5 * k)
    got = c.boot_ms_now(8.122)
    assert got is not None
    latest_ms = 1_000_000 + 200 * 39
    assert latest_ms <= got <= latest_ms + 2 * 0.010 * 100 * 1000.0
    # once the reports span gcs time too (4 s of them here), the line is
    # used again, within a report of the truth
    for k in range(40, 2040):
        c.observe(1_000_000 + 200 * k, 8.112 + 0.002 * (k - 39))
    t = 8.112 + 0.002 * 2000 + 0.01
    now = c.boot_ms_now(t)
    assert now is not None
    assert now == pytest.approx(1_000_000 + 200 * 2039 + 0.01 * 100_000, abs=200)


@pytest.mark.parametrize("regular", [100, 300])
def test_a_backlog_weighs_as_one_report_in_the_fit(regular: int) -> None:
    """The 40 reports of a backlog read in one go at 100 x were each late by
    up to its 8 s of flight: in the line they would pull the rate up for a
    long while (1.9 s of vehicle time ahead after 100 regular reports, 0.35 s
    after 300). Only the latest of them, the least late, is fitted."""
    c = BootClock()
    for k in range(40):
        c.observe(1_000_000 + 200 * k, 8.112 + 1e-5 * k)
    base_ms, t0 = 1_000_000 + 200 * 39, 8.112 + 1e-5 * 39
    for k in range(1, regular + 1):
        c.observe(base_ms + 2000 * k, t0 + 0.02 * k)  # 50 Hz of gcs time
    t = t0 + 0.02 * regular + 0.01
    got = c.boot_ms_now(t)
    assert got is not None
    assert got == pytest.approx(base_ms + 2000 * regular + 0.01 * 100_000, abs=10.0)

"""planner.stop: one plan's TimeLimit and its shares, on a fake clock."""

from __future__ import annotations

import math

import pytest

from planner.stop import TIME_LIMIT_MARGIN, Deadline, TimeLimit, time_limit_stop
from planner.types import PlanParams


class FakeClock:
    def __init__(self) -> None:
        self.now_s = 0.0

    def __call__(self) -> float:
        return self.now_s


def test_time_limit_stop_keeps_the_margin_and_knows_the_limit_itself() -> None:
    clock = FakeClock()
    clock.now_s = 100.0
    stop = time_limit_stop(PlanParams(time_limit_s=10.0), clock)
    assert stop.until_s == pytest.approx(100.0 + (1 - TIME_LIMIT_MARGIN) * 10.0)
    assert stop.end_s == 110.0
    clock.now_s = 109.0
    assert not stop(0)
    assert stop.remaining_s() == pytest.approx(0.5)
    clock.now_s = 109.5
    assert stop()
    assert stop(7)
    assert not stop.overdue()
    clock.now_s = 110.0
    assert stop.overdue()


def test_shares_and_reserves_end_by_the_limit() -> None:
    clock = FakeClock()
    stop = TimeLimit(clock=clock, until_s=10.0, end_s=11.0)
    half = stop.share(0.5)
    assert (half.until_s, half.end_s) == (5.0, 11.0)
    clock.now_s = 8.0
    assert half()
    assert not stop()
    assert stop.share(2.0).until_s == 10.0  # never past the limit
    clock.now_s = 12.0
    assert stop.share(0.5).until_s == 12.0  # past it: true at once
    assert stop.share(0.5)()
    kept = stop.minus(3.0)
    assert (kept.until_s, kept.end_s) == (7.0, 11.0)
    with pytest.raises(ValueError, match="nan"):
        TimeLimit(clock=clock, until_s=math.nan)


def test_a_deadline_share_is_a_time_limit_with_its_margin_after_it() -> None:
    clock = FakeClock()
    deadline = Deadline.after(8.0, clock)
    share = deadline.share(4.0)
    assert isinstance(share, TimeLimit)
    assert share.until_s == 4.0
    assert share.end_s == pytest.approx(4.0 + TIME_LIMIT_MARGIN * 4.0)
    assert deadline.share(100.0).until_s == 8.0

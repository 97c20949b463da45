"""Stop criteria and deadlines: time limits on a clock the caller owns.

The planner reads no clock (an import-linter contract forbids ``time`` in
``planner``): :func:`time_limit_stop` and :class:`Deadline` take one, and
``gcs`` and ``bench`` pass ``time.monotonic``. A fake clock makes the
criteria testable and a plan reproducible.

- :func:`time_limit_stop`: one plan's :class:`TimeLimit`, polled by every
  phase of :func:`planner.solve.plan` (start, bounds, search, allocation,
  finishing), which also takes shares of it for its phases.
- :class:`Deadline`: a point in time for work made of several plans (the
  search for the smallest group count that fits,
  :func:`planner.solve.search_feasible_groups`), with per-plan shares of it.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from planner.types import PlanParams

__all__ = [
    "TIME_LIMIT_MARGIN",
    "Deadline",
    "StopCriterion",
    "TimeLimit",
    "time_limit_stop",
]

StopCriterion = Callable[[int], bool]
"""``stop(rounds) -> bool``: polled between a search's rounds (``fair``'s
rounds, AGA's generations, ACO's iterations) with the rounds done; True ends
the search with the best solution so far."""

TIME_LIMIT_MARGIN = 0.05
"""Share of the limit left for the work after the search's last poll."""


@dataclass(frozen=True, slots=True, kw_only=True)
class TimeLimit:
    """A stop criterion (``stop(rounds) -> bool``) true from ``until_s`` on ``clock``.

    :func:`planner.solve.plan` polls it like any criterion, and, because it
    knows the time left (:meth:`remaining_s`), gives its phases shares of it
    (:meth:`share`) and skips work that would not fit.
    """

    clock: Callable[[], float]
    until_s: float
    end_s: float = math.inf
    """The limit itself, after ``until_s`` (which keeps the margin): work
    that may run in the margin (the allocation after the search) is skipped
    only when this too is past (:meth:`overdue`)."""

    def __post_init__(self) -> None:
        if math.isnan(self.until_s) or math.isnan(self.end_s):
            raise ValueError("a time limit must be a time, got nan")

    def __call__(self, rounds: int = 0) -> bool:
        del rounds
        return self.clock() >= self.until_s

    def remaining_s(self) -> float:
        """Seconds left (negative once past)."""
        return self.until_s - self.clock()

    def overdue(self) -> bool:
        """True once the limit itself (``end_s``), margin included, is past."""
        return self.clock() >= self.end_s

    def share(self, fraction: float) -> TimeLimit:
        """A criterion true once ``fraction`` of the time left now is used, or at the end."""
        now = self.clock()
        left = max(self.until_s - now, 0.0)
        return TimeLimit(
            clock=self.clock,
            until_s=now + min(max(fraction, 0.0), 1.0) * left,
            end_s=self.end_s,
        )

    def minus(self, seconds: float) -> TimeLimit:
        """A criterion true ``seconds`` before this one (time kept for what follows)."""
        return TimeLimit(
            clock=self.clock,
            until_s=self.until_s - max(seconds, 0.0),
            end_s=self.end_s,
        )


def time_limit_stop(params: PlanParams, clock: Callable[[], float]) -> TimeLimit:
    """One plan's stop criterion: true 5 % before ``params.time_limit_s`` is up.

    Parameters
    ----------
    params
        ``params.time_limit_s`` is the limit, in seconds of ``clock``.
    clock
        Seconds from any origin, never going back (``time.monotonic``).

    The limit runs from this call, so build the criterion right before
    ``plan()``: the planner then fits the whole plan (start, bounds, search,
    allocation and finishing phase) into it (:func:`planner.solve.plan`),
    except what it cannot cut: one step already running when the limit comes
    (the work between two polls) and building the routes of the result.
    """
    # Stop 5 % early: after the last poll the plan still allocates the groups
    # and builds the routes: 10-25 ms at 120 targets (more on a loaded
    # machine: 2 % was not enough in a 2-worker sweep), 0.14 s at 1 000.
    now = clock()
    return TimeLimit(
        clock=clock,
        until_s=now + (1.0 - TIME_LIMIT_MARGIN) * params.time_limit_s,
        end_s=now + params.time_limit_s,
    )


@dataclass(frozen=True, slots=True, kw_only=True)
class Deadline:
    """The time ``at_s`` on ``clock`` (seconds, never going back) when work must end.

    Build it with :meth:`after`, right before the work starts.
    """

    clock: Callable[[], float]
    at_s: float

    def __post_init__(self) -> None:
        if math.isnan(self.at_s):
            raise ValueError("a deadline must be a time, got nan")

    @classmethod
    def after(cls, seconds: float, clock: Callable[[], float]) -> Deadline:
        """``seconds`` from now on ``clock`` (``inf``: never)."""
        if not seconds >= 0:
            raise ValueError(f"a deadline must be >= 0 s away, got {seconds!r}")
        return cls(clock=clock, at_s=clock() + seconds)

    def remaining_s(self) -> float:
        """Seconds left (negative once past)."""
        return self.at_s - self.clock()

    def expired(self) -> bool:
        """True once the deadline is reached."""
        return self.clock() >= self.at_s

    def share(self, seconds: float) -> TimeLimit:
        """A stop criterion: true after ``seconds`` from now or at the deadline;
        its limit itself (:attr:`TimeLimit.end_s`, after which Alg. 4 is
        skipped) is :data:`TIME_LIMIT_MARGIN` of ``seconds`` later."""
        span = max(seconds, 0.0)
        until = min(self.at_s, self.clock() + span)
        return TimeLimit(
            clock=self.clock, until_s=until, end_s=until + TIME_LIMIT_MARGIN * span
        )

"""Stop criteria and deadlines: time limits on a clock the caller owns.

The planner reads no clock (an import-linter contract forbids ``time`` in
``planner``): :func:`time_limit_stop` and :class:`Deadline` take one, and
``gcs`` and ``bench`` pass ``time.monotonic``. A fake clock makes the
criteria testable and a plan reproducible.

- :func:`time_limit_stop`: ``fair``'s search, within one plan.
- :class:`Deadline`: a point in time for work made of several plans (the
  search for the smallest group count that fits,
  :func:`planner.solve.search_feasible_groups`), with per-plan shares of it.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from planner.types import PlanParams

__all__ = ["TIME_LIMIT_MARGIN", "Deadline", "time_limit_stop"]

TIME_LIMIT_MARGIN = 0.05
"""Share of the limit left for the work after the search's last poll."""


def time_limit_stop(
    params: PlanParams, clock: Callable[[], float]
) -> Callable[[int], bool]:
    """A stop criterion for ``fair``: true 5 % before ``params.time_limit_s`` is up.

    Parameters
    ----------
    params
        ``params.time_limit_s`` is the limit, in seconds of ``clock``.
    clock
        Seconds from any origin, never going back (``time.monotonic``).

    The limit runs from this call, so build the criterion right before
    ``plan()``: the planner then fits the whole plan (start, search,
    allocation and finishing phase) into it (:func:`planner.solve.plan`).
    """
    # Stop 5 % early: after the last poll the plan still allocates the groups
    # and builds the routes: 10-25 ms at 120 targets (more on a loaded
    # machine: 2 % was not enough in a 2-worker sweep), 0.14 s at 1 000.
    deadline = clock() + (1.0 - TIME_LIMIT_MARGIN) * params.time_limit_s

    def stop(rounds: int) -> bool:
        del rounds
        return clock() >= deadline

    return stop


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

    def share(self, seconds: float) -> Callable[[int], bool]:
        """A ``fair`` stop criterion: true after ``seconds`` from now or at the deadline."""
        until = min(self.at_s, self.clock() + max(seconds, 0.0))
        clock = self.clock

        def stop(rounds: int) -> bool:
            del rounds
            return clock() >= until

        return stop

"""Stop criteria for ``fair``'s search: a time limit on a clock the caller owns.

The planner reads no clock (an import-linter contract forbids ``time`` in
``planner``): :func:`time_limit_stop` takes one, and ``gcs`` and ``bench``
pass ``time.monotonic``. A fake clock makes the criterion testable and a plan
reproducible.
"""

from __future__ import annotations

from collections.abc import Callable

from planner.types import PlanParams

__all__ = ["TIME_LIMIT_MARGIN", "time_limit_stop"]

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

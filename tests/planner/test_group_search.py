"""The search for the smallest group count that fits, on an injected fake clock."""

from __future__ import annotations

import dataclasses
from typing import Any

import pytest

import planner.solve as solve
from planner.scenario_gen import paper_scenario
from planner.solve import (
    MAX_GROUPS,
    GroupSearch,
    over_budget,
    plan,
    search_feasible_groups,
    smallest_feasible_groups,
)
from planner.stop import Deadline
from planner.types import EnergyModel, PlanParams, Scenario


class FakeClock:
    """Seconds that pass only when told to."""

    def __init__(self) -> None:
        self.now_s = 0.0

    def __call__(self) -> float:
        return self.now_s


@pytest.fixture
def slow_plans(monkeypatch: pytest.MonkeyPatch) -> tuple[FakeClock, list[int]]:
    """Every plan takes ``3 + groups / 10`` fake seconds; the counts planned."""
    clock, planned = FakeClock(), []
    real = solve.plan

    def timed(scenario: Scenario, params: PlanParams, **kw: Any) -> Any:
        planned.append(params.n_groups)
        clock.now_s += 3.0 + params.n_groups / 10
        return real(scenario, params, **kw)

    monkeypatch.setattr(solve, "plan", timed)
    return clock, planned


def _tight() -> tuple[Scenario, PlanParams]:
    return paper_scenario(40, seed=3), PlanParams(
        n_uavs=3, method="tdca", energy=EnergyModel(budget_j=200_000.0)
    )


def _linear(sc: Scenario, params: PlanParams, limit: int) -> int | None:
    for g in range(params.n_groups + 1, limit + 1):
        if not over_budget(plan(sc, dataclasses.replace(params, n_uavs=3 * g), seed=0)):
            return g
    return None


@pytest.mark.parametrize("budget_kj", [170.0, 200.0, 230.0])
def test_galloping_and_bisection_find_the_linear_search_count(
    budget_kj: float,
) -> None:
    sc = paper_scenario(40, seed=3)
    params = PlanParams(
        n_uavs=3, method="tdca", energy=EnergyModel(budget_j=budget_kj * 1e3)
    )
    found = search_feasible_groups(sc, params, seed=0)
    assert found.groups == _linear(sc, params, 40)
    assert found.proven
    assert not found.stopped
    g = found.groups
    assert g is not None
    assert (g, True) in found.tried
    assert g == 2 or (g - 1, False) in found.tried  # the count below was planned
    assert len(found.tried) <= 2 * (g - 1).bit_length() + 1  # O(log), not g - 1


def test_the_search_starts_no_plan_after_its_deadline(
    slow_plans: tuple[FakeClock, list[int]],
) -> None:
    clock, planned = slow_plans
    sc, params = _tight()
    found = search_feasible_groups(
        sc, params, seed=0, deadline=Deadline.after(5.0, clock)
    )
    # the first plan ends at 3.2 s; the next would need 3.2 s more: not started
    assert planned == [2]
    assert found.stopped
    assert clock.now_s <= 5.0 + 3.3
    assert found.tried == ((2, False),)
    assert found.groups is None


def test_out_of_time_during_bisection_keeps_the_best_count_found(
    slow_plans: tuple[FakeClock, list[int]],
) -> None:
    clock, planned = slow_plans
    sc, params = _tight()
    full = search_feasible_groups(sc, params, seed=0)
    assert full.groups is not None
    assert full.groups >= 4  # so galloping overshoots and bisection has work
    steps = len(full.tried)
    clock.now_s = 0.0
    planned.clear()
    # time for all but the last plan of the full search
    budget = sum(3.0 + g / 10 for g, _ in full.tried[:-1]) + 0.01
    found = search_feasible_groups(
        sc, params, seed=0, deadline=Deadline.after(budget, clock)
    )
    assert found.stopped
    assert len(found.tried) < steps
    assert found.groups is not None
    assert found.groups >= full.groups
    assert not found.proven or found.groups == full.groups


def test_an_expired_deadline_plans_nothing(
    slow_plans: tuple[FakeClock, list[int]],
) -> None:
    clock, planned = slow_plans
    sc, params = _tight()
    found = search_feasible_groups(
        sc, params, seed=0, deadline=Deadline.after(0.0, clock)
    )
    assert (planned, found.stopped, found.groups) == ([], True, None)


def test_no_count_fits_when_the_farthest_anchor_is_out_of_reach() -> None:
    sc = paper_scenario(40, seed=3)
    params = PlanParams(n_uavs=3, method="tdca", energy=EnergyModel(budget_j=160_000.0))
    found = search_feasible_groups(sc, params, seed=0)
    assert found.no_count_fits
    assert (found.groups, found.proven) == (None, False)
    assert smallest_feasible_groups(sc, params, seed=0) is None


def test_the_search_never_passes_the_mavlink_limit() -> None:
    """A battery just above the farthest-anchor bound: no count up to 85 fits."""
    sc = paper_scenario(200, seed=0)
    first = plan(sc, PlanParams(n_uavs=3, method="tdca"), seed=0)
    far = next(b for b in first.lower_bounds if b.name == "farthest-anchor")
    params = PlanParams(
        n_uavs=3,
        method="tdca",
        energy=EnergyModel(budget_j=far.energy_j * 1.0001),
    )
    found = search_feasible_groups(sc, params, seed=0)
    assert found.limit == MAX_GROUPS
    assert max(g for g, _ in found.tried) == MAX_GROUPS
    assert (found.groups, found.stopped, found.no_count_fits) == (None, False, False)
    assert len(found.tried) <= 8  # 2, 3, 5, 9, 17, 33, 65, 85


def test_fair_plans_get_a_share_of_the_time_left() -> None:
    """Each plan's stop criterion ends by the deadline (fair polls it)."""
    clock = FakeClock()
    deadline = Deadline.after(9.0, clock)
    stop = deadline.share(deadline.remaining_s() / 3.0)
    clock.now_s = 2.9
    assert not stop(0)
    clock.now_s = 3.0
    assert stop(0)
    late = deadline.share(100.0)
    clock.now_s = 8.99
    assert not late(0)
    clock.now_s = 9.0
    assert late(0)
    assert deadline.expired()


def test_deadline_checks_itself() -> None:
    with pytest.raises(ValueError, match=">= 0 s"):
        Deadline.after(-1.0, FakeClock())
    with pytest.raises(ValueError, match="nan"):
        Deadline(clock=FakeClock(), at_s=float("nan"))
    with pytest.raises(ValueError, match="prove"):
        GroupSearch(
            given_groups=1,
            groups=None,
            proven=True,
            no_count_fits=False,
            stopped=False,
            limit=4,
            tried=(),
        )


def test_a_known_plan_time_spares_a_first_plan_that_cannot_end_in_time(
    slow_plans: tuple[FakeClock, list[int]],
) -> None:
    clock, planned = slow_plans
    sc, params = _tight()
    found = search_feasible_groups(
        sc, params, seed=0, deadline=Deadline.after(3.0, clock), expected_plan_s=3.1
    )
    assert (planned, found.stopped, found.groups) == ([], True, None)
    found = search_feasible_groups(
        sc, params, seed=0, deadline=Deadline.after(3.5, clock), expected_plan_s=3.1
    )
    assert planned == [2]

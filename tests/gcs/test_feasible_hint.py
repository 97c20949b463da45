"""What `gcs plan` says when a plan exceeds the battery: the group-count search."""

from __future__ import annotations

import pytest

from gcs.planning import check_feasible
from planner.errors import InfeasiblePlanError
from planner.scenario_gen import paper_scenario
from planner.solve import plan
from planner.types import EnergyModel, Plan, PlanParams


def _infeasible(budget_j: float = 200_000.0) -> Plan:
    params = PlanParams(n_uavs=3, method="tdca", energy=EnergyModel(budget_j=budget_j))
    return plan(paper_scenario(40, seed=3), params, seed=0)


def test_a_finished_search_names_the_smallest_count() -> None:
    with pytest.raises(InfeasiblePlanError) as info:
        check_feasible(_infeasible(), clock=lambda: 0.0)
    assert info.value.groups_that_fit == 7
    assert "--uavs 21 (7 groups) fits, or pass --allow-infeasible" in str(info.value)


def test_a_search_out_of_time_says_so() -> None:
    ticks = iter(range(0, 10_000, 10))  # every reading is 10 s later

    with pytest.raises(InfeasiblePlanError) as info:
        check_feasible(_infeasible(), clock=lambda: float(next(ticks)))
    text = str(info.value)
    assert info.value.groups_that_fit is None
    assert "no group count that fits was found within --time-limit 1 s" in text
    assert "(0 plans, up to 1 group: none fits)" in text
    assert "try --uavs 6 or more, or a longer --time-limit" in text


def test_out_of_reach_targets_need_no_search() -> None:
    with pytest.raises(InfeasiblePlanError) as info:
        check_feasible(_infeasible(160_000.0), clock=lambda: 0.0)
    assert "no group count fits: the farthest targets are out of reach" in str(
        info.value
    )


def test_a_plan_slower_than_the_limit_skips_the_search() -> None:
    with pytest.raises(InfeasiblePlanError) as info:
        check_feasible(_infeasible(), clock=lambda: 0.0, plan_s=5.0)
    assert "(0 plans, up to 1 group: none fits)" in str(info.value)


def test_a_search_that_finds_no_count_says_what_it_planned() -> None:
    """Every count up to 85 groups planned, none fits, though the farthest
    anchor is within reach: the refusal says it planned within shares of the
    limit, and that a longer one may find a count, not that none exists."""
    budget_j = 184_000.0  # between the farthest-anchor bound and 85 groups' plan
    params = PlanParams(n_uavs=3, method="tdca", energy=EnergyModel(budget_j=budget_j))
    result = plan(paper_scenario(200, seed=3), params, seed=0)
    with pytest.raises(InfeasiblePlanError) as info:
        check_feasible(result, clock=lambda: 0.0)
    text = str(info.value)
    assert info.value.groups_that_fit is None
    assert "no plan of up to 85 groups (255 UAVs) fits" in text
    assert "each within a share of --time-limit 1 s" in text
    assert "a longer --time-limit may find one" in text

"""plan() under a TimeLimit on a fake clock (the planner reads no clock): the
start, the bounds and the allocation poll it, and a plan they cut is valid."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

import planner.bounds as bounds
import planner.solve as solve
import planner.tdca as tdca
from gcs.report import plan_table
from planner.aco import ACOParams, aco
from planner.aga import AGAParams, aga
from planner.planfile import dump_plan, load_plan
from planner.scenario_gen import paper_scenario
from planner.solve import plan
from planner.stop import TimeLimit, time_limit_stop
from planner.tours import quick_tour as real_quick
from planner.types import TIME_LIMITED_METHODS, PlanParams
from tests.planner.invariants import check_plan


class FakeClock:
    """Seconds that pass only when told to; counts its reads (the polls)."""

    def __init__(self) -> None:
        self.now_s = 0.0
        self.reads = 0

    def __call__(self) -> float:
        self.reads += 1
        return self.now_s


def _visits_each_target_once(p: Any) -> None:
    seen = sorted(i for t in p.tours for i in t.target_order)
    assert seen == list(range(len(p.scenario.targets)))


def test_slow_rounds_of_alg1_cut_the_start_to_the_sweep(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Every round of Alg. 1 takes 1 fake s: with a 1 s limit the start's
    share ends after the first, the sweep start takes over, and the search,
    which would not fit, is skipped."""
    clock = FakeClock()
    real_cut = tdca._cut

    def slow_cut(*args: Any, **kw: Any) -> Any:
        clock.now_s += 1.0
        return real_cut(*args, **kw)

    swept: list[int] = []
    real_sweep = solve._sweep_tours

    def sweep(*args: Any, **kw: Any) -> Any:
        swept.append(1)
        return real_sweep(*args, **kw)

    monkeypatch.setattr(tdca, "_cut", slow_cut)
    monkeypatch.setattr(solve, "_sweep_tours", sweep)
    sc = paper_scenario(60, seed=1)
    params = PlanParams(n_uavs=12, time_limit_s=1.0)
    p = plan(sc, params, seed=0, stop=time_limit_stop(params, clock))
    assert swept == [1]
    assert p.search is not None
    assert (p.search.rounds, p.search.stopped_by) == (0, "stop")
    assert p.search.start == "sweep"
    assert "; sweep start " in plan_table(p)
    assert load_plan(dump_plan(p)).search == p.search
    _visits_each_target_once(p)
    check_plan(p)


def test_slow_subtrees_get_the_numpy_christofides_after_the_share(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The start polls before each subtree's tour: after the share the rest
    get the numpy Christofides, not the quick tour."""
    clock = FakeClock()
    quick: list[int] = []

    def slow_quick(*args: Any, **kw: Any) -> Any:
        quick.append(1)
        clock.now_s += 10.0
        return real_quick(*args, **kw)

    monkeypatch.setattr(tdca, "quick_tour", slow_quick)
    monkeypatch.setattr(tdca, "EXACT_CHRISTOFIDES_LIMIT", 0)
    monkeypatch.setattr(solve, "_CHRISTOFIDES_LIMIT", 5)  # every subtree is large
    sc = paper_scenario(120, seed=2)
    params = PlanParams(n_uavs=12, time_limit_s=30.0)
    p = plan(sc, params, seed=0, stop=time_limit_stop(params, clock))
    assert 1 <= len(quick) < 4  # cut after the share (14.25 s of 28.5 s)
    _visits_each_target_once(p)
    check_plan(p)


def test_the_bounds_poll_the_time_left_and_say_what_they_skipped(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A limit already past (any method: tdca's plan itself is never cut):
    only the farthest-anchor bound, labelled; the tours are tdca's."""
    monkeypatch.setattr(bounds, "FREE_BOUND_S", 0.0)  # no bound is free
    clock = FakeClock()
    sc = paper_scenario(60, seed=1)
    params = PlanParams(n_uavs=12, method="tdca", time_limit_s=1.0)
    limit = time_limit_stop(params, clock)
    clock.now_s = 5.0
    cut = plan(sc, params, seed=0, stop=limit)
    full = plan(sc, params, seed=0)
    assert cut.tours == full.tours
    assert [b.name for b in cut.lower_bounds] == ["farthest-anchor"]
    assert "skipped to keep --time-limit" in cut.lower_bounds[0].why
    assert len(full.lower_bounds) > 1
    assert full.lower_bounds[0].energy_j == cut.lower_bounds[0].energy_j


def test_alg4_after_the_search_is_skipped_only_past_the_limit_itself() -> None:
    """Past until_s (the margin left) Alg. 4 still runs; past end_s it is
    skipped, and the plan is still complete and valid."""
    sc = paper_scenario(60, seed=1)
    params = PlanParams(n_uavs=12, iterations=3)
    clock = FakeClock()
    in_margin = plan(
        sc, params, seed=0, stop=TimeLimit(clock=clock, until_s=-1.0, end_s=1e9)
    )
    overdue = plan(
        sc, params, seed=0, stop=TimeLimit(clock=clock, until_s=-1.0, end_s=-1.0)
    )
    for p in (in_margin, overdue):
        assert p.search is not None
        assert p.search.stopped_by == "stop"
        _visits_each_target_once(p)
        check_plan(p)
    # without Alg. 4 the allocation can only be worse (or the start is kept)
    assert overdue.max_energy_j >= in_margin.max_energy_j - 1e-6


def test_a_search_cut_by_the_limit_leaves_the_finishing_phase_its_time(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The search's rounds stop early by the estimate of the exact allocation
    and the finishing phase (its first descent may go on); when the rounds ran
    to that point (the fake clock jumps there), they still run: the plan is
    the one without a limit."""
    sc = paper_scenario(60, seed=1)
    params = PlanParams(n_uavs=12, iterations=3)
    clock = FakeClock()
    limit = time_limit_stop(params, clock)
    search_until = limit.until_s - solve._reserve_s(60, 1.0, False, finishing=True)
    finish_until = limit.until_s - solve._reserve_s(60, 1.0, False)
    assert search_until < finish_until
    real_fair = solve.fair_routes

    def search_to_its_stop(*args: Any, **kw: Any) -> Any:
        found = real_fair(*args, **kw)
        if kw["stop"] is not None:  # the timed plan
            clock.now_s = (search_until + finish_until) / 2
            assert kw["stop"](found.rounds)  # the search's own stop has come
            assert not kw["stop"](0)  # a first descent would still go on
        return found

    monkeypatch.setattr(solve, "fair_routes", search_to_its_stop)
    timed = plan(sc, params, seed=0, stop=limit)
    plain = plan(sc, params, seed=0)
    assert timed.search is not None
    assert plain.search is not None
    assert timed.search.stopped_by == "iterations"
    assert timed.search.allocation_optimal == plain.search.allocation_optimal
    assert timed.tours == plain.tours
    assert timed.max_energy_j == plain.max_energy_j


def test_the_clock_is_read_in_the_start_phase() -> None:
    """A TimeLimit that is never reached: the plan equals the one without a
    stop for the same rounds, and its clock was polled before the search
    (Alg. 1 rounds and subtrees), not only by the search."""
    sc = paper_scenario(60, seed=1)
    params = PlanParams(n_uavs=12, iterations=0)
    clock = FakeClock()
    timed = plan(sc, params, seed=0, stop=TimeLimit(clock=clock, until_s=1e9))
    plain = plan(sc, params, seed=0)
    assert timed.tours == plain.tours
    assert timed.max_energy_j == plain.max_energy_j
    assert clock.reads > 4 + params.n_groups  # shares, rounds, subtrees, groups


def test_aga_and_aco_cut_by_their_criterion_equal_a_shorter_budget() -> None:
    """A stop after k generations (iterations) gives exactly the search of a
    k-generation (k-iteration) budget, and says it was stopped."""
    sc = paper_scenario(40, seed=3)
    placed = plan(sc, PlanParams(n_uavs=12, method="tdca"), seed=0)
    cities = placed.anchors_enu[:, :, :2].mean(axis=1)
    energy = PlanParams(n_uavs=12).energy
    cut = aga(cities, 4, energy, np.random.default_rng(7), stop=lambda g: g >= 5)
    short = aga(
        cities,
        4,
        energy,
        np.random.default_rng(7),
        AGAParams(max_generations=5),
    )
    assert (cut.generations, cut.stopped_by) == (5, "stop")
    assert short.stopped_by == "generations"
    assert np.array_equal(cut.route, short.route)
    assert cut.fitness_j == short.fitness_j
    colony = aco(cities, 4, energy, np.random.default_rng(7), stop=lambda i: i >= 5)
    brief = aco(cities, 4, energy, np.random.default_rng(7), ACOParams(n_iterations=5))
    assert (colony.iterations, colony.stopped) == (5, True)
    assert (brief.iterations, brief.stopped) == (5, False)
    assert colony.routes == brief.routes
    assert colony.fitness_j == brief.fitness_j


@pytest.mark.parametrize("method", ["aga", "aco-rand", "tdca-rand"])
def test_a_past_limit_cuts_exactly_the_time_limited_methods(method: str) -> None:
    """A limit already past: the GA breeds no generation (the colony runs its
    first iteration only), and the plan is still complete and valid; TDCA
    runs to its end."""
    clock = FakeClock()
    sc = paper_scenario(60, seed=1)
    params = PlanParams(n_uavs=12, method=method, time_limit_s=1.0)  # type: ignore[arg-type]
    limit = time_limit_stop(params, clock)
    clock.now_s = 5.0
    cut = plan(sc, params, seed=0, stop=limit)
    full = plan(sc, params, seed=0)
    _visits_each_target_once(cut)
    check_plan(cut)
    if method in TIME_LIMITED_METHODS:
        assert cut.tours != full.tours
        assert cut.max_energy_j > full.max_energy_j
    else:
        assert cut.tours == full.tours

"""Plan a fleet from a targets file: read, check, plan, refuse an infeasible
plan with the facts, render every output in memory.

The library behind ``gcs plan`` and ``gcs run``; typed arguments, no argparse.
The planner itself is :func:`planner.solve.plan` (TDCA, the two-step greedy,
the fair-energy search); its import waits until a plan is asked for, because
it loads networkx, which ``--help`` should not wait for.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from gcs.export import render_record
from gcs.inputs import read_input_bytes
from gcs.params import time_limit_stop
from planner.errors import InfeasiblePlanError
from planner.io import read_scenario
from planner.planfile import PlanRecord, dump_record

if TYPE_CHECKING:
    from planner.types import GeoPoint, Plan, PlanParams, Scenario

__all__ = ["check_feasible", "plan_outputs", "plan_scenario", "read_targets"]


def read_targets(path: Path, *, home: GeoPoint | None = None) -> Scenario:
    """The targets CSV at ``path`` (``home`` replaces its home row when given).

    Raises
    ------
    UsageError
        The file is missing or unreadable.
    InvalidScenarioError
        A bad row or value, naming the file, line and column.
    """
    return read_scenario(read_input_bytes(path), source=str(path), home=home)


def plan_scenario(
    scenario: Scenario, params: PlanParams, *, seed: int, source: str
) -> Plan:
    """Check every target is reachable, then plan within ``params.time_limit_s``
    on the wall clock (:func:`gcs.params.time_limit_stop`)."""
    from planner.solve import check_reachable, plan

    check_reachable(scenario, params, source=source)
    return plan(scenario, params, seed=seed, stop=time_limit_stop(params))


def check_feasible(result: Plan, *, allow: bool = False) -> None:
    """Refuse a plan some UAV cannot fly on its battery, unless ``allow``.

    Raises
    ------
    InfeasiblePlanError
        Naming the worst vehicles, what they need, and the smallest group count
        that fits (re-planned for each count under the same time limit).
    """
    from planner.solve import over_budget, smallest_feasible_groups

    over = over_budget(result)
    if not over or allow:
        return
    budget = result.params.energy.budget_j
    worst = sorted(over, key=lambda o: -o.energy_j)
    shown = ", ".join(
        f"sysid {o.sysid} needs {o.energy_j / 1000:.1f} kJ (+{o.excess_j / 1000:.1f} kJ)"
        for o in worst[:4]
    ) + (f" and {len(worst) - 4} more" if len(worst) > 4 else "")
    fits = smallest_feasible_groups(
        result.scenario,
        result.params,
        seed=result.seed,
        make_stop=lambda: time_limit_stop(result.params),
    )
    hint = (
        f"--uavs {3 * fits} ({fits} groups) fits"
        if fits is not None
        else "no group count fits: the farthest targets are out of reach"
    )
    raise InfeasiblePlanError(
        f"{len(over)} of {len(result.routes)} UAVs exceed the battery "
        f"({budget / 1000:.1f} kJ); the best plan needs "
        f"{result.max_energy_j / 1000:.1f} kJ ({100 * result.max_energy_j / budget:.0f} % "
        f"of the battery): {shown}; {hint}, or pass --allow-infeasible",
        over_budget=over,
        groups_that_fit=fits,
    )


def plan_outputs(record: PlanRecord) -> dict[str, bytes]:
    """``plan.json`` and every export of ``record``, in memory (nothing written)."""
    return {"plan.json": dump_record(record).encode(), **render_record(record)}

"""The per-vehicle plan table printed by ``gcs plan`` (and reused in report.md),
and each target's predicted localization accuracy."""

from __future__ import annotations

import statistics
from collections.abc import Mapping, Sequence

from planner.crlb import Crlb, hover_samples, plan_crlb
from planner.timing import Timing, plan_timing
from planner.types import RADIO_RANGE_M, Plan
from planner.world import preset_model

__all__ = ["accuracy_rows", "accuracy_summary", "plan_table"]

_START_NAMES = {"tdca": "TDCA", "sweep": "sweep"}
"""How the report names ``fair``'s start (:data:`planner.types.SEARCH_STARTS`)."""

ACCURACY_RADIO = "realistic"
"""The radio preset ``gcs plan`` predicts accuracy for (the exact one's is 0)."""


def plan_table(plan: Plan, *, timing: Timing | None = None) -> str:
    """Fixed-width table: one row per vehicle, then max/mean/min and the bound.

    ``min`` is the flight time from takeoff back over home at the cruise speed
    (:mod:`planner.timing`). With a ``--sync`` ``timing`` the ``+sync kJ``
    column shows the extra hover energy of the padded holds; ``kJ`` and
    ``% batt`` include it.
    """
    timing = plan_timing(plan) if timing is None else timing
    p = plan.params
    budget = p.energy.budget_j
    synced = timing.max_spread_s is not None
    extra = timing.extra_hover_j
    head = (
        f"{'sysid':>5} {'group':>5} {'targets':>7} {'km':>7} {'kJ':>7} {'% batt':>7} {'min':>6}"
        + (f" {'+sync kJ':>8}" if synced else "")
    )
    rows = [
        f"method {p.method}, {p.n_uavs} UAVs in {p.n_groups} groups, "
        f"{len(plan.scenario.targets)} targets, seed {plan.seed}",
        head,
        "-" * len(head),
    ]
    totals = []
    for r in plan.routes:
        energy = r.energy_j + extra.get(r.sysid, 0.0)
        totals.append(energy)
        rows.append(
            f"{r.sysid:>5} {r.group + 1:>5} {len(r.visits):>7} "
            f"{r.tour_length_m / 1000:>7.2f} {energy / 1000:>7.1f} "
            f"{100 * energy / budget:>7.1f} "
            f"{timing.vehicle(r.sysid).end_s / 60:>6.1f}"
            + (f" {extra.get(r.sysid, 0.0) / 1000:>8.1f}" if synced else "")
        )
    best = plan.best_lower_bound
    top = max(totals)
    gap = 100 * (top - best.energy_j) / best.energy_j if best.energy_j else 0.0
    worst = timing.worst_target
    rows += [
        "-" * len(head),
        f"energy kJ: max {top / 1000:.1f}  mean {sum(totals) / len(totals) / 1000:.1f}  "
        f"min {min(totals) / 1000:.1f}  (battery {budget / 1000:.1f})",
        f"lower bound {best.energy_j / 1000:.1f} kJ ({best.name}); gap {gap:.1f} %",
        "measurement spread δ_t: worst "
        + (
            f"{timing.worst_spread_s:.1f} s (target {plan.scenario.targets[worst].name})"
            if worst is not None
            else "0 s"
        ),
    ]
    if plan.search is not None:
        s = plan.search
        rows.append(
            f"search: {s.rounds} rounds, stopped by {s.stopped_by}; "
            f"{_START_NAMES[s.start]} start {s.start_max_energy_j / 1000:.1f} kJ; "
            "allocation "
            + ("optimal" if s.allocation_optimal else "best found (not proven optimal)")
        )
    return "\n".join(rows)


def predicted_bounds(
    plan: Plan, heights_m: Mapping[int, float] | None
) -> tuple[Crlb, ...]:
    """Each target's Cramér-Rao bound of the planned positions and hover time
    (``--radio realistic``), every hover in hearing range counted, as ``gcs
    locate`` uses them. ``heights_m``: each vehicle's hover height above home
    (:attr:`planner.planfile.PlanRecord.hover_heights_m`: its cruise layer
    over its launch point); None: every hover at the plan's altitude.

    About 25 s of CPU at 10 000 targets: compute it once and pass it to
    :func:`accuracy_summary`, :func:`accuracy_rows` and the report."""
    return plan_crlb(
        plan, preset_model(ACCURACY_RADIO), range_m=RADIO_RANGE_M, heights_m=heights_m
    )


def accuracy_summary(
    plan: Plan,
    *,
    heights_m: Mapping[int, float] | None,
    bounds: Sequence[Crlb] | None = None,
) -> str:
    """One line: the predicted 1-sigma error (:func:`predicted_bounds`, or
    ``bounds`` already computed for ``heights_m``), median and worst."""
    if bounds is None:
        bounds = predicted_bounds(plan, heights_m)
    names = [t.name for t in plan.scenario.targets]
    if not bounds:
        return "predicted 1-sigma: no targets"
    finite = [(b.error_m, n) for b, n in zip(bounds, names, strict=True)]
    worst = max(finite)
    samples = hover_samples(plan.params.hover_s)
    where = "" if heights_m is None else " at the cruise layers"
    return (
        f"predicted 1-sigma error (CRLB{where}, --radio {ACCURACY_RADIO}, {samples} "
        f"samples per hover): median {statistics.median(e for e, _ in finite):.1f} m, "
        f"worst {worst[0]:.1f} m ({worst[1]})"
    )


def accuracy_rows(
    plan: Plan,
    *,
    heights_m: Mapping[int, float] | None,
    bounds: Sequence[Crlb] | None = None,
) -> list[list[str]]:
    """Per target: name, predicted 1-sigma radius m, RMS bound m (report.md);
    ``heights_m`` and ``bounds`` as for :func:`accuracy_summary`."""
    if bounds is None:
        bounds = predicted_bounds(plan, heights_m)
    return [
        [t.name, f"{b.error_m:.1f}", f"{b.rms_m:.1f}"]
        for t, b in zip(plan.scenario.targets, bounds, strict=True)
    ]

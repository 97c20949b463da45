"""The per-vehicle plan table printed by ``gcs plan`` (and reused in report.md)."""

from __future__ import annotations

from planner.types import Plan

__all__ = ["flight_minutes", "plan_table"]


def flight_minutes(
    length_m: float, n_measurements: int, speed_m_s: float, hover_s: float
) -> float:
    """Cruise time of the closed tour plus the hovers, minutes (climb not counted)."""
    return (length_m / speed_m_s + n_measurements * hover_s) / 60.0


def plan_table(plan: Plan) -> str:
    """Fixed-width table: one row per vehicle, then max/mean/min and the bound."""
    p = plan.params
    budget = p.energy.budget_j
    head = f"{'sysid':>5} {'group':>5} {'targets':>7} {'km':>7} {'kJ':>7} {'% batt':>7} {'min':>6}"
    rows = [
        f"method {p.method}, {p.n_uavs} UAVs in {p.n_groups} groups, "
        f"{len(plan.scenario.targets)} targets, seed {plan.seed}",
        head,
        "-" * len(head),
    ]
    for r in plan.routes:
        rows.append(
            f"{r.sysid:>5} {r.group + 1:>5} {len(r.visits):>7} "
            f"{r.tour_length_m / 1000:>7.2f} {r.energy_j / 1000:>7.1f} "
            f"{100 * r.energy_j / budget:>7.1f} "
            f"{flight_minutes(r.tour_length_m, len(r.visits), p.speed_m_s, p.hover_s):>6.1f}"
        )
    best = plan.best_lower_bound
    gap = (
        100 * (plan.max_energy_j - best.energy_j) / best.energy_j
        if best.energy_j
        else 0.0
    )
    rows += [
        "-" * len(head),
        f"energy kJ: max {plan.max_energy_j / 1000:.1f}  mean {plan.mean_energy_j / 1000:.1f}  "
        f"min {plan.min_energy_j / 1000:.1f}  (battery {budget / 1000:.1f})",
        f"lower bound {best.energy_j / 1000:.1f} kJ ({best.name}); gap {gap:.1f} %",
    ]
    return "\n".join(rows)

"""The price of safety: max energy with and without deconfliction.

For each paper-style scenario (:func:`planner.scenario_gen.paper_scenario`,
5 km square, anchors given) the default ``fair`` plan is made once, then
:func:`planner.separation.deconflict` adds the safety measures (a launch grid
5 m apart, cruise layers from the measurement altitude to the 120 m ceiling
10 m apart, staggered takeoffs): one row per (targets, seed) with the max
energy without the measures (every vehicle from home at the measurement
altitude) and with them, both charging the climbs and the landing alike
(:func:`planner.separation.climb_j_per_m`: for the paper's model the hover
power over the vertical time, 41.2 J per vertical metre at 5 and 3 m/s, and
:func:`planner.separation.landing_extra_j`), the closest planned approach with
and without, the longest takeoff stagger and the time the deconfliction took.
"""

from __future__ import annotations

import csv
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

__all__ = ["SafetyRow", "run_safety", "safety_one", "write_csv"]


@dataclass(frozen=True, slots=True, kw_only=True)
class SafetyRow:
    """One scenario's price of safety (energies in kJ, distances in m)."""

    n_targets: int
    n_groups: int
    seed: int
    plan_max_kj: float
    baseline_max_kj: float
    safe_max_kj: float
    price_kj: float
    price_pct: float
    baseline_closest_m: float
    safe_closest_m: float
    conflicts: int
    max_takeoff_delay_s: float
    deconflict_s: float


def safety_one(
    n_targets: int, n_groups: int, seed: int, *, iterations: int = 100
) -> SafetyRow:
    """Plan one paper-style scenario and measure its price of safety."""
    from planner.scenario_gen import paper_scenario
    from planner.separation import SafetyParams, deconflict
    from planner.solve import plan
    from planner.timing import plan_timing
    from planner.types import PlanParams

    sc = paper_scenario(n_targets, seed=seed)
    p = plan(sc, PlanParams(n_uavs=3 * n_groups, iterations=iterations), seed=seed)
    started = time.perf_counter()
    sf = deconflict(p, plan_timing(p), SafetyParams())
    took = time.perf_counter() - started
    base, safe = sf.baseline_max_energy_j, sf.max_energy_j
    return SafetyRow(
        n_targets=n_targets,
        n_groups=n_groups,
        seed=seed,
        plan_max_kj=p.max_energy_j / 1000,
        baseline_max_kj=base / 1000,
        safe_max_kj=safe / 1000,
        price_kj=(safe - base) / 1000,
        price_pct=100 * (safe - base) / base,
        baseline_closest_m=0.0
        if sf.baseline_closest is None
        else sf.baseline_closest.distance_m,
        safe_closest_m=0.0 if sf.closest is None else sf.closest.distance_m,
        conflicts=len(sf.conflicts),
        max_takeoff_delay_s=max(sf.takeoff_s.values()),
        deconflict_s=took,
    )


def run_safety(
    sizes: Sequence[int] = (60, 120),
    *,
    n_groups: int = 4,
    seeds: int = 10,
    log: Callable[[str], None] = lambda _text: None,
) -> list[SafetyRow]:
    """:func:`safety_one` for every size and seed ``0 .. seeds-1``."""
    rows = []
    for m in sizes:
        for s in range(seeds):
            row = safety_one(m, n_groups, s)
            log(
                f"{m} targets seed {s}: {row.baseline_max_kj:.2f} -> "
                f"{row.safe_max_kj:.2f} kJ, closest {row.safe_closest_m:.1f} m"
            )
            rows.append(row)
    return rows


def write_csv(rows: Sequence[SafetyRow], path: Path) -> Path:
    """``safety.csv``: one line per row, the dataclass's fields as header."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="", encoding="utf-8") as f:
        fields = list(SafetyRow.__dataclass_fields__)
        w = csv.DictWriter(f, fieldnames=fields, lineterminator="\n")
        w.writeheader()
        for r in rows:
            w.writerow(asdict(r))
    return path

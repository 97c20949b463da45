"""``plan.json``: the complete, versioned record of a plan (DESIGN.md).

``dump_plan`` is deterministic (same plan -> same text, byte for byte) and
``load_plan`` rebuilds the :class:`Plan` from the text alone, so every other
output (missions, exports, reports) can be derived from the file.

Schema (``"format": "uav-trilat-plan", "version": 1``), top-level keys:

- ``seed``, ``parameters`` (the PlanParams, energy in joules;
  ``vertical_j_per_m`` only when non-zero, 0.0 when absent),
- ``scenario``: ``home`` (lat/lon deg, alt m AMSL) and ``targets`` (name,
  beacon, position with alt above home, ``anchors_given`` or null),
- ``frame``: the ENU origin (= home),
- ``targets``: per target its ENU position and its three anchors (index,
  geodetic lat/lon, ENU), in scenario order,
- ``groups``: per group its sysids and target order (names and indices),
- ``vehicles``: per vehicle sysid, group, slot, tour length, energy, % of
  battery and the visits ``(target, anchor)`` with their waypoint (geodetic,
  alt relative to home, and ENU),
- ``summary``: max/mean/min energy, lower bounds, the best one, the gap, and
  feasibility against the battery,
- ``search``: for ``fair``, the rounds run, why it stopped, the TDCA start's
  max energy and whether every group's allocation is proven optimal,
- ``timing``: speeds, whether ``--sync`` padded the holds, δ_t per target and
  the worst; per visit ``eta_s`` (arrival, s after takeoff) and ``hold_s``,
- ``missions``: the firmware and the waypoint map ``(sysid, seq) -> (target,
  anchor)`` that attributes measurements.

``load_plan`` reads what the plan is made of (scenario, parameters, seed,
tours, visits, anchors, bounds, search); ``timing`` and ``missions`` are
derived and rebuilt from it.
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np

from planner.errors import InvalidScenarioError
from planner.geo import LocalFrame
from planner.mission import waypoint_map
from planner.timing import Timing, plan_timing
from planner.types import (
    EnergyModel,
    Firmware,
    GeoPoint,
    GroupTour,
    LowerBound,
    Plan,
    PlanParams,
    Scenario,
    SearchInfo,
    Target,
    VehicleRoute,
)

__all__ = ["FORMAT", "VERSION", "dump_plan", "load_plan", "plan_to_dict"]

FORMAT = "uav-trilat-plan"
VERSION = 1


def _r(value: float, digits: int | None = None) -> float:
    """A float for the file.

    Stored values keep full precision (Python's shortest round-trip repr), so
    ``load_plan(dump_plan(p))`` reproduces ``p`` exactly; only derived,
    display-only values (percentages) are rounded.
    """
    return float(value) if digits is None else round(float(value), digits)


def _geo(p: GeoPoint) -> dict[str, float]:
    return {"lat_deg": _r(p.lat_deg), "lon_deg": _r(p.lon_deg), "alt_m": _r(p.alt_m)}


def _params(p: PlanParams) -> dict[str, Any]:
    return {
        "n_uavs": p.n_uavs,
        "n_groups": p.n_groups,
        "method": p.method,
        "altitude_m": p.altitude_m,
        "e_mo_j_per_m": p.energy.move_j_per_m,
        "e_p_j": p.energy.measure_j,
        "e_eta_j": p.energy.budget_j,
        # Written only when used, so plans of the paper's model stay byte for
        # byte what they were; a file without it reads back as 0.0.
        **(
            {"vertical_j_per_m": p.energy.vertical_j_per_m}
            if p.energy.vertical_j_per_m
            else {}
        ),
        "anchor_radius_m": p.anchor_radius_m,
        "anchor_mode": p.anchor_mode,
        "speed_m_s": p.speed_m_s,
        "hover_s": p.hover_s,
        "iterations": p.iterations,
        "time_limit_s": p.time_limit_s,
    }


def plan_to_dict(
    plan: Plan, *, firmware: Firmware = "ardupilot", timing: Timing | None = None
) -> dict[str, Any]:
    """The JSON-ready structure of ``plan.json``.

    ``firmware`` decides the mission sequence numbers of the waypoint map;
    ``timing`` (default :func:`planner.timing.plan_timing`) the ETAs, holds and
    δ_t recorded with it (pass :func:`planner.timing.synchronise`'s for ``--sync``).
    """
    timing = plan_timing(plan) if timing is None else timing
    sc = plan.scenario
    frame = LocalFrame(sc.home)
    m = len(sc.targets)
    flat = plan.anchors_enu.reshape(-1, 3).copy()
    flat[:, 2] = 0.0
    anchor_geo = frame.to_geodetic(flat).reshape(m, 3, 3) if m else np.zeros((0, 3, 3))
    budget = plan.params.energy.budget_j
    targets = []
    for i, t in enumerate(sc.targets):
        targets.append(
            {
                "name": t.name,
                "beacon": t.beacon,
                "enu_m": [_r(v) for v in plan.targets_enu[i]],
                "anchors": [
                    {
                        "index": k,
                        "lat_deg": _r(anchor_geo[i, k, 0]),
                        "lon_deg": _r(anchor_geo[i, k, 1]),
                        "enu_m": [_r(v) for v in plan.anchors_enu[i, k]],
                    }
                    for k in range(3)
                ],
            }
        )
    vehicles = []
    for r in plan.routes:
        visits = []
        vt = timing.vehicle(r.sysid)
        for (t_idx, a_idx), wp, when in zip(
            r.visits, r.waypoints_enu, vt.visits, strict=True
        ):
            visits.append(
                {
                    "target": sc.targets[t_idx].name,
                    "target_index": t_idx,
                    "anchor": a_idx,
                    "lat_deg": _r(anchor_geo[t_idx, a_idx, 0]),
                    "lon_deg": _r(anchor_geo[t_idx, a_idx, 1]),
                    "alt_m": _r(plan.params.altitude_m),
                    "enu_m": [_r(v) for v in wp],
                    "eta_s": _r(when.arrive_s),
                    "hold_s": _r(when.hold_s),
                }
            )
        vehicles.append(
            {
                "sysid": r.sysid,
                "group": r.group,
                "slot": r.slot,
                "tour_length_m": _r(r.tour_length_m),
                "energy_j": _r(r.energy_j),
                "battery_pct": _r(100.0 * r.energy_j / budget, 3),
                "extra_hover_j": _r(vt.extra_hover_j),
                "end_s": _r(vt.end_s),
                "visits": visits,
            }
        )
    best = plan.best_lower_bound
    gap = (
        100.0 * (plan.max_energy_j - best.energy_j) / best.energy_j
        if best.energy_j > 0
        else 0.0
    )
    return {
        "format": FORMAT,
        "version": VERSION,
        "seed": plan.seed,
        "parameters": _params(plan.params),
        "scenario": {
            "home": _geo(sc.home),
            "targets": [
                {
                    "name": t.name,
                    "beacon": t.beacon,
                    "position": _geo(t.position),
                    "anchors_given": [_geo(a) for a in t.anchors]
                    if t.anchors
                    else None,
                }
                for t in sc.targets
            ],
        },
        "frame": {"kind": "ENU", "origin": _geo(sc.home)},
        "targets": targets,
        "groups": [
            {
                "group": g.group,
                "sysids": [3 * g.group + k + 1 for k in range(3)],
                "target_order": [sc.targets[i].name for i in g.target_order],
                "target_indices": list(g.target_order),
            }
            for g in plan.tours
        ],
        "vehicles": vehicles,
        "summary": {
            "max_energy_j": _r(plan.max_energy_j),
            "mean_energy_j": _r(plan.mean_energy_j),
            "min_energy_j": _r(plan.min_energy_j),
            "lower_bounds": [
                {"name": b.name, "energy_j": _r(b.energy_j), "why": b.why}
                for b in plan.lower_bounds
            ],
            "best_lower_bound_j": _r(best.energy_j),
            "gap_pct": _r(gap, 3),
            "feasible": plan.max_energy_j <= budget,
        },
        "search": None
        if plan.search is None
        else {
            "rounds": plan.search.rounds,
            "stopped_by": plan.search.stopped_by,
            "start_max_energy_j": _r(plan.search.start_max_energy_j),
            "allocation_optimal": plan.search.allocation_optimal,
        },
        "timing": {
            "speed_m_s": _r(timing.speed_m_s),
            "hover_s": _r(timing.hover_s),
            "climb_m_s": _r(timing.climb_m_s),
            "synchronised": timing.max_spread_s is not None,
            "max_spread_s": None
            if timing.max_spread_s is None
            else _r(timing.max_spread_s),
            "worst_spread_s": _r(timing.worst_spread_s),
            "worst_target": None
            if timing.worst_target is None
            else sc.targets[timing.worst_target].name,
            "spread_s": {
                t.name: _r(v) for t, v in zip(sc.targets, timing.spread_s, strict=True)
            },
        },
        "missions": {
            "firmware": firmware,
            "waypoint_map": [
                {
                    "sysid": sysid,
                    "seq": seq,
                    "target": sc.targets[t_idx].name,
                    "target_index": t_idx,
                    "anchor": a_idx,
                }
                for (sysid, seq), (t_idx, a_idx) in sorted(
                    waypoint_map(plan, firmware).items()
                )
            ],
        },
    }


def dump_plan(
    plan: Plan, *, firmware: Firmware = "ardupilot", timing: Timing | None = None
) -> str:
    """``plan.json`` text (2-space indent, LF, trailing newline); see :func:`plan_to_dict`."""
    doc = plan_to_dict(plan, firmware=firmware, timing=timing)
    return json.dumps(doc, indent=2, ensure_ascii=False, allow_nan=False) + "\n"


class _Reader:
    """Field access that names the JSON path in every error."""

    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, path: str, what: str) -> InvalidScenarioError:
        return InvalidScenarioError(
            f"{path}: {what}; regenerate the file with 'gcs plan'", source=self.source
        )

    def get(self, obj: Any, key: str, path: str, kind: type | tuple[type, ...]) -> Any:
        if not isinstance(obj, dict) or key not in obj:
            raise self.fail(f"{path}.{key}", "missing")
        value = obj[key]
        if not isinstance(value, kind) or (
            isinstance(value, bool) and kind is not bool
        ):
            want = kind.__name__ if isinstance(kind, type) else "a number"
            raise self.fail(
                f"{path}.{key}", f"expected {want}, got {type(value).__name__}"
            )
        return value

    def num(self, obj: Any, key: str, path: str) -> float:
        value = float(self.get(obj, key, path, (int, float)))
        if not math.isfinite(value):
            raise self.fail(f"{path}.{key}", "not a finite number")
        return value

    def geo(self, obj: Any, path: str) -> GeoPoint:
        return GeoPoint(
            lat_deg=self.num(obj, "lat_deg", path),
            lon_deg=self.num(obj, "lon_deg", path),
            alt_m=self.num(obj, "alt_m", path),
        )


def load_plan(text: str, *, source: str = "plan.json") -> Plan:
    """Rebuild a :class:`Plan` from ``plan.json`` text.

    Raises
    ------
    InvalidScenarioError
        Naming the file and the JSON path of the first bad field.
    """
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as err:
        raise InvalidScenarioError(
            f"not valid JSON ({err.msg}); regenerate it with 'gcs plan'",
            source=source,
            line=err.lineno,
            col=err.colno,
        ) from None
    rd = _Reader(source)
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise rd.fail("$.format", f"not a {FORMAT!r} file")
    if doc.get("version") != VERSION:
        raise rd.fail(
            "$.version", f"version {doc.get('version')!r}; this gcs reads {VERSION}"
        )
    try:
        pr = rd.get(doc, "parameters", "$", dict)
        params = PlanParams(
            n_uavs=int(rd.num(pr, "n_uavs", "$.parameters")),
            method=rd.get(pr, "method", "$.parameters", str),
            altitude_m=rd.num(pr, "altitude_m", "$.parameters"),
            energy=EnergyModel(
                move_j_per_m=rd.num(pr, "e_mo_j_per_m", "$.parameters"),
                measure_j=rd.num(pr, "e_p_j", "$.parameters"),
                budget_j=rd.num(pr, "e_eta_j", "$.parameters"),
                vertical_j_per_m=rd.num(pr, "vertical_j_per_m", "$.parameters")
                if "vertical_j_per_m" in pr
                else 0.0,
            ),
            anchor_radius_m=rd.num(pr, "anchor_radius_m", "$.parameters"),
            anchor_mode=rd.get(pr, "anchor_mode", "$.parameters", str),
            speed_m_s=rd.num(pr, "speed_m_s", "$.parameters"),
            hover_s=rd.num(pr, "hover_s", "$.parameters"),
            iterations=int(rd.num(pr, "iterations", "$.parameters")),
            time_limit_s=rd.num(pr, "time_limit_s", "$.parameters"),
        )
        sc_doc = rd.get(doc, "scenario", "$", dict)
        home = rd.geo(rd.get(sc_doc, "home", "$.scenario", dict), "$.scenario.home")
        targets = []
        for i, td in enumerate(rd.get(sc_doc, "targets", "$.scenario", list)):
            path = f"$.scenario.targets[{i}]"
            given = td.get("anchors_given") if isinstance(td, dict) else None
            targets.append(
                Target(
                    name=rd.get(td, "name", path, str),
                    beacon=int(rd.num(td, "beacon", path)),
                    position=rd.geo(
                        rd.get(td, "position", path, dict), f"{path}.position"
                    ),
                    anchors=tuple(
                        rd.geo(a, f"{path}.anchors_given[{k}]")
                        for k, a in enumerate(given)
                    )
                    if given
                    else (),
                )
            )
        scenario = Scenario(home=home, targets=tuple(targets))
        m = len(targets)
        tdoc = rd.get(doc, "targets", "$", list)
        if len(tdoc) != m:
            raise rd.fail("$.targets", f"{len(tdoc)} entries for {m} scenario targets")
        targets_enu = np.array(
            [rd.get(t, "enu_m", f"$.targets[{i}]", list) for i, t in enumerate(tdoc)],
            dtype=np.float64,
        ).reshape(m, 3)
        anchors_enu = np.array(
            [
                [
                    rd.get(a, "enu_m", f"$.targets[{i}].anchors[{k}]", list)
                    for k, a in enumerate(rd.get(t, "anchors", f"$.targets[{i}]", list))
                ]
                for i, t in enumerate(tdoc)
            ],
            dtype=np.float64,
        ).reshape(m, 3, 3)
        tours = tuple(
            GroupTour(
                group=int(rd.num(g, "group", f"$.groups[{j}]")),
                target_order=tuple(
                    int(v) for v in rd.get(g, "target_indices", f"$.groups[{j}]", list)
                ),
            )
            for j, g in enumerate(rd.get(doc, "groups", "$", list))
        )
        routes = []
        for j, v in enumerate(rd.get(doc, "vehicles", "$", list)):
            path = f"$.vehicles[{j}]"
            visits_doc = rd.get(v, "visits", path, list)
            visits = tuple(
                (
                    int(rd.num(x, "target_index", f"{path}.visits[{k}]")),
                    int(rd.num(x, "anchor", f"{path}.visits[{k}]")),
                )
                for k, x in enumerate(visits_doc)
            )
            for k, (t_idx, a_idx) in enumerate(visits):
                if not (0 <= t_idx < m and 0 <= a_idx < 3):
                    raise rd.fail(
                        f"{path}.visits[{k}]", "target or anchor index out of range"
                    )
            wp = np.array(
                [
                    rd.get(x, "enu_m", f"{path}.visits[{k}]", list)
                    for k, x in enumerate(visits_doc)
                ],
                dtype=np.float64,
            ).reshape(-1, 3)
            routes.append(
                VehicleRoute(
                    sysid=int(rd.num(v, "sysid", path)),
                    group=int(rd.num(v, "group", path)),
                    slot=int(rd.num(v, "slot", path)),
                    visits=visits,
                    waypoints_enu=wp,
                    tour_length_m=rd.num(v, "tour_length_m", path),
                    energy_j=rd.num(v, "energy_j", path),
                )
            )
        summary = rd.get(doc, "summary", "$", dict)
        bounds = tuple(
            LowerBound(
                name=rd.get(b, "name", f"$.summary.lower_bounds[{k}]", str),
                energy_j=rd.num(b, "energy_j", f"$.summary.lower_bounds[{k}]"),
                why=rd.get(b, "why", f"$.summary.lower_bounds[{k}]", str),
            )
            for k, b in enumerate(rd.get(summary, "lower_bounds", "$.summary", list))
        )
        sd = doc.get("search")
        search = (
            None
            if sd is None
            else SearchInfo(
                rounds=int(rd.num(sd, "rounds", "$.search")),
                stopped_by=rd.get(sd, "stopped_by", "$.search", str),
                start_max_energy_j=rd.num(sd, "start_max_energy_j", "$.search"),
                allocation_optimal=rd.get(sd, "allocation_optimal", "$.search", bool),
            )
        )
        return Plan(
            search=search,
            scenario=scenario,
            params=params,
            seed=int(rd.num(doc, "seed", "$")),
            targets_enu=targets_enu,
            anchors_enu=anchors_enu,
            tours=tours,
            routes=tuple(routes),
            lower_bounds=bounds,
        )
    except InvalidScenarioError as err:
        if err.source is None:
            raise InvalidScenarioError(err.message, source=source) from None
        raise
    except (ValueError, TypeError) as err:
        raise InvalidScenarioError(
            f"malformed plan ({err}); regenerate it with 'gcs plan'", source=source
        ) from None

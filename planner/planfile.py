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
- ``search``: for ``fair``, the rounds run, why it stopped, the start
  (``start``: ``tdca``, or ``sweep`` when TDCA did not fit the time limit or,
  from 300 targets, was the worse start; absent before the sweep existed)
  and its max energy, and whether every group's allocation is proven optimal,
- ``timing``: speeds, whether ``--sync`` padded the holds, δ_t per target and
  the worst; per visit ``eta_s`` (arrival, s after takeoff) and ``hold_s``,
- ``missions``: the firmware and the waypoint map ``(sysid, seq) -> (target,
  anchor)`` that attributes measurements,
- ``safety`` (absent in files written before separation was planned, which read back with
  no safety measures: every vehicle at home, one altitude): the minimum
  separation, the ceiling, the launch spacing, per vehicle its launch point
  (lat/lon, alt above home), cruise altitude above it and takeoff delay
  (also ``takeoff_s`` in each vehicle), the closest planned approach (pair,
  distance, time, ENU place and lat/lon), the pairs closer than the minimum,
  the climb constant, and max energy with and without the safety measures
  (:mod:`planner.separation`).

:class:`PlanRecord` is all of it in memory: the :class:`Plan` (with its
frame), the firmware, the :class:`~planner.timing.Timing` as recorded
(``--sync`` holds included), the missions and the measurement waypoints
``(sysid, seq) -> MeasurementWaypoint``. :meth:`PlanRecord.from_plan` builds
one from a fresh plan, :func:`read_plan_record` from the text; either way the
missions and waypoints are derived once, in :class:`PlanRecord`, and the
reader checks that the file's waypoint map and visit positions agree with
them. :func:`dump_record` writes it back byte for byte.
"""

from __future__ import annotations

import io
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np

from planner.errors import InvalidScenarioError
from planner.geo import LocalFrame
from planner.jsontext import decode_json
from planner.mission import (
    FIRMWARES,
    build_missions,
    check_firmware,
    first_visit_seq,
    measurement_waypoints,
)
from planner.separation import CEILING_HEADROOM_M, Approach, Safety, SafetyParams
from planner.timing import Timing, VehicleTiming, VisitTime, plan_timing
from planner.types import (
    SEARCH_STARTS,
    EnergyModel,
    Firmware,
    GeoPoint,
    GroupTour,
    LowerBound,
    MeasurementWaypoint,
    Mission,
    Plan,
    PlanParams,
    Scenario,
    SearchInfo,
    Target,
    VehicleRoute,
)

__all__ = [
    "FORMAT",
    "VERSION",
    "PlanRecord",
    "dump_plan",
    "dump_record",
    "load_plan",
    "plan_to_dict",
    "read_plan_record",
    "record_to_dict",
]

FORMAT = "uav-trilat-plan"
VERSION = 1


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class PlanRecord:
    """Everything ``plan.json`` holds: the plan, firmware, timing, and what follows.

    ``timing`` is kept as given (as recorded: ``--sync`` holds, ETAs and extra
    hover energy are never recomputed); its vehicles must follow
    ``plan.routes`` visit for visit. ``missions`` (one per vehicle, in route
    order, with ``timing``'s holds) and ``waypoints`` (``(sysid, seq) ->``
    :class:`~planner.types.MeasurementWaypoint`, read-only) are derived here,
    once. Compare records through :func:`dump_record`.

    ``safety`` (:class:`planner.separation.Safety`, None for a plan without
    safety measures, such as a plan.json from before them) gives each vehicle
    its launch point and cruise altitude (the missions take off there and fly
    there) and ``timing`` must then be ``safety.timing`` (staggered takeoffs,
    ETAs from the launch points). :attr:`launch_points`,
    :attr:`min_separation_m`, :attr:`ceiling_m`, :attr:`altitudes_m`,
    :attr:`takeoff_s` and :attr:`closest_approach` read it.

    Raises
    ------
    InvalidScenarioError
        Unknown firmware, duplicate sysids, or a timing that is not the plan's.
    """

    plan: Plan
    timing: Timing
    firmware: Firmware = "ardupilot"
    safety: Safety | None = None
    missions: tuple[Mission, ...] = field(init=False)
    waypoints: Mapping[tuple[int, int], MeasurementWaypoint] = field(init=False)

    def __post_init__(self) -> None:
        firmware = check_firmware(self.firmware)
        plan, timing = self.plan, self.timing
        sysids = [r.sysid for r in plan.routes]
        if len(set(sysids)) != len(sysids):
            raise InvalidScenarioError(f"duplicate vehicle sysids {sysids}")
        if [v.sysid for v in timing.vehicles] != sysids:
            raise InvalidScenarioError(
                f"timing is for sysids {[v.sysid for v in timing.vehicles]}, "
                f"the plan has {sysids}"
            )
        for r, v in zip(plan.routes, timing.vehicles, strict=True):
            if tuple((x.target, x.anchor) for x in v.visits) != r.visits:
                raise InvalidScenarioError(
                    f"timing of sysid {r.sysid} does not follow its route's visits"
                )
        if len(timing.spread_s) != len(plan.scenario.targets):
            raise InvalidScenarioError(
                f"timing has {len(timing.spread_s)} spreads for "
                f"{len(plan.scenario.targets)} targets"
            )
        safety = self.safety
        if safety is not None and safety.timing is not timing:
            raise InvalidScenarioError(
                "a record's timing must be its safety measures' (Safety.timing)"
            )
        object.__setattr__(
            self,
            "missions",
            build_missions(
                plan,
                firmware=firmware,
                holds_s=timing.holds_s,
                launch_points=None if safety is None else safety.launch_points,
                altitudes_m=None if safety is None else safety.altitudes_m,
            ),
        )
        object.__setattr__(
            self,
            "waypoints",
            MappingProxyType(
                measurement_waypoints(
                    plan,
                    firmware=firmware,
                    timing=timing,
                    altitudes_m=None if safety is None else safety.altitudes_m,
                )
            ),
        )

    def __reduce__(self) -> tuple[Any, ...]:
        # The derived fields (one a read-only mapping) are rebuilt, not pickled.
        return (_make_record, (self.plan, self.timing, self.firmware, self.safety))

    @property
    def launch_points(self) -> Mapping[int, GeoPoint]:
        """``sysid -> launch point`` (alt above home); home for a record
        without safety measures."""
        if self.safety is not None:
            return self.safety.launch_points
        h = self.plan.scenario.home
        at_home = GeoPoint(lat_deg=h.lat_deg, lon_deg=h.lon_deg, alt_m=0.0)
        return MappingProxyType(dict.fromkeys(self.sysids, at_home))

    @property
    def altitudes_m(self) -> Mapping[int, float]:
        """``sysid -> cruise and measurement altitude above its launch point``."""
        if self.safety is not None:
            return self.safety.altitudes_m
        return MappingProxyType(dict.fromkeys(self.sysids, self.plan.params.altitude_m))

    @property
    def hover_heights_m(self) -> Mapping[int, float]:
        """``sysid -> height above home of that vehicle's hovers``: its launch
        point plus its cruise layer, as the separation measures fly them."""
        return MappingProxyType(
            {s: self.launch_points[s].alt_m + self.altitudes_m[s] for s in self.sysids}
        )

    @property
    def takeoff_s(self) -> dict[int, float]:
        """``sysid -> planned takeoff (s after the first vehicle's start)``."""
        return {v.sysid: v.takeoff_s for v in self.timing.vehicles}

    @property
    def min_separation_m(self) -> float:
        """The planned minimum separation (m); 0.0 without safety measures."""
        return 0.0 if self.safety is None else self.safety.params.min_separation_m

    @property
    def ceiling_m(self) -> float:
        """The altitude ceiling above home (m); without safety measures the
        legal 120 m, or the flight altitude plus the headroom the layers keep
        (:data:`planner.separation.CEILING_HEADROOM_M`) if that is higher."""
        if self.safety is None:
            return max(120.0, self.plan.params.altitude_m + CEILING_HEADROOM_M)
        return self.safety.params.ceiling_m

    @property
    def closest_approach(self) -> Approach | None:
        """The closest planned approach of two vehicles (None without safety
        measures or with one vehicle)."""
        return None if self.safety is None else self.safety.closest

    @classmethod
    def from_plan(
        cls,
        plan: Plan,
        *,
        firmware: Firmware = "ardupilot",
        timing: Timing | None = None,
    ) -> PlanRecord:
        """The record of a plan in memory; ``timing`` defaults to
        :func:`planner.timing.plan_timing` (pass :func:`planner.timing.synchronise`'s
        for ``--sync``)."""
        return cls(
            plan=plan,
            firmware=firmware,
            timing=plan_timing(plan) if timing is None else timing,
        )

    @classmethod
    def from_safety(
        cls, plan: Plan, safety: Safety, *, firmware: Firmware = "ardupilot"
    ) -> PlanRecord:
        """The record of a plan flown with ``safety`` (its timing is ``safety.timing``)."""
        return cls(plan=plan, firmware=firmware, timing=safety.timing, safety=safety)

    @property
    def frame(self) -> LocalFrame:
        """The plan's ENU frame (origin = home)."""
        return self.plan.frame

    @property
    def sysids(self) -> tuple[int, ...]:
        """The vehicles' sysids, in route order."""
        return tuple(r.sysid for r in self.plan.routes)

    def mission(self, sysid: int) -> Mission:
        """The mission of vehicle ``sysid`` (KeyError if it has none)."""
        for m in self.missions:
            if m.sysid == sysid:
                return m
        raise KeyError(sysid)

    @property
    def planned_energy_j(self) -> dict[int, float]:
        """``sysid -> planned energy (J)``: the route's plus any ``--sync`` hover;
        with safety measures :attr:`Safety.energy_j` (own launch point, layer
        climb charged)."""
        if self.safety is not None:
            return dict(self.safety.energy_j)
        extra = self.timing.extra_hover_j
        return {r.sysid: r.energy_j + extra[r.sysid] for r in self.plan.routes}


def _make_record(
    plan: Plan, timing: Timing, firmware: Firmware, safety: Safety | None = None
) -> PlanRecord:
    return PlanRecord(plan=plan, timing=timing, firmware=firmware, safety=safety)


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
        "climb_m_s": p.climb_m_s,
        "descent_m_s": p.descent_m_s,
        "land_speed_m_s": p.land_speed_m_s,
        "land_alt_low_m": p.land_alt_low_m,
        "rtl_loiter_s": p.rtl_loiter_s,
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
    return record_to_dict(PlanRecord.from_plan(plan, firmware=firmware, timing=timing))


def record_to_dict(record: PlanRecord) -> dict[str, Any]:
    """The JSON-ready structure of ``plan.json`` for ``record``."""
    plan, timing, firmware = record.plan, record.timing, record.firmware
    sc = plan.scenario
    m = len(sc.targets)
    flat = plan.anchors_enu.reshape(-1, 3).copy()
    flat[:, 2] = 0.0
    anchor_geo = (
        plan.frame.to_geodetic(flat).reshape(m, 3, 3) if m else np.zeros((0, 3, 3))
    )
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
                    "alt_m": _r(record.altitudes_m[r.sysid]),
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
                **({"takeoff_s": _r(vt.takeoff_s)} if record.safety else {}),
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
            "start": plan.search.start,
        },
        "timing": {
            "speed_m_s": _r(timing.speed_m_s),
            "hover_s": _r(timing.hover_s),
            "climb_m_s": _r(timing.climb_m_s),
            "descent_m_s": _r(timing.descent_m_s),
            "land_speed_m_s": _r(timing.land_speed_m_s),
            "land_alt_low_m": _r(timing.land_alt_low_m),
            "rtl_loiter_s": _r(timing.rtl_loiter_s),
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
                    "sysid": w.sysid,
                    "seq": w.seq,
                    "target": w.target,
                    "target_index": w.target_index,
                    "anchor": w.anchor,
                }
                for _, w in sorted(record.waypoints.items())
            ],
        },
        **(
            {}
            if record.safety is None
            else {"safety": _safety_doc(record, record.safety)}
        ),
    }


def _approach_doc(record: PlanRecord, a: Approach | None) -> dict[str, Any] | None:
    if a is None:
        return None
    lat, lon, _h = record.frame.to_geodetic(
        np.array([[a.place_enu[0], a.place_enu[1], 0.0]])
    )[0]
    return {
        "sysids": [a.sysid_a, a.sysid_b],
        "distance_m": _r(a.distance_m),
        "time_s": _r(a.time_s),
        "enu_m": [_r(v) for v in a.place_enu],
        "lat_deg": _r(lat),
        "lon_deg": _r(lon),
    }


def _safety_doc(record: PlanRecord, sf: Safety) -> dict[str, Any]:
    p = sf.params
    return {
        "min_separation_m": _r(p.min_separation_m),
        "ceiling_m": _r(p.ceiling_m),
        "launch_spacing_m": _r(p.launch_spacing_m),
        "max_delay_s": None if p.max_delay_s is None else _r(p.max_delay_s),
        "delay_step_s": _r(p.delay_step_s),
        "takeoff_tolerance_s": _r(p.takeoff_tolerance_s),
        "climb_j_per_m": _r(sf.climb_j_per_m),
        "vehicles": [
            {
                "sysid": s,
                "launch": _geo(sf.launch_points[s]),
                "launch_enu_m": [_r(v) for v in sf.launch_enu[s]],
                "altitude_m": _r(sf.altitudes_m[s]),
                "takeoff_s": _r(record.timing.vehicle(s).takeoff_s),
                "energy_j": _r(sf.energy_j[s]),
                "baseline_energy_j": _r(sf.baseline_energy_j[s]),
            }
            for s in record.sysids
        ],
        "closest_approach": _approach_doc(record, sf.closest),
        "baseline_closest_approach": _approach_doc(record, sf.baseline_closest),
        "conflicts": [_approach_doc(record, c) for c in sf.conflicts],
        "max_energy_j": _r(sf.max_energy_j),
        "baseline_max_energy_j": _r(sf.baseline_max_energy_j),
    }


def dump_plan(
    plan: Plan, *, firmware: Firmware = "ardupilot", timing: Timing | None = None
) -> str:
    """``plan.json`` text (2-space indent, LF, trailing newline); see :func:`plan_to_dict`."""
    return dump_record(PlanRecord.from_plan(plan, firmware=firmware, timing=timing))


def dump_record(record: PlanRecord) -> str:
    """``plan.json`` text of ``record``; :func:`read_plan_record` reads it back."""
    doc = record_to_dict(record)
    # json.dump hands the encoder's pieces to the buffer one by one; json.dumps
    # would first list them all (with an indent there is no C encoder), some
    # millions of small strings for a plan of 10 000 targets.
    out = io.StringIO()
    json.dump(doc, out, indent=2, ensure_ascii=False, allow_nan=False)
    out.write("\n")
    return out.getvalue()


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

    def nonneg(self, obj: Any, key: str, path: str) -> float:
        value = self.num(obj, key, path)
        if value < 0:
            raise self.fail(f"{path}.{key}", f"{value!r} is negative")
        return value

    def integer(self, obj: Any, key: str, path: str) -> int:
        value: int = self.get(obj, key, path, int)
        return value

    def geo(self, obj: Any, path: str) -> GeoPoint:
        return GeoPoint(
            lat_deg=self.num(obj, "lat_deg", path),
            lon_deg=self.num(obj, "lon_deg", path),
            alt_m=self.num(obj, "alt_m", path),
        )


def _read_params(rd: _Reader, doc: Any) -> PlanParams:
    pr = rd.get(doc, "parameters", "$", dict)
    path = "$.parameters"
    return PlanParams(
        n_uavs=rd.integer(pr, "n_uavs", path),
        method=rd.get(pr, "method", path, str),
        altitude_m=rd.num(pr, "altitude_m", path),
        energy=EnergyModel(
            move_j_per_m=rd.num(pr, "e_mo_j_per_m", path),
            measure_j=rd.num(pr, "e_p_j", path),
            budget_j=rd.num(pr, "e_eta_j", path),
            vertical_j_per_m=rd.num(pr, "vertical_j_per_m", path)
            if "vertical_j_per_m" in pr
            else 0.0,
        ),
        anchor_radius_m=rd.num(pr, "anchor_radius_m", path),
        anchor_mode=rd.get(pr, "anchor_mode", path, str),
        speed_m_s=rd.num(pr, "speed_m_s", path),
        # A plan written before the vertical speeds were parameters timed its
        # climbs and descents at the cruise speed.
        climb_m_s=rd.num(pr, "climb_m_s", path)
        if "climb_m_s" in pr
        else rd.num(pr, "speed_m_s", path),
        descent_m_s=rd.num(pr, "descent_m_s", path)
        if "descent_m_s" in pr
        else rd.num(pr, "speed_m_s", path),
        # ... and landed at that speed without a loiter.
        land_speed_m_s=rd.num(pr, "land_speed_m_s", path)
        if "land_speed_m_s" in pr
        else rd.num(pr, "speed_m_s", path),
        land_alt_low_m=rd.nonneg(pr, "land_alt_low_m", path)
        if "land_alt_low_m" in pr
        else 0.0,
        rtl_loiter_s=rd.nonneg(pr, "rtl_loiter_s", path)
        if "rtl_loiter_s" in pr
        else 0.0,
        hover_s=rd.num(pr, "hover_s", path),
        # null: the default budget of the time limit (PlanParams.round_budget)
        iterations=None
        if isinstance(pr, dict) and "iterations" in pr and pr["iterations"] is None
        else rd.integer(pr, "iterations", path),
        time_limit_s=rd.num(pr, "time_limit_s", path),
    )


def _read_scenario(rd: _Reader, doc: Any) -> Scenario:
    sc_doc = rd.get(doc, "scenario", "$", dict)
    home = rd.geo(rd.get(sc_doc, "home", "$.scenario", dict), "$.scenario.home")
    targets = []
    for i, td in enumerate(rd.get(sc_doc, "targets", "$.scenario", list)):
        path = f"$.scenario.targets[{i}]"
        given = td.get("anchors_given") if isinstance(td, dict) else None
        if given is not None and not isinstance(given, list):
            raise rd.fail(f"{path}.anchors_given", "expected a list or null")
        targets.append(
            Target(
                name=rd.get(td, "name", path, str),
                beacon=rd.integer(td, "beacon", path),
                position=rd.geo(rd.get(td, "position", path, dict), f"{path}.position"),
                anchors=tuple(
                    rd.geo(a, f"{path}.anchors_given[{k}]") for k, a in enumerate(given)
                )
                if given
                else (),
            )
        )
    return Scenario(home=home, targets=tuple(targets))


def _read_routes(rd: _Reader, doc: Any, m: int) -> tuple[VehicleRoute, ...]:
    routes = []
    seen: set[int] = set()
    for j, v in enumerate(rd.get(doc, "vehicles", "$", list)):
        path = f"$.vehicles[{j}]"
        visits_doc = rd.get(v, "visits", path, list)
        visits = tuple(
            (
                rd.integer(x, "target_index", f"{path}.visits[{k}]"),
                rd.integer(x, "anchor", f"{path}.visits[{k}]"),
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
        sysid = rd.integer(v, "sysid", path)
        if sysid in seen:
            raise rd.fail(f"{path}.sysid", f"sysid {sysid} appears twice")
        seen.add(sysid)
        routes.append(
            VehicleRoute(
                sysid=sysid,
                group=rd.integer(v, "group", path),
                slot=rd.integer(v, "slot", path),
                visits=visits,
                waypoints_enu=wp,
                tour_length_m=rd.num(v, "tour_length_m", path),
                energy_j=rd.num(v, "energy_j", path),
            )
        )
    return tuple(routes)


def _read_plan(rd: _Reader, doc: Any) -> Plan:
    params = _read_params(rd, doc)
    scenario = _read_scenario(rd, doc)
    m = len(scenario.targets)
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
            group=rd.integer(g, "group", f"$.groups[{j}]"),
            target_order=tuple(
                int(v) for v in rd.get(g, "target_indices", f"$.groups[{j}]", list)
            ),
        )
        for j, g in enumerate(rd.get(doc, "groups", "$", list))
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
            rounds=rd.integer(sd, "rounds", "$.search"),
            stopped_by=rd.get(sd, "stopped_by", "$.search", str),
            start_max_energy_j=rd.num(sd, "start_max_energy_j", "$.search"),
            allocation_optimal=rd.get(sd, "allocation_optimal", "$.search", bool),
            start=_search_start(rd, sd),
        )
    )
    return Plan(
        search=search,
        scenario=scenario,
        params=params,
        seed=rd.integer(doc, "seed", "$"),
        targets_enu=targets_enu,
        anchors_enu=anchors_enu,
        tours=tours,
        routes=_read_routes(rd, doc, m),
        lower_bounds=bounds,
    )


def _landing(rd: _Reader, td: Any) -> dict[str, float]:
    """``$.timing``'s landing model; a plan written before it had one landed at
    the descent speed without a loiter (the Timing defaults)."""
    out = {}
    if "land_speed_m_s" in td:
        out["land_speed_m_s"] = _positive(rd, td, "land_speed_m_s", "$.timing")
    for key in ("land_alt_low_m", "rtl_loiter_s"):
        if key in td:
            out[key] = rd.nonneg(td, key, "$.timing")
    return out


def _positive(rd: _Reader, obj: Any, key: str, path: str) -> float:
    value = rd.num(obj, key, path)
    if value <= 0:
        raise rd.fail(f"{path}.{key}", f"{value!r} is not > 0")
    return value


def _read_timing(rd: _Reader, doc: Any, plan: Plan) -> Timing:
    """``$.timing`` and the vehicles' ``eta_s``/``hold_s``/``extra_hover_j``/``end_s``,
    as recorded (``padding_s`` is what :func:`planner.timing.synchronise` computes
    from the holds)."""
    td = rd.get(doc, "timing", "$", dict)
    hover = rd.nonneg(td, "hover_s", "$.timing")
    synced = rd.get(td, "synchronised", "$.timing", bool)
    goal = rd.nonneg(td, "max_spread_s", "$.timing") if synced else None
    if not synced and td.get("max_spread_s", None) is not None:
        raise rd.fail("$.timing.max_spread_s", "set, but synchronised is false")
    spreads = rd.get(td, "spread_s", "$.timing", dict)
    names = [t.name for t in plan.scenario.targets]
    if sorted(spreads) != sorted(names):
        raise rd.fail("$.timing.spread_s", "not one entry per scenario target")
    vehicles = []
    # The vehicles' shape was checked by _read_routes.
    for j, v in enumerate(doc["vehicles"]):
        path = f"$.vehicles[{j}]"
        visits = []
        for k, x in enumerate(v["visits"]):
            at = f"{path}.visits[{k}]"
            visits.append(
                VisitTime(
                    target=x["target_index"],
                    anchor=x["anchor"],
                    arrive_s=rd.nonneg(x, "eta_s", at),
                    hold_s=rd.nonneg(x, "hold_s", at),
                )
            )
        holds = sum(x.hold_s for x in visits)
        vehicles.append(
            VehicleTiming(
                sysid=v["sysid"],
                group=v["group"],
                visits=tuple(visits),
                end_s=rd.nonneg(v, "end_s", path),
                padding_s=max(holds - hover * len(visits), 0.0) if synced else 0.0,
                extra_hover_j=rd.nonneg(v, "extra_hover_j", path),
                takeoff_s=rd.nonneg(v, "takeoff_s", path) if "takeoff_s" in v else 0.0,
            )
        )
    return Timing(
        speed_m_s=_positive(rd, td, "speed_m_s", "$.timing"),
        hover_s=hover,
        climb_m_s=_positive(rd, td, "climb_m_s", "$.timing"),
        descent_m_s=_positive(rd, td, "descent_m_s", "$.timing")
        if "descent_m_s" in td
        else _positive(rd, td, "climb_m_s", "$.timing"),
        **_landing(rd, td),
        vehicles=tuple(vehicles),
        spread_s=tuple(rd.nonneg(spreads, n, "$.timing.spread_s") for n in names),
        max_spread_s=goal,
    )


def _read_firmware(rd: _Reader, doc: Any) -> Firmware:
    md = rd.get(doc, "missions", "$", dict)
    name = rd.get(md, "firmware", "$.missions", str)
    for fw in FIRMWARES:
        if name == fw:
            return fw
    raise rd.fail("$.missions.firmware", f"{name!r}; expected one of {FIRMWARES}")


_DEG_TOL = 1e-9
"""Degrees (about 0.1 mm) within which a recorded position must match its ENU."""
_M_TOL = 1e-6


def _check_recorded(rd: _Reader, doc: Any, record: PlanRecord) -> None:
    """The file's waypoint map and visit positions agree with what they derive from."""
    first = first_visit_seq(record.firmware)
    names = [t.name for t in record.plan.scenario.targets]
    for j, v in enumerate(doc["vehicles"]):
        for k, x in enumerate(v["visits"]):
            at = f"$.vehicles[{j}].visits[{k}]"
            w = record.waypoints[(v["sysid"], first + k)]
            name = rd.get(x, "target", at, str)
            if name != names[w.target_index]:
                raise rd.fail(
                    f"{at}.target",
                    f"{name!r}, but target_index {w.target_index} is "
                    f"{names[w.target_index]!r}",
                )
            for field_name, want, tol in (
                ("lat_deg", w.lat_deg, _DEG_TOL),
                ("lon_deg", w.lon_deg, _DEG_TOL),
                ("alt_m", w.alt_m, _M_TOL),
            ):
                if abs(rd.num(x, field_name, at) - want) > tol:
                    raise rd.fail(
                        f"{at}.{field_name}", f"does not match its enu_m ({want!r})"
                    )
    entries = rd.get(doc["missions"], "waypoint_map", "$.missions", list)
    for k, e in enumerate(entries):
        at = f"$.missions.waypoint_map[{k}]"
        key = (rd.integer(e, "sysid", at), rd.integer(e, "seq", at))
        got = (
            rd.get(e, "target", at, str),
            rd.integer(e, "target_index", at),
            rd.integer(e, "anchor", at),
        )
        found = record.waypoints.get(key)
        if found is None or got != (found.target, found.target_index, found.anchor):
            raise rd.fail(
                at,
                f"(sysid {key[0]}, seq {key[1]}) -> {got[0]} anchor {got[2]} is not "
                f"a measurement waypoint of the vehicles' visits ({record.firmware})",
            )
    keys = {(e["sysid"], e["seq"]) for e in entries}
    if len(entries) != len(record.waypoints) or len(keys) != len(entries):
        raise rd.fail(
            "$.missions.waypoint_map",
            f"{len(entries)} entries for {len(record.waypoints)} measurement waypoints",
        )


def _read_approach(rd: _Reader, obj: Any, path: str) -> Approach | None:
    if obj is None:
        return None
    pair = rd.get(obj, "sysids", path, list)
    enu = rd.get(obj, "enu_m", path, list)
    if len(pair) != 2 or len(enu) != 3:
        raise rd.fail(path, "expected two sysids and a 3-element enu_m")
    return Approach(
        sysid_a=int(pair[0]),
        sysid_b=int(pair[1]),
        distance_m=rd.nonneg(obj, "distance_m", path),
        time_s=rd.num(obj, "time_s", path),
        place_enu=(float(enu[0]), float(enu[1]), float(enu[2])),
    )


def _read_safety(rd: _Reader, doc: Any, plan: Plan, timing: Timing) -> Safety | None:
    """``$.safety`` as recorded (None when the file has none: an older plan)."""
    if "safety" not in doc:
        return None
    sd = rd.get(doc, "safety", "$", dict)
    path = "$.safety"
    max_delay = sd.get("max_delay_s")
    params = SafetyParams(
        min_separation_m=rd.num(sd, "min_separation_m", path),
        ceiling_m=rd.num(sd, "ceiling_m", path),
        launch_spacing_m=rd.num(sd, "launch_spacing_m", path),
        max_delay_s=None if max_delay is None else rd.nonneg(sd, "max_delay_s", path),
        delay_step_s=rd.num(sd, "delay_step_s", path),
        # A plan written before the tolerance was staggered without one.
        takeoff_tolerance_s=rd.nonneg(sd, "takeoff_tolerance_s", path)
        if "takeoff_tolerance_s" in sd
        else 0.0,
    )
    points, enu, alts, energy, baseline = {}, {}, {}, {}, {}
    for j, v in enumerate(rd.get(sd, "vehicles", path, list)):
        at = f"{path}.vehicles[{j}]"
        s = rd.integer(v, "sysid", at)
        points[s] = rd.geo(rd.get(v, "launch", at, dict), f"{at}.launch")
        e = rd.get(v, "launch_enu_m", at, list)
        if len(e) != 3:
            raise rd.fail(f"{at}.launch_enu_m", "expected 3 numbers")
        enu[s] = (float(e[0]), float(e[1]), float(e[2]))
        alts[s] = rd.num(v, "altitude_m", at)
        energy[s] = rd.num(v, "energy_j", at)
        baseline[s] = rd.num(v, "baseline_energy_j", at)
    sysids = [r.sysid for r in plan.routes]
    if sorted(points) != sorted(sysids):
        raise rd.fail(f"{path}.vehicles", f"not one entry per vehicle {sysids}")
    return Safety(
        params=params,
        launch_points=MappingProxyType(points),
        launch_enu=MappingProxyType(enu),
        altitudes_m=MappingProxyType(alts),
        timing=timing,
        closest=_read_approach(
            rd, sd.get("closest_approach"), f"{path}.closest_approach"
        ),
        conflicts=tuple(
            a
            for k, c in enumerate(rd.get(sd, "conflicts", path, list))
            if (a := _read_approach(rd, c, f"{path}.conflicts[{k}]")) is not None
        ),
        climb_j_per_m=rd.nonneg(sd, "climb_j_per_m", path),
        energy_j=MappingProxyType(energy),
        baseline_energy_j=MappingProxyType(baseline),
        baseline_closest=_read_approach(
            rd, sd.get("baseline_closest_approach"), f"{path}.baseline_closest_approach"
        ),
    )


def read_plan_record(text: str, *, source: str = "plan.json") -> PlanRecord:
    """Read ``plan.json`` text into a :class:`PlanRecord`, checking every field read.

    The plan, the firmware and the timing are read as recorded; the missions
    and measurement waypoints are derived from them, and the file's waypoint
    map and visit positions must agree with those.

    Raises
    ------
    InvalidScenarioError
        Naming ``source`` and the JSON path of the first bad field (line and
        column when the text is not JSON).
    """
    try:
        doc = decode_json(text)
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
        plan = _read_plan(rd, doc)
        timing = _read_timing(rd, doc, plan)
        record = PlanRecord(
            plan=plan,
            firmware=_read_firmware(rd, doc),
            timing=timing,
            safety=_read_safety(rd, doc, plan, timing),
        )
        _check_recorded(rd, doc, record)
        return record
    except InvalidScenarioError as err:
        if err.source is None:
            raise InvalidScenarioError(err.message, source=source) from None
        raise
    except (ValueError, TypeError) as err:
        raise InvalidScenarioError(
            f"malformed plan ({err}); regenerate it with 'gcs plan'", source=source
        ) from None


def load_plan(text: str, *, source: str = "plan.json") -> Plan:
    """Rebuild the :class:`Plan` of ``plan.json`` text (:func:`read_plan_record`'s)."""
    return read_plan_record(text, source=source).plan


def _search_start(rd: _Reader, sd: Any) -> str:
    """``$.search.start``; absent in files written before the sweep start
    existed, whose searches all started from TDCA."""
    if isinstance(sd, dict) and "start" not in sd:
        return "tdca"
    start = str(rd.get(sd, "start", "$.search", str))
    if start not in SEARCH_STARTS:
        raise rd.fail("$.search.start", f"{start!r} is not one of {SEARCH_STARTS}")
    return start

"""The files other tools read, rendered in memory from a plan's record.

:func:`render_record` returns ``{file name: contents}`` for
``vehicle-<sysid>.plan`` (QGroundControl), ``vehicle-<sysid>.waypoints`` (QGC
WPL 110, for Mission Planner / MAVProxy), ``routes.geojson`` (RFC 7946),
``map.png`` and ``report.md``, from a :class:`~planner.planfile.PlanRecord`: its
missions, firmware and timing (computed once, when the record was made or
read; :func:`render_outputs` is the same from a :class:`~planner.types.Plan`).
Nothing touches the disk here; the caller writes everything with :func:`write_outputs` (temp file + rename per file,
after every file has rendered, so a failure leaves nothing half-written).

Formats and the rules followed: ``docs/formats.md``.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

from gcs.atomic import atomic_write_files
from gcs.errors import UsageError
from gcs.fence import Fence, fleet_fences
from gcs.map_png import plan_scene, render_png, route_colour
from gcs.report import accuracy_rows, accuracy_summary, plan_table, predicted_bounds
from gcs.timeline import fleet_timeline_params
from planner.mission import deg_to_e7, route_geodetic
from planner.missionfile import mission_to_plan, mission_to_wpl
from planner.planfile import PlanRecord
from planner.timing import Timing, plan_timing, synchronise
from planner.types import Firmware, Plan

if TYPE_CHECKING:
    from planner.crlb import Crlb
    from planner.separation import Approach

__all__ = [
    "ALL_KINDS",
    "OutputKind",
    "approach_text",
    "export_timing",
    "reexport",
    "render_geojson",
    "render_map_png",
    "render_outputs",
    "render_record",
    "render_report",
    "write_outputs",
]


def approach_text(record: PlanRecord, a: Approach) -> str:
    """``sysid 1 and 4 at 12.3 m, t=45.6 s, 47.39812,8.54601 at 105 m above home``."""
    lat, lon, _h = record.frame.to_geodetic([[a.place_enu[0], a.place_enu[1], 0.0]])[0]
    return (
        f"sysid {a.sysid_a} and {a.sysid_b} at {a.distance_m:.1f} m, "
        f"t={a.time_s:.1f} s after the first takeoff, near {lat:.6f},{lon:.6f} "
        f"at {a.place_enu[2]:.0f} m above home"
    )


def _safety_section(record: PlanRecord) -> list[str]:
    """report.md's separation section: layers, launch points, stagger, the
    closest planned approach and what the safety costs in energy."""
    sf = record.safety
    if sf is None:
        return ["## Separation", "", "No separation measures recorded.", ""]
    lines = [
        "## Separation",
        "",
        f"Minimum separation {sf.params.min_separation_m:g} m, ceiling "
        f"{sf.params.ceiling_m:g} m above home; a vehicle counts as flying more "
        "than 2 m above its launch point (planner.separation).",
        "",
    ]
    if sf.closest is not None:
        lines += [
            "Closest planned approach: " + approach_text(record, sf.closest) + ".",
            "",
        ]
    if sf.baseline_closest is not None:
        lines += [
            "Without the safety measures (all from home, one altitude, together): "
            + approach_text(record, sf.baseline_closest)
            + ".",
            "",
        ]
    if sf.conflicts:
        lines += [
            f"**{len(sf.conflicts)} pair(s) closer than the minimum** "
            "(planned with --allow-conflicts):",
            "",
            *(f"- {approach_text(record, c)}" for c in sf.conflicts),
            "",
        ]
    price = sf.max_energy_j - sf.baseline_max_energy_j
    lines += [
        f"Max energy with the safety measures {sf.max_energy_j / 1000:.2f} kJ, "
        f"without {sf.baseline_max_energy_j / 1000:.2f} kJ "
        f"({price / 1000:+.2f} kJ); climbs and descents charged at "
        f"{sf.climb_j_per_m:g} J per vertical metre (vertical_j_per_m; when "
        "that is 0, the hover power over the vertical time, with the RTL "
        "loiter and the slow end of the landing).",
        "",
    ]
    lines += _md_table(
        [
            "sysid",
            "launch (lat, lon)",
            "layer (m)",
            "takeoff (s)",
            "energy (kJ)",
            "without (kJ)",
        ],
        (
            [
                str(s),
                f"{sf.launch_points[s].lat_deg:.7f}, {sf.launch_points[s].lon_deg:.7f}",
                f"{sf.altitudes_m[s]:g}",
                f"{record.timing.vehicle(s).takeoff_s:.0f}",
                f"{sf.energy_j[s] / 1000:.2f}",
                f"{sf.baseline_energy_j[s] / 1000:.2f}",
            ]
            for s in record.sysids
        ),
    )
    return [*lines, "", *_timeline_section(record)]


def _timeline_section(record: PlanRecord) -> list[str]:
    """report.md's list of the vehicle parameters the timeline rests on
    (:func:`gcs.timeline.fleet_timeline_params`: what ``gcs fly`` checks)."""
    sf = record.safety
    assert sf is not None
    wanted = fleet_timeline_params(record.timing, record.firmware, sf.altitudes_m)
    more = {"equal": "", "at_least": " or more", "at_most": " or less"}
    rows = (
        [
            p.name,
            f"{p.value:g}{more[p.bound]}" + (" (or 0)" if p.zero_ok else ""),
            f"{p.value * p.to_plan:g} {p.unit}",
        ]
        for p in wanted
    )
    name = "PX4" if record.firmware == "px4" else "ArduCopter"
    return [
        "## Vehicle parameters",
        "",
        f"The timeline above is flown only by a vehicle whose {name} "
        "parameters say so (the missions set no speed); `gcs fly` reads them "
        "before it arms and refuses a vehicle that holds other values.",
        "",
        *_md_table(["parameter", "value", "in the plan's units"], rows),
        "",
    ]


OutputKind = Literal["plan", "waypoints", "geojson", "map", "report"]
ALL_KINDS: tuple[OutputKind, ...] = ("plan", "waypoints", "geojson", "map", "report")


def export_timing(
    plan: Plan, *, sync: bool = False, max_spread_s: float = 0.0
) -> Timing:
    """The plan's timing, its holds padded to ``max_spread_s`` when ``sync``
    (:func:`planner.timing.synchronise`; else :func:`~planner.timing.plan_timing`)."""
    if sync:
        return synchronise(plan, max_spread_s=max_spread_s)
    return plan_timing(plan)


def reexport(
    record: PlanRecord,
    *,
    firmware: Firmware | None = None,
    sync: bool | None = None,
    max_spread_s: float | None = None,
) -> PlanRecord:
    """``record`` itself, or re-derived where ``firmware``/``sync`` ask otherwise.

    None keeps what plan.json records (and ``sync`` False does too: the
    record's holds stay); ``sync`` pads the holds to ``max_spread_s``
    (default 0) unless they already are.

    Raises
    ------
    UsageError
        ``max_spread_s`` without ``sync`` (``--max-spread-s applies only with
        --sync``).
    """
    chosen: Firmware = firmware or record.firmware
    timing = record.timing
    goal = max_spread_s
    if sync:
        goal = 0.0 if goal is None else goal
        if timing.max_spread_s != goal:
            timing = synchronise(record.plan, max_spread_s=goal)
    elif goal is not None:
        raise UsageError("--max-spread-s applies only with --sync")
    if chosen == record.firmware and timing is record.timing:
        return record
    if record.safety is None:
        return PlanRecord(plan=record.plan, firmware=chosen, timing=timing)
    if timing is not record.timing:
        # New holds move every trajectory: separate again, as gcs plan did.
        from planner.separation import deconflict

        safety = deconflict(record.plan, timing, record.safety.params)
        return PlanRecord.from_safety(record.plan, safety, firmware=chosen)
    return PlanRecord.from_safety(record.plan, record.safety, firmware=chosen)


# --------------------------------------------------------------------------- missions


def _fences(record: PlanRecord) -> dict[int, Fence]:
    """Each vehicle's geofence, as ``gcs upload`` sends it (none for a plan
    without separation: its vehicles all start at home)."""
    if record.safety is None:
        return {}
    missions = {m.sysid: m.items for m in record.missions}
    try:
        return fleet_fences(
            record.plan.scenario.home,
            missions,
            record.launch_points,
            record.ceiling_m,
        )
    except ValueError as err:
        raise UsageError(str(err)) from err


def _mission_files(record: PlanRecord, kinds: Iterable[OutputKind]) -> dict[str, bytes]:
    wanted = set(kinds)
    firmware, timing = record.firmware, record.timing
    home = record.plan.scenario.home
    out: dict[str, bytes] = {}
    fences = _fences(record) if "plan" in wanted else {}
    for mission in record.missions:
        stem = f"vehicle-{mission.sysid}"
        if "plan" in wanted:
            fence = fences.get(mission.sysid)
            out[f"{stem}.plan"] = mission_to_plan(
                mission,
                firmware=firmware,
                home=home,
                cruise_speed_m_s=timing.speed_m_s,
                hover_speed_m_s=timing.speed_m_s,
                fence_e7=() if fence is None else fence.vertices_e7,
            ).encode()
        if "waypoints" in wanted:
            out[f"{stem}.waypoints"] = mission_to_wpl(
                mission, firmware=firmware, home=home
            ).encode()
    return out


# --------------------------------------------------------------------------- GeoJSON


def _lon_lat(lat_deg: float, lon_deg: float) -> list[float]:
    """RFC 7946 position order is longitude, latitude; 1e-7 deg as in the missions."""
    return [deg_to_e7(lon_deg) / 1e7, deg_to_e7(lat_deg) / 1e7]


def _feature(geometry: dict[str, Any], properties: dict[str, Any]) -> dict[str, Any]:
    return {"type": "Feature", "geometry": geometry, "properties": properties}


def render_geojson(plan: Plan, *, timing: Timing | None = None) -> str:
    """``routes.geojson``: home, targets, anchors and one LineString per vehicle.

    A FeatureCollection (RFC 7946) in WGS84 with positions ``[lon, lat]``; every
    feature's ``properties.kind`` is ``home``, ``target``, ``anchor`` or
    ``route``. Routes run home -> measurement positions -> home and carry their
    sysid, group, slot, energy (J and % of battery, including any ``--sync``
    hover) and ``stroke`` colour (the map's).
    """
    timing = plan_timing(plan) if timing is None else timing
    sc = plan.scenario
    budget = plan.params.energy.budget_j
    frame = plan.frame
    features = [
        _feature(
            {
                "type": "Point",
                "coordinates": _lon_lat(sc.home.lat_deg, sc.home.lon_deg),
            },
            {"kind": "home", "alt_m_amsl": sc.home.alt_m},
        )
    ]
    for i, t in enumerate(sc.targets):
        features.append(
            _feature(
                {
                    "type": "Point",
                    "coordinates": _lon_lat(t.position.lat_deg, t.position.lon_deg),
                },
                {
                    "kind": "target",
                    "index": i,
                    "name": t.name,
                    "beacon": t.beacon,
                    "delta_t_s": round(timing.spread_s[i], 3),
                },
            )
        )
    for i, t in enumerate(sc.targets):
        ground = plan.anchors_enu[i].copy()
        ground[:, 2] = 0.0
        for k, (lat, lon, _h) in enumerate(frame.to_geodetic(ground)):
            features.append(
                _feature(
                    {"type": "Point", "coordinates": _lon_lat(lat, lon)},
                    {
                        "kind": "anchor",
                        "target": t.name,
                        "target_index": i,
                        "anchor": k,
                    },
                )
            )
    for r in plan.routes:
        home = _lon_lat(sc.home.lat_deg, sc.home.lon_deg)
        line = [
            home,
            *(_lon_lat(p.lat_deg, p.lon_deg) for p in route_geodetic(plan, r)),
        ]
        line.append(home)
        v = timing.vehicle(r.sysid)
        energy = r.energy_j + v.extra_hover_j
        features.append(
            _feature(
                {"type": "LineString", "coordinates": line},
                {
                    "kind": "route",
                    "sysid": r.sysid,
                    "group": r.group,
                    "slot": r.slot,
                    "measurements": len(r.visits),
                    "tour_length_m": round(r.tour_length_m, 3),
                    "energy_j": round(energy, 3),
                    "sync_hover_j": round(v.extra_hover_j, 3),
                    "battery_pct": round(100.0 * energy / budget, 2),
                    "flight_time_s": round(v.end_s, 1),
                    "colour": route_colour(r.group),
                    "stroke": route_colour(r.group),
                },
            )
        )
    flat: list[list[float]] = []
    for f in features:
        g = f["geometry"]
        flat += [g["coordinates"]] if g["type"] == "Point" else g["coordinates"]
    bbox = [
        min(p[0] for p in flat),
        min(p[1] for p in flat),
        max(p[0] for p in flat),
        max(p[1] for p in flat),
    ]
    # One feature per line: readable, and diffs stay small.
    head = json.dumps({"type": "FeatureCollection", "bbox": bbox}, allow_nan=False)
    body = ",\n".join(json.dumps(f, allow_nan=False) for f in features)
    return f'{head[:-1]}, "features": [\n{body}\n]}}\n'


# --------------------------------------------------------------------------- map


def render_map_png(plan: Plan, *, timing: Timing | None = None) -> bytes:
    """``map.png`` bytes: :func:`gcs.map_png.plan_scene`, drawn (no timestamp
    metadata, so equal plans give equal files)."""
    return render_png(plan_scene(plan, timing=timing))


# --------------------------------------------------------------------------- report


def _md_table(header: list[str], rows: Iterable[list[str]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |"]
    lines.append("|" + "|".join("---" for _ in header) + "|")
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return lines


def render_report(
    plan: Plan,
    *,
    firmware: Firmware = "ardupilot",
    timing: Timing | None = None,
    heights_m: Mapping[int, float] | None = None,
    bounds: Sequence[Crlb] | None = None,
) -> str:
    """``report.md``: ``gcs plan``'s table, timing, δ_t, bound, gap, parameters;
    ``bounds``: :func:`gcs.report.predicted_bounds` for ``heights_m``, if
    already computed."""
    timing = plan_timing(plan) if timing is None else timing
    if bounds is None:
        bounds = predicted_bounds(plan, heights_m)
    p = plan.params
    sc = plan.scenario
    budget = p.energy.budget_j
    lines = [
        "# Mission plan",
        "",
        f"{len(sc.targets)} targets, {p.n_uavs} UAVs in {p.n_groups} groups of three, "
        f"home {sc.home.lat_deg:.7f}, {sc.home.lon_deg:.7f} "
        f"({sc.home.alt_m:g} m AMSL), firmware {firmware}, seed {plan.seed}.",
        "",
        "## Plan",
        "",
        "```text",
        plan_table(plan, timing=timing),
        "```",
        "",
        "## Predicted localization accuracy",
        "",
        accuracy_summary(plan, heights_m=heights_m, bounds=bounds)
        + ": the Cramér-Rao bound of each target's planned "
        "measurement positions (each at its vehicle's cruise layer) at its coarse "
        'position (docs/sitl.md, README "What accuracy to expect").',
        "",
        *_md_table(
            ["target", "predicted 1-sigma m", "RMS bound m"],
            accuracy_rows(plan, heights_m=heights_m, bounds=bounds),
        ),
        "",
        "## Vehicles: timing and energy with hover padding",
        "",
    ]
    rows = []
    for r in plan.routes:
        v = timing.vehicle(r.sysid)
        total = r.energy_j + v.extra_hover_j
        rows.append(
            [
                str(r.sysid),
                str(r.group + 1),
                str(r.slot + 1),
                str(len(r.visits)),
                f"{r.tour_length_m:.1f}",
                f"{r.energy_j:.1f}",
                f"{v.padding_s:.1f}",
                f"{v.extra_hover_j:.1f}",
                f"{total:.1f}",
                f"{100 * total / budget:.2f}",
                f"{v.end_s:.0f}",
            ]
        )
    lines += _md_table(
        [
            "sysid",
            "group",
            "slot",
            "measurements",
            "tour (m)",
            "energy (J)",
            "sync wait (s)",
            "sync hover (J)",
            "total (J)",
            "battery (%)",
            "flight (s)",
        ],
        rows,
    )
    best = plan.best_lower_bound
    max_total = max(
        r.energy_j + timing.vehicle(r.sysid).extra_hover_j for r in plan.routes
    )
    gap = (
        100.0 * (plan.max_energy_j - best.energy_j) / best.energy_j
        if best.energy_j > 0
        else 0.0
    )
    feasible = "feasible" if max_total <= budget else "INFEASIBLE"
    with_sync = (
        f", max with sync hover {max_total:.1f} J"
        if max_total != plan.max_energy_j
        else ""
    )
    lines += [
        "",
        "## Energy and bound",
        "",
        f"- max {plan.max_energy_j:.1f} J, mean {plan.mean_energy_j:.1f} J, "
        f"min {plan.min_energy_j:.1f} J; battery e_eta {budget:g} J "
        f"({feasible}{with_sync})",
        f"- lower bound {best.energy_j:.1f} J ({best.name}: {best.why}); "
        f"gap {gap:.2f} %",
    ]
    lines += [
        f"- other bound: {b.name} {b.energy_j:.1f} J"
        for b in plan.lower_bounds
        if b is not best
    ]
    worst = timing.worst_target
    sync = (
        f", --sync to within {timing.max_spread_s:g} s"
        if timing.max_spread_s is not None
        else ""
    )
    lines += [
        "",
        "## Measurement timing (δ_t)",
        "",
        f"- cruise {timing.speed_m_s:g} m/s, climb {timing.climb_m_s:g} m/s, "
        f"hover {timing.hover_s:g} s per measurement{sync}",
        f"- worst δ_t {timing.worst_spread_s:.1f} s"
        + (f" (target {sc.targets[worst].name})" if worst is not None else ""),
        "",
    ]
    done: dict[int, list[str]] = {i: [] for i in range(len(sc.targets))}
    for v in timing.vehicles:
        for x in v.visits:
            done[x.target].append(f"UAV {v.sysid} at {x.depart_s:.0f} s")
    lines += _md_table(
        ["target", "δ_t (s)", "measurements complete"],
        (
            [t.name, f"{timing.spread_s[i]:.1f}", ", ".join(done[i])]
            for i, t in enumerate(sc.targets)
        ),
    )
    lines += [
        "",
        "## Parameters",
        "",
        *_md_table(
            ["parameter", "value"],
            [
                ["UAVs", str(p.n_uavs)],
                ["method", p.method],
                ["altitude (m above home)", f"{p.altitude_m:g}"],
                ["e_mo (J/m)", f"{p.energy.move_j_per_m:g}"],
                ["e_p (J per measurement)", f"{p.energy.measure_j:g}"],
                ["e_eta (J)", f"{budget:g}"],
                ["anchor radius (m)", f"{p.anchor_radius_m:g}"],
                ["anchors", p.anchor_mode],
                ["speed (m/s)", f"{timing.speed_m_s:g}"],
                ["hover (s)", f"{timing.hover_s:g}"],
                ["firmware", firmware],
                ["seed", str(plan.seed)],
            ],
        ),
        "",
    ]
    return "\n".join(lines)


# --------------------------------------------------------------------------- all


def render_record(
    record: PlanRecord,
    *,
    kinds: Iterable[OutputKind] = ALL_KINDS,
    bounds: Sequence[Crlb] | None = None,
) -> dict[str, bytes]:
    """Every output file of ``record``, rendered in memory: ``{file name: bytes}``.

    The missions, firmware (seq 0, ``firmwareType``) and timing (ETAs, holds,
    ``--sync`` hover energy) are the record's. ``kinds`` picks the outputs:
    ``plan``, ``waypoints``, ``geojson``, ``map``, ``report``. ``bounds``: the
    record's :func:`gcs.report.predicted_bounds` at its hover heights, if the
    caller has them (the report's accuracy section needs them).
    """
    wanted = tuple(kinds)
    unknown = set(wanted) - set(ALL_KINDS)
    if unknown:
        raise ValueError(f"unknown output kinds {sorted(unknown)}")
    plan, timing = record.plan, record.timing
    out = _mission_files(record, wanted)
    if "geojson" in wanted:
        out["routes.geojson"] = render_geojson(plan, timing=timing).encode()
    if "map" in wanted:
        out["map.png"] = render_map_png(plan, timing=timing)
    if "report" in wanted:
        report = render_report(
            plan,
            firmware=record.firmware,
            timing=timing,
            heights_m=record.hover_heights_m,
            bounds=bounds,
        )
        out["report.md"] = (report + "\n" + "\n".join(_safety_section(record))).encode()
    return out


def render_outputs(
    plan: Plan,
    *,
    firmware: Firmware = "ardupilot",
    timing: Timing | None = None,
    kinds: Iterable[OutputKind] = ALL_KINDS,
) -> dict[str, bytes]:
    """:func:`render_record` of ``PlanRecord.from_plan(plan, firmware=, timing=)``.

    ``timing`` defaults to :func:`planner.timing.plan_timing`; pass
    :func:`planner.timing.synchronise`'s result for ``--sync``.
    """
    return render_record(
        PlanRecord.from_plan(plan, firmware=firmware, timing=timing), kinds=kinds
    )


def write_outputs(out_dir: Path, files: Mapping[str, bytes]) -> list[Path]:
    """Write rendered outputs into ``out_dir`` atomically; returns the paths."""
    paths = {out_dir / name: data for name, data in files.items()}
    atomic_write_files(paths)
    return list(paths)

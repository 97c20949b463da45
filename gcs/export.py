"""The files other tools read, rendered in memory from a :class:`~planner.types.Plan`.

:func:`render_outputs` returns ``{file name: contents}`` for
``vehicle-<sysid>.plan`` (QGroundControl), ``vehicle-<sysid>.waypoints`` (QGC
WPL 110, for Mission Planner / MAVProxy), ``routes.geojson`` (RFC 7946),
``map.png`` and ``report.md``. Nothing touches the disk here; the caller
writes everything with :func:`write_outputs` (temp file + rename per file,
after every file has rendered, so a failure leaves nothing half-written).

Formats and the rules followed: ``docs/formats.md``.
"""

from __future__ import annotations

import argparse
import io
import json
import math
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any, Literal

from gcs.atomic import atomic_write_files
from gcs.report import plan_table
from planner.geo import LocalFrame
from planner.mission import FIRMWARES, build_missions, deg_to_e7, route_geodetic
from planner.missionfile import mission_to_plan, mission_to_wpl
from planner.timing import Timing, plan_timing, synchronise
from planner.types import Firmware, Plan

__all__ = [
    "ALL_KINDS",
    "OutputKind",
    "add_export_arguments",
    "map_figure",
    "map_legend",
    "render_geojson",
    "render_map_png",
    "render_outputs",
    "render_report",
    "route_colour",
    "timing_from_args",
    "write_outputs",
]

OutputKind = Literal["plan", "waypoints", "geojson", "map", "report"]
ALL_KINDS: tuple[OutputKind, ...] = ("plan", "waypoints", "geojson", "map", "report")

# Colour per group (Okabe-Ito first: colour-blind safe), then tab20's darker half.
_GROUP_COLOURS = (
    "#0072B2",
    "#D55E00",
    "#009E73",
    "#CC79A7",
    "#E69F00",
    "#56B4E9",
    "#000000",
    "#F0E442",
    "#1f77b4",
    "#ff7f0e",
    "#2ca02c",
    "#d62728",
    "#9467bd",
    "#8c564b",
    "#e377c2",
    "#7f7f7f",
    "#bcbd22",
    "#17becf",
)
# The three vehicles of a group: same colour, different line style and marker.
_SLOT_STYLES = (("-", "o"), ("--", "s"), (":", "^"))


def route_colour(group: int) -> str:
    """The ``#rrggbb`` colour of a group's routes (map and GeoJSON agree)."""
    return _GROUP_COLOURS[group % len(_GROUP_COLOURS)]


def add_export_arguments(parser: argparse.ArgumentParser) -> None:
    """``--firmware``, ``--sync`` and ``--max-spread-s``, shared with ``gcs plan``."""
    group = parser.add_argument_group("missions")
    group.add_argument(
        "--firmware",
        choices=FIRMWARES,
        default="ardupilot",
        help="autopilot the missions are for: ardupilot adds the seq-0 home "
        "placeholder and writes firmwareType 3; px4 writes 12 (default ardupilot)",
    )
    group.add_argument(
        "--sync",
        action="store_true",
        help="lengthen hover times so the three UAVs of a group finish each "
        "target's measurements within --max-spread-s of each other",
    )
    group.add_argument(
        "--max-spread-s",
        type=float,
        default=0.0,
        metavar="S",
        help="largest allowed measurement spread per target with --sync, s "
        "(default 0: all three at once)",
    )


def timing_from_args(plan: Plan, args: argparse.Namespace) -> Timing:
    """The plan's timing, padded by ``--sync`` when asked (:mod:`planner.timing`)."""
    if getattr(args, "sync", False):
        return synchronise(plan, max_spread_s=args.max_spread_s)
    return plan_timing(plan)


# --------------------------------------------------------------------------- missions


def _mission_files(
    plan: Plan, firmware: Firmware, timing: Timing, kinds: Iterable[OutputKind]
) -> dict[str, bytes]:
    wanted = set(kinds)
    missions = build_missions(plan, firmware=firmware, holds_s=timing.holds_s)
    home = plan.scenario.home
    out: dict[str, bytes] = {}
    for mission in missions:
        stem = f"vehicle-{mission.sysid}"
        if "plan" in wanted:
            out[f"{stem}.plan"] = mission_to_plan(
                mission,
                firmware=firmware,
                home=home,
                cruise_speed_m_s=timing.speed_m_s,
                hover_speed_m_s=timing.speed_m_s,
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
    frame = LocalFrame(sc.home)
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


def _nice_length_m(span_m: float) -> float:
    """A round scale-bar length near a fifth of ``span_m``."""
    target = max(span_m / 5.0, 1.0)
    exp = 10 ** math.floor(math.log10(target))
    return float(max(m * exp for m in (1, 2, 5) if m * exp <= target))


def _emptiest_corner(plan: Plan) -> str:
    """The axes corner with the fewest drawn points, for the scale bar."""
    pts = [(0.0, 0.0)] + [
        (float(x), float(y)) for r in plan.routes for x, y, _ in r.waypoints_enu
    ]
    pts += [(float(x), float(y)) for x, y, _ in plan.targets_enu]
    xs, ys = [p[0] for p in pts], [p[1] for p in pts]
    x_lo, x_hi, y_lo, y_hi = min(xs), max(xs), min(ys), max(ys)
    w, h = max(x_hi - x_lo, 1.0), max(y_hi - y_lo, 1.0)

    def count(right: bool, upper: bool) -> int:
        return sum(
            1
            for x, y in pts
            if ((x - x_lo) / w > 0.7 if right else (x - x_lo) / w < 0.3)
            and ((y - y_lo) / h > 0.8 if upper else (y - y_lo) / h < 0.2)
        )

    corners = {
        "lower right": count(True, False),
        "lower left": count(False, False),
        "upper right": count(True, True),
        "upper left": count(False, True),
    }
    return min(corners, key=lambda c: corners[c])


def map_figure(plan: Plan, *, timing: Timing | None = None) -> Any:
    """The plan map as a matplotlib ``Figure`` (Agg canvas; no pyplot, no network).

    Axes are metres east/north of home. Each route line has ``gid``
    ``route-<sysid>`` so tests can measure what was drawn.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from mpl_toolkits.axes_grid1.anchored_artists import (  # type: ignore[import-untyped]
        AnchoredSizeBar,
    )

    timing = plan_timing(plan) if timing is None else timing
    budget = plan.params.energy.budget_j
    # A fixed layout: "constrained" costs about half a second per map.
    fig = Figure(figsize=(11.0, 8.0), dpi=100)
    fig.subplots_adjust(left=0.07, right=0.70, bottom=0.08, top=0.93)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    for r in plan.routes:
        xy = [(0.0, 0.0), *((float(x), float(y)) for x, y, _ in r.waypoints_enu)]
        xy.append((0.0, 0.0))
        style, marker = _SLOT_STYLES[r.slot % 3]
        energy = r.energy_j + timing.vehicle(r.sysid).extra_hover_j
        ax.plot(
            [p[0] for p in xy],
            [p[1] for p in xy],
            linestyle=style,
            marker=marker,
            markersize=4,
            markevery=list(range(1, len(xy) - 1)),
            linewidth=1.6,
            color=route_colour(r.group),
            alpha=0.9,
            gid=f"route-{r.sysid}",
            label=f"UAV {r.sysid} (group {r.group + 1}): {100 * energy / budget:.1f} %",
            zorder=2,
        )
    anchors = plan.anchors_enu.reshape(-1, 3)
    ax.scatter(
        anchors[:, 0],
        anchors[:, 1],
        s=14,
        facecolors="none",
        edgecolors="0.45",
        linewidths=0.8,
        label="measurement positions",
        zorder=3,
    )
    ax.scatter(
        plan.targets_enu[:, 0],
        plan.targets_enu[:, 1],
        marker="x",
        s=36,
        color="black",
        label="targets",
        zorder=4,
    )
    for t, (x, y, _z) in zip(plan.scenario.targets, plan.targets_enu, strict=True):
        ax.annotate(
            t.name, (x, y), xytext=(4, 4), textcoords="offset points", fontsize=7
        )
    ax.scatter([0.0], [0.0], marker="*", s=220, color="#d62728", label="home", zorder=5)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("east of home (m)")
    ax.set_ylabel("north of home (m)")
    ax.grid(True, linewidth=0.4, alpha=0.5)
    ax.margins(0.06)
    x0, x1 = ax.get_xlim()
    bar_m = _nice_length_m(x1 - x0)
    ax.add_artist(
        AnchoredSizeBar(
            ax.transData,
            bar_m,
            f"{bar_m:g} m",
            _emptiest_corner(plan),
            pad=0.6,
            sep=4,
            frameon=True,
            size_vertical=(x1 - x0) / 300.0,
        )
    )
    ax.set_title(
        f"{len(plan.scenario.targets)} targets, {len(plan.routes)} UAVs in "
        f"{len(plan.tours)} groups: max energy {plan.max_energy_j / 1000:.1f} kJ "
        f"({100 * plan.max_energy_j / budget:.1f} % of battery), "
        f"worst δt {timing.worst_spread_s:.0f} s",
        fontsize=10,
    )
    map_legend(ax)
    return fig


def map_legend(ax: Any) -> None:
    """(Re)draw the map's legend beside the axes, from every labelled artist."""
    ax.legend(
        loc="upper left",
        bbox_to_anchor=(1.01, 1.0),
        fontsize=8,
        title="energy, % of battery",
        title_fontsize=8,
        frameon=False,
    )


def render_map_png(plan: Plan, *, timing: Timing | None = None) -> bytes:
    """``map.png`` bytes (no timestamp metadata, so equal plans give equal files)."""
    fig = map_figure(plan, timing=timing)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", metadata={"Software": None})
    return buf.getvalue()


# --------------------------------------------------------------------------- report


def _md_table(header: list[str], rows: Iterable[list[str]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |"]
    lines.append("|" + "|".join("---" for _ in header) + "|")
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return lines


def render_report(
    plan: Plan, *, firmware: Firmware = "ardupilot", timing: Timing | None = None
) -> str:
    """``report.md``: ``gcs plan``'s table, timing, δ_t, bound, gap, parameters."""
    timing = plan_timing(plan) if timing is None else timing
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
        plan_table(plan),
        "```",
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


def render_outputs(
    plan: Plan,
    *,
    firmware: Firmware = "ardupilot",
    timing: Timing | None = None,
    kinds: Iterable[OutputKind] = ALL_KINDS,
) -> dict[str, bytes]:
    """Every output file for ``plan``, rendered in memory: ``{file name: bytes}``.

    Parameters
    ----------
    plan
        The plan.
    firmware
        ``"ardupilot"`` or ``"px4"``: seq 0 of the missions and ``firmwareType``.
    timing
        ETAs and hold times (default :func:`planner.timing.plan_timing`); pass
        :func:`planner.timing.synchronise`'s result for ``--sync``: its padded
        holds go into the missions and its extra hover energy into the tables.
    kinds
        Which outputs: ``plan``, ``waypoints``, ``geojson``, ``map``, ``report``.
    """
    wanted = tuple(kinds)
    unknown = set(wanted) - set(ALL_KINDS)
    if unknown:
        raise ValueError(f"unknown output kinds {sorted(unknown)}")
    timing = plan_timing(plan) if timing is None else timing
    out = _mission_files(plan, firmware, timing, wanted)
    if "geojson" in wanted:
        out["routes.geojson"] = render_geojson(plan, timing=timing).encode()
    if "map" in wanted:
        out["map.png"] = render_map_png(plan, timing=timing)
    if "report" in wanted:
        out["report.md"] = render_report(
            plan, firmware=firmware, timing=timing
        ).encode()
    return out


def write_outputs(out_dir: Path, files: Mapping[str, bytes]) -> list[Path]:
    """Write rendered outputs into ``out_dir`` atomically; returns the paths."""
    paths = {out_dir / name: data for name, data in files.items()}
    atomic_write_files(paths)
    return list(paths)

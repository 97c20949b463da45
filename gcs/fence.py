"""Each vehicle's inclusion geofence: a polygon and an altitude ceiling (pure).

A fence is built from the plan, per vehicle: the convex hull of that
vehicle's planned positions (home and every mission item with a position),
each grown by :data:`DEFAULT_MARGIN_M` first (an octagon around the point
that contains the circle of that radius), so the fence keeps the margin from
every planned position and from every straight leg between them (a convex
polygon holds the segment between two of its points, so the planned route
and the way home from anywhere on it stay inside). Per vehicle, not one
fence for the fleet: a vehicle that strays into another group's area is
stopped too.

On the wire (ArduPilot ``MissionItemProtocol_Fence``, PX4 alike), the polygon
is a fence plan, ``mission_type`` MAV_MISSION_TYPE_FENCE (1): one
MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION (5001) item per vertex, param1 =
the polygon's vertex count, x/y = lat/lon degE7, frame GLOBAL (0; ArduPilot
accepts 0/3/5/6/10/11 and reads every vertex back with frame 0, z 0,
autocontinue 0, param1 as a whole number: :func:`compare_fences` compares
only what it keeps).

The ceiling is no fence item on ArduPilot: it is parameter FENCE_ALT_MAX
(metres above home), and the fence is switched on by parameters:
FENCE_TYPE = 5 (max altitude 1 + polygon 4; not the circle 2, whose
FENCE_RADIUS default of 300 m would cut the mission short), FENCE_ACTION = 1
(RTL, or land when RTL is refused), FENCE_ENABLE = 1 last, once the polygon is
on board. PX4: GF_MAX_VER_DIST (the ceiling) and GF_ACTION = 3 (Return). The
gcs sets each with PARAM_SET and takes the vehicle's PARAM_VALUE answer as the
read-back (:class:`gcs.mission_client.ParamWrite`); verifying reads each
again with PARAM_REQUEST_READ.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

from planner.geo import LocalFrame
from planner.types import GeoPoint, MissionItem

__all__ = [
    "CEILING_HEADROOM_M",
    "CMD_FENCE_POLYGON_VERTEX_INCLUSION",
    "DEFAULT_CEILING_M",
    "DEFAULT_MARGIN_M",
    "FENCE_MISSION_TYPE",
    "Fence",
    "ParamValue",
    "build_fence",
    "compare_fences",
    "fence_params",
    "fleet_fences",
    "polygon_around",
]

FENCE_MISSION_TYPE = 1
"""MAV_MISSION_TYPE_FENCE."""
CMD_FENCE_POLYGON_VERTEX_INCLUSION = 5001
DEFAULT_MARGIN_M = 20.0
"""How far the fence keeps from every planned position: an autopilot overshoots
a waypoint by a few metres (acceptance radius, wind, braking), and ArduPilot
adds its own FENCE_MARGIN (2 m) inside."""
CEILING_HEADROOM_M = 3.0
"""Less room than this between the highest planned position and the ceiling
is worth a warning: a real vehicle's altitude hold overshoots by a metre or
two, and any overshoot above FENCE_ALT_MAX is a breach."""
DEFAULT_CEILING_M = 120.0
"""The altitude ceiling above home when the plan records none (the usual legal
limit)."""
_OCTAGON = 8
_MAX_VERTICES = 255  # ArduPilot keeps a polygon's vertex count in a uint8

# Commands whose x/y are a position (MAV_CMD docs).
_POSITIONAL = frozenset({16, 17, 18, 19, 21, 22, 31, 82, 84, 85})
_AMSL_FRAMES = frozenset({0, 5})


@dataclass(frozen=True, slots=True, kw_only=True)
class ParamValue:
    """One parameter to set: ``integer`` ones are INT8/INT32 on the vehicle."""

    name: str
    value: float
    integer: bool = False


@dataclass(frozen=True, slots=True, kw_only=True)
class Fence:
    """One vehicle's fence: the polygon's vertices (lat, lon degE7, clockwise)
    and the ceiling (m above home)."""

    vertices_e7: tuple[tuple[int, int], ...]
    ceiling_m: float
    margin_m: float = DEFAULT_MARGIN_M
    highest_m: float = 0.0
    """The highest planned position (m above home): how much room the
    ceiling leaves."""

    def __post_init__(self) -> None:
        if not 3 <= len(self.vertices_e7) <= _MAX_VERTICES:
            raise ValueError(
                f"a fence polygon needs 3 to {_MAX_VERTICES} vertices, "
                f"not {len(self.vertices_e7)}"
            )
        if not math.isfinite(self.ceiling_m) or self.ceiling_m <= 0:
            raise ValueError(f"fence ceiling {self.ceiling_m} m must be > 0")

    @property
    def items(self) -> tuple[MissionItem, ...]:
        """The fence plan (mission_type 1): one inclusion vertex per item."""
        n = len(self.vertices_e7)
        return tuple(
            MissionItem(
                seq=seq,
                frame=0,
                command=CMD_FENCE_POLYGON_VERTEX_INCLUSION,
                current=0,
                autocontinue=0,
                param1=float(n),
                x_e7=lat,
                y_e7=lon,
                z_m=0.0,
                mission_type=FENCE_MISSION_TYPE,
            )
            for seq, (lat, lon) in enumerate(self.vertices_e7)
        )


def fence_params(fence: Fence, firmware: str) -> tuple[ParamValue, ...]:
    """The parameters that set the ceiling and switch the fence on, in order."""
    if firmware == "px4":
        return (
            ParamValue(name="GF_MAX_VER_DIST", value=fence.ceiling_m),
            ParamValue(name="GF_ACTION", value=3.0, integer=True),
        )
    return (
        ParamValue(name="FENCE_TYPE", value=5.0, integer=True),
        ParamValue(name="FENCE_ALT_MAX", value=fence.ceiling_m),
        ParamValue(name="FENCE_ACTION", value=1.0, integer=True),
        ParamValue(name="FENCE_ENABLE", value=1.0, integer=True),
    )


def _cross(
    o: tuple[float, float], a: tuple[float, float], b: tuple[float, float]
) -> float:
    return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])


def _hull(points: Iterable[tuple[float, float]]) -> list[tuple[float, float]]:
    """Convex hull, counter-clockwise (Andrew's monotone chain)."""
    pts = sorted(set(points))
    if len(pts) <= 2:
        return pts
    lower: list[tuple[float, float]] = []
    for p in pts:
        while len(lower) >= 2 and _cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    upper: list[tuple[float, float]] = []
    for p in reversed(pts):
        while len(upper) >= 2 and _cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return lower[:-1] + upper[:-1]


def polygon_around(
    points_en: Sequence[tuple[float, float]], margin_m: float
) -> list[tuple[float, float]]:
    """The convex hull of ``points_en`` (east, north m) grown by ``margin_m``,
    clockwise: the hull of an octagon around each point whose inscribed circle
    has radius ``margin_m``."""
    if not points_en:
        raise ValueError("a fence needs at least one planned position")
    if not math.isfinite(margin_m) or margin_m <= 0:
        raise ValueError(f"fence margin {margin_m} m must be > 0")
    r = margin_m / math.cos(math.pi / _OCTAGON)
    grown = [
        (
            e + r * math.cos(2 * math.pi * (k + 0.5) / _OCTAGON),
            n + r * math.sin(2 * math.pi * (k + 0.5) / _OCTAGON),
        )
        for e, n in points_en
        for k in range(_OCTAGON)
    ]
    return list(reversed(_hull(grown)))


def _planned_positions(
    home: GeoPoint, items: Sequence[MissionItem], also: Sequence[GeoPoint]
) -> list[tuple[float, float, float]]:
    """(lat, lon, height above home) of home, of ``also`` (altitudes above
    home) and of every positioned item."""
    out = [(home.lat_deg, home.lon_deg, 0.0)]
    out += [(p.lat_deg, p.lon_deg, p.alt_m) for p in also]
    for it in items:
        if it.command in _POSITIONAL and (it.x_e7 != 0 or it.y_e7 != 0):
            up = it.z_m - home.alt_m if it.frame in _AMSL_FRAMES else it.z_m
            out.append((it.x_e7 / 1e7, it.y_e7 / 1e7, up))
    return out


def build_fence(
    home: GeoPoint,
    items: Sequence[MissionItem],
    *,
    ceiling_m: float = DEFAULT_CEILING_M,
    margin_m: float = DEFAULT_MARGIN_M,
    also: Sequence[GeoPoint] = (),
) -> Fence:
    """The fence around ``home``, the points ``also`` (the vehicle's launch
    point) and the positions of one vehicle's mission; ``ceiling_m`` is above
    the vehicle's own home, as ArduPilot's FENCE_ALT_MAX (and a relative
    frame's altitude) are.

    Raises
    ------
    ValueError
        A planned position is above the ceiling (seq 0 of an ArduPilot
        mission, the home placeholder at its AMSL altitude, counts as home),
        or the margin or ceiling is not positive.
    """
    positions = _planned_positions(home, items, also)
    highest = max(p[2] for p in positions)
    if highest > ceiling_m:
        raise ValueError(
            f"a planned position is {highest:.1f} m above home, over the "
            f"{ceiling_m:.1f} m ceiling"
        )
    frame = LocalFrame(home)
    enu = frame.to_enu([[lat, lon, home.alt_m] for lat, lon, _ in positions])
    polygon = polygon_around([(float(r[0]), float(r[1])) for r in enu], margin_m)
    geo = frame.to_geodetic([[e, n, 0.0] for e, n in polygon])
    vertices: list[tuple[int, int]] = []
    for row in geo:
        v = (round(float(row[0]) * 1e7), round(float(row[1]) * 1e7))
        if not vertices or vertices[-1] != v:
            vertices.append(v)
    if len(vertices) > 1 and vertices[0] == vertices[-1]:
        vertices.pop()
    return Fence(
        vertices_e7=tuple(vertices),
        ceiling_m=ceiling_m,
        margin_m=margin_m,
        highest_m=highest,
    )


def fleet_fences(
    home: GeoPoint,
    missions: Mapping[int, Sequence[MissionItem]],
    launch_points: Mapping[int, GeoPoint],
    ceiling_m: float,
) -> dict[int, Fence]:
    """sysid -> :func:`build_fence` of its mission and launch point (``alt_m``
    above home), with the plan's ceiling (above home) taken from its own
    home, which is its launch point.

    Raises
    ------
    ValueError
        Naming the vehicle whose planned position is above the ceiling.
    """
    out: dict[int, Fence] = {}
    for s, items in sorted(missions.items()):
        launch = launch_points.get(s)
        ceiling = ceiling_m - (launch.alt_m if launch is not None else 0.0)
        try:
            out[s] = build_fence(
                home,
                items,
                ceiling_m=ceiling,
                also=() if launch is None else (launch,),
            )
        except ValueError as err:
            raise ValueError(f"sysid {s}: no geofence: {err}") from err
    return out


def compare_fences(
    expected: Sequence[MissionItem], actual: Sequence[MissionItem]
) -> list[str]:
    """Differences in meaning between the planned and the read-back fence:
    the count, each vertex's command, lat/lon (one degE7 unit) and vertex count
    (param1, kept as a whole number); frame, z, autocontinue and the other
    params are not kept by ArduPilot."""
    if len(expected) != len(actual):
        return [f"{len(actual)} fence items on board, {len(expected)} planned"]
    diffs: list[str] = []
    for e, a in zip(expected, actual, strict=True):
        bad = [
            n
            for n in ("seq", "command", "mission_type")
            if getattr(e, n) != getattr(a, n)
        ]
        bad += [n for n in ("x_e7", "y_e7") if abs(getattr(e, n) - getattr(a, n)) > 1]
        if int(e.param1) != a.param1:
            bad.append("param1")
        diffs += [
            f"fence seq {e.seq}: {n} is {getattr(a, n)!r}, planned {getattr(e, n)!r}"
            for n in bad
        ]
    return diffs

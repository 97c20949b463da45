"""Per-vehicle MAVLink missions, shaped like MISSION_ITEM_INT (DESIGN.md).

The one place that turns a :class:`~planner.types.Plan` into mission items::

    seq 0  home placeholder, NAV_WAYPOINT frame 0 (AMSL)   ArduPilot only
    next   NAV_TAKEOFF to the flight altitude, frame 3 (relative), at home's lat/lon
    then   one NAV_WAYPOINT per measurement, frame 3, param1 = hover seconds
           (PX4: param2 = PX4_ACCEPTANCE_M, param1 the hover plus its flying time)
    last   NAV_RETURN_TO_LAUNCH, frame 2 (MISSION)

ArduPilot keeps home in mission slot 0 and overwrites whatever is uploaded there,
so its missions carry a placeholder (formats.md §3.9); PX4 numbers the first real
item 0 (§3.10). Latitude/longitude are ``round(deg * 1e7)``, never ``int()``.
``current`` is 1 on seq 0 only; ``autocontinue`` is 1 everywhere. Yaw (param4)
of TAKEOFF and WAYPOINT is NaN for PX4 ("keep the current yaw behaviour", as QGC
writes it; 0 would turn the vehicle north) and 0 for ArduPilot, which ignores it
and whose tools (Mission Planner, MAVProxy) write 0 and may not parse ``nan``.

Pure: no pymavlink (``MavCmd``/``MavFrame`` hold only the values we emit, and a
contract test checks them against pymavlink's constants), no I/O.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import replace
from enum import IntEnum

import numpy as np

from planner.errors import InvalidScenarioError
from planner.timing import Timing
from planner.types import (
    Firmware,
    GeoPoint,
    MeasurementWaypoint,
    Mission,
    MissionItem,
    Plan,
    VehicleRoute,
)

__all__ = [
    "FIRMWARES",
    "PX4_ACCEPTANCE_M",
    "MavAutopilot",
    "MavCmd",
    "MavFrame",
    "MavType",
    "build_missions",
    "check_firmware",
    "deg_to_e7",
    "first_visit_seq",
    "home_item",
    "measurement_waypoints",
    "route_geodetic",
    "waypoint_map",
]

FIRMWARES: tuple[Firmware, ...] = ("ardupilot", "px4")
PX4_ACCEPTANCE_M = 2.0
"""The acceptance radius (param2) of a PX4 mission's measurement waypoints.
PX4 starts a waypoint's hold once the vehicle is inside its acceptance
radius, still flying in (``MissionBlock``; NAV_ACC_RAD, 10 m, when param2 is
0, as QGroundControl writes it), where ArduCopter starts it at the waypoint.
So a PX4 hold (param1) is the hover time plus this radius's flying time at
the plan's speed: the vehicle hovers at the point as long as the plan says,
and leaves it when the plan's timeline does. 2 m: ArduCopter's WPNAV_RADIUS
default and the embedded simulator's."""


class MavCmd(IntEnum):
    """The MAV_CMD values we emit (common.xml)."""

    NAV_WAYPOINT = 16
    NAV_RETURN_TO_LAUNCH = 20
    NAV_TAKEOFF = 22


class MavFrame(IntEnum):
    """The MAV_FRAME values we emit (the non-INT variants, as QGC files use them)."""

    GLOBAL = 0
    MISSION = 2
    GLOBAL_RELATIVE_ALT = 3


class MavAutopilot(IntEnum):
    """MAV_AUTOPILOT values used as ``.plan`` ``firmwareType``."""

    ARDUPILOTMEGA = 3
    PX4 = 12


class MavType(IntEnum):
    """MAV_TYPE of the vehicles we plan for."""

    QUADROTOR = 2


def deg_to_e7(deg: float) -> int:
    """Degrees -> ``round(deg * 1e7)``, the MISSION_ITEM_INT x/y encoding."""
    return round(deg * 1e7)


def check_firmware(firmware: str) -> Firmware:
    """``firmware`` as a :data:`Firmware`, or InvalidScenarioError naming the choices."""
    if firmware == "ardupilot":
        return "ardupilot"
    if firmware == "px4":
        return "px4"
    raise InvalidScenarioError(f"firmware {firmware!r}; choose one of {FIRMWARES}")


def first_visit_seq(firmware: Firmware) -> int:
    """The seq of a mission's first measurement waypoint (after home and takeoff)."""
    return 2 if check_firmware(firmware) == "ardupilot" else 1


def route_geodetic(plan: Plan, route: VehicleRoute) -> tuple[GeoPoint, ...]:
    """The route's measurement positions as WGS84 points, ``alt_m`` above home.

    Horizontal positions are converted at the home's height (ENU up = 0), which
    is where the planner placed them; the flight altitude is carried separately
    as a relative altitude, so it never shifts the latitude/longitude.
    """
    if not route.visits:
        return ()
    enu = np.array(route.waypoints_enu, dtype=np.float64)
    ground = enu.copy()
    ground[:, 2] = 0.0
    lat_lon_h = plan.frame.to_geodetic(ground)
    return tuple(
        GeoPoint(lat_deg=float(lat), lon_deg=float(lon), alt_m=float(z))
        for (lat, lon, _h), z in zip(lat_lon_h, enu[:, 2], strict=True)
    )


def home_item(home: GeoPoint) -> MissionItem:
    """ArduPilot's seq-0 home placeholder: NAV_WAYPOINT, frame 0, AMSL altitude."""
    return MissionItem(
        seq=0,
        frame=MavFrame.GLOBAL,
        command=MavCmd.NAV_WAYPOINT,
        autocontinue=1,
        x_e7=deg_to_e7(home.lat_deg),
        y_e7=deg_to_e7(home.lon_deg),
        z_m=home.alt_m,
    )


def _hover_times(
    route: VehicleRoute,
    hover_s: float,
    holds_s: Mapping[int, Sequence[float]] | None,
) -> tuple[float, ...]:
    if holds_s is None or route.sysid not in holds_s:
        return (hover_s,) * len(route.visits)
    holds = tuple(float(h) for h in holds_s[route.sysid])
    if len(holds) != len(route.visits):
        raise InvalidScenarioError(
            f"sysid {route.sysid}: {len(holds)} hold times for "
            f"{len(route.visits)} measurement waypoints"
        )
    for h in holds:
        if not math.isfinite(h) or h < 0:
            raise InvalidScenarioError(f"sysid {route.sysid}: hold time {h} s < 0")
    return holds


def _mission(
    plan: Plan,
    route: VehicleRoute,
    firmware: Firmware,
    holds: tuple[float, ...],
    launch: GeoPoint | None,
    altitude_m: float | None,
) -> Mission:
    home = plan.scenario.home
    # The vehicle's own launch point (alt above home) as its home, AMSL.
    start = (
        home
        if launch is None
        else GeoPoint(
            lat_deg=launch.lat_deg,
            lon_deg=launch.lon_deg,
            alt_m=home.alt_m + launch.alt_m,
        )
    )
    yaw = math.nan if firmware == "px4" else 0.0
    items: list[MissionItem] = []
    if firmware == "ardupilot":
        items.append(home_item(start))
    items.append(
        MissionItem(
            seq=len(items),
            frame=MavFrame.GLOBAL_RELATIVE_ALT,
            command=MavCmd.NAV_TAKEOFF,
            param4=yaw,
            x_e7=deg_to_e7(start.lat_deg),
            y_e7=deg_to_e7(start.lon_deg),
            z_m=plan.params.altitude_m if altitude_m is None else altitude_m,
        )
    )
    accept_m = PX4_ACCEPTANCE_M if firmware == "px4" else 0.0
    lead_s = accept_m / plan.params.speed_m_s
    for point, hold in zip(route_geodetic(plan, route), holds, strict=True):
        items.append(
            MissionItem(
                seq=len(items),
                frame=MavFrame.GLOBAL_RELATIVE_ALT,
                command=MavCmd.NAV_WAYPOINT,
                param1=hold + lead_s if hold > 0 else hold,
                param2=accept_m,
                param4=yaw,
                x_e7=deg_to_e7(point.lat_deg),
                y_e7=deg_to_e7(point.lon_deg),
                z_m=point.alt_m if altitude_m is None else altitude_m,
            )
        )
    items.append(
        MissionItem(
            seq=len(items), frame=MavFrame.MISSION, command=MavCmd.NAV_RETURN_TO_LAUNCH
        )
    )
    items[0] = replace(items[0], current=1)
    return Mission(sysid=route.sysid, items=tuple(items))


def build_missions(
    plan: Plan,
    *,
    firmware: Firmware = "ardupilot",
    hover_s: float | None = None,
    holds_s: Mapping[int, Sequence[float]] | None = None,
    launch_points: Mapping[int, GeoPoint] | None = None,
    altitudes_m: Mapping[int, float] | None = None,
) -> tuple[Mission, ...]:
    """One :class:`Mission` per vehicle of ``plan``, in the plan's route order.

    Parameters
    ----------
    plan
        The plan; each route's visits become its measurement waypoints.
    firmware
        ``"ardupilot"`` adds the seq-0 home placeholder; ``"px4"`` does not.
    hover_s
        Hold time (s, param1) at every measurement waypoint; default
        ``plan.params.hover_s``.
    holds_s
        Optional per-vehicle hold times, ``sysid -> one value per visit`` (for
        example :attr:`planner.timing.Timing.holds_s` after ``--sync`` padding);
        a vehicle listed here ignores ``hover_s``.
    launch_points, altitudes_m
        Optional per-vehicle launch point (alt above home: the ArduPilot home
        placeholder and the takeoff's position) and altitude above it for the
        takeoff and every waypoint (:class:`planner.separation.Safety`); a
        vehicle not listed takes off at home and flies ``params.altitude_m``.

    Raises
    ------
    InvalidScenarioError
        Unknown firmware, a negative hover time, or hold times that do not match
        the visits.
    """
    fw = check_firmware(firmware)
    hover = plan.params.hover_s if hover_s is None else float(hover_s)
    if not math.isfinite(hover) or hover < 0:
        raise InvalidScenarioError(f"--hover-s {hover} must be >= 0")
    return tuple(
        _mission(
            plan,
            r,
            fw,
            _hover_times(r, hover, holds_s),
            None if launch_points is None else launch_points.get(r.sysid),
            None if altitudes_m is None else altitudes_m.get(r.sysid),
        )
        for r in plan.routes
    )


def waypoint_map(
    plan: Plan, firmware: Firmware = "ardupilot"
) -> dict[tuple[int, int], tuple[int, int]]:
    """``(sysid, seq) -> (target index, anchor index)`` for every measurement waypoint.

    The seqs are those of :func:`build_missions` for the same ``firmware``;
    this map is how RSSI samples are attributed to targets.
    """
    first = first_visit_seq(firmware)
    return {
        (r.sysid, first + k): (target, anchor)
        for r in plan.routes
        for k, (target, anchor) in enumerate(r.visits)
    }


def measurement_waypoints(
    plan: Plan,
    *,
    firmware: Firmware,
    timing: Timing,
    altitudes_m: Mapping[int, float] | None = None,
) -> dict[tuple[int, int], MeasurementWaypoint]:
    """``(sysid, seq) -> MeasurementWaypoint`` for every measurement waypoint.

    The keys are :func:`waypoint_map`'s; positions are :func:`route_geodetic`'s
    (what the missions fly), hold times and ETAs ``timing``'s, whose vehicles
    must follow ``plan.routes`` visit for visit; ``altitudes_m`` (sysid ->
    altitude above the vehicle's launch point) replaces the plan's altitude.
    """
    first = first_visit_seq(firmware)
    names = [t.name for t in plan.scenario.targets]
    out: dict[tuple[int, int], MeasurementWaypoint] = {}
    for r in plan.routes:
        when = timing.vehicle(r.sysid).visits
        points = route_geodetic(plan, r)
        alt = None if altitudes_m is None else altitudes_m.get(r.sysid)
        for k, ((t_idx, a_idx), point, at, enu) in enumerate(
            zip(r.visits, points, when, r.waypoints_enu, strict=True)
        ):
            out[(r.sysid, first + k)] = MeasurementWaypoint(
                sysid=r.sysid,
                seq=first + k,
                target=names[t_idx],
                target_index=t_idx,
                anchor=a_idx,
                lat_deg=point.lat_deg,
                lon_deg=point.lon_deg,
                alt_m=point.alt_m if alt is None else alt,
                hold_s=at.hold_s,
                enu_m=(
                    float(enu[0]),
                    float(enu[1]),
                    float(enu[2] if alt is None else alt),
                ),
                eta_s=at.arrive_s,
            )
    return out

"""Point-mass flight on a simulated clock: pure state and pure step functions.

Nothing here reads a clock, a socket or a global. :func:`step` advances a
:class:`VehicleState` by ``dt_s`` simulated seconds and returns the new state
with the events that happened, each stamped with its exact simulated time.
The step is *event exact*: a leg that ends in the middle of a step ends there,
and the rest of the step is spent on what comes next, so results do not depend
on the step size (a 1 km leg costs e_mo·1000 J whether it is flown in one step
or a thousand).

Positions are ENU metres around home (``u`` = height above home). Horizontal
and vertical motion run together along a straight line: a leg takes
``max(horizontal / cruise, vertical / climb-or-descent)`` seconds.

Energy: ``move_j_per_m`` per horizontal metre while moving horizontally, and
``hover_j_per_s`` for every other airborne second (holds, and also climbs and
descents: a rotorcraft going straight up or down still carries its weight).
Before a climb from the ground the motors spool up for ``spool_up_s`` (the
vehicle is still on the ground, as ArduCopter reports it after arming).

After arming the motors stay still for ``arming_delay_s`` (ArduCopter's
ARM_DELAY_MS, 2 s): a takeoff's spool-up waits for it.

Auto-disarm: a vehicle left armed on the ground with nothing to do (no
takeoff under way: armed in GUIDED, in AUTO waiting for MISSION_START, or
a takeoff still in the arming delay) disarms after ``disarm_delay_s``
(ArduCopter's ``Copter::auto_disarm_check`` with DISARM_DELAY, 10 s by
default; PX4's COM_DISARM_PRFLT) with an :class:`AutoDisarmed` event; 0
turns it off. So an ArduCopter with DISARM_DELAY 2 s or less never gets off
the ground (the real one neither).

Geofence (:class:`FenceModel`, ArduCopter's ``AC_Fence`` as far as a mission
needs it): while armed and airborne, :func:`step` checks the fence every
:data:`FENCE_CHECK_S` of simulated time (the step is cut there, so a fast
vehicle is caught within a metre or two of the line, as ArduCopter's 10 Hz
check would); a *new* breach (max altitude, circle, an inclusion polygon
left or an exclusion one entered) sends the STATUSTEXT ArduCopter sends
(NOTICE "Polygon fence breached", "Max Alt and Polygon fences breached"...)
and, unless FENCE_ACTION is 0 (report only), switches to RTL, or to LAND
when the vehicle is more than :data:`FENCE_GIVE_UP_M` outside. RTL then
flies home no higher than the ceiling minus FENCE_MARGIN (ArduCopter's
ModeRTL caps its return altitude so).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import TypeAlias

import numpy as np

from planner.geo import LocalFrame
from planner.types import MissionItem
from sitl.battery import BatteryModel
from sitl.modes import Mode

__all__ = [
    "Activity",
    "Climb",
    "Event",
    "FenceBreach",
    "FenceModel",
    "FlightParams",
    "FlightPlan",
    "Goto",
    "Hold",
    "HoverSample",
    "ItemReached",
    "Land",
    "LandDisarmed",
    "Landed",
    "MissionComplete",
    "PlanItem",
    "Spool",
    "Text",
    "VehicleState",
    "arm",
    "begin_mission",
    "disarm",
    "distance_to_edges",
    "fence_breaches",
    "fence_names",
    "inside_polygon",
    "landing_s",
    "power_w",
    "prepare_plan",
    "resume_seq",
    "set_current",
    "set_mode",
    "step",
    "takeoff",
]

Vec3: TypeAlias = tuple[float, float, float]

# MAV_CMD values the flight model executes.
CMD_NAV_WAYPOINT = 16
CMD_NAV_LOITER_UNLIM = 17
CMD_NAV_LOITER_TIME = 19
CMD_NAV_RETURN_TO_LAUNCH = 20
CMD_NAV_LAND = 21
CMD_NAV_TAKEOFF = 22
CMD_NAV_DELAY = 93
CMD_DO_CHANGE_SPEED = 178

_POSITIONAL = {
    CMD_NAV_WAYPOINT,
    CMD_NAV_LOITER_UNLIM,
    CMD_NAV_LOITER_TIME,
    CMD_NAV_LAND,
    CMD_NAV_TAKEOFF,
}
FENCE_ALT_MAX = 1
FENCE_CIRCLE = 2
FENCE_POLYGON = 4
FENCE_CHECK_S = 0.1
"""How often (simulated seconds) the fence is checked in flight."""
FENCE_GIVE_UP_M = 100.0
"""AC_FENCE_GIVE_UP_DISTANCE: further outside than this, a breach lands."""
_FENCE_NAMES = (
    (FENCE_ALT_MAX, "Max Alt"),
    (FENCE_CIRCLE, "Circle"),
    (FENCE_POLYGON, "Polygon"),
)
_FENCE_TOL_M = 1e-6  # a leg flown at the ceiling itself is not over it
_EPS = 1e-9
_FAILSAFE_TOL_J = 1e-6
_MAX_ZERO_TIME_ADVANCES = 10_000


@dataclass(frozen=True, slots=True, kw_only=True)
class FlightParams:
    """Performance and behaviour of the simulated copter."""

    cruise_speed_m_s: float = 10.0
    climb_speed_m_s: float = 5.0
    descent_speed_m_s: float = 3.0
    acceptance_radius_m: float = 2.0
    takeoff_alt_m: float = 10.0
    rtl_alt_m: float = 15.0
    rtl_loiter_s: float = 5.0
    """ArduCopter's RTL_LOIT_TIME: the hover over home before the landing."""
    land_speed_m_s: float = 0.5
    """ArduCopter's LAND_SPEED: the last part of a landing, below
    :attr:`land_alt_low_m` (above it the descent speed, WPNAV_SPEED_DN)."""
    land_alt_low_m: float = 10.0
    """ArduCopter's LAND_ALT_LOW."""
    rssi_hz: float = 5.0
    spool_up_s: float = 1.0
    disarm_delay_s: float = 10.0
    """ArduCopter's DISARM_DELAY (PX4's COM_DISARM_PRFLT): armed and idle on
    the ground this long, the vehicle disarms (0: never)."""
    arming_delay_s: float = 0.0
    """Motors still after arming: a takeoff's spool-up starts no earlier
    (ArduCopter: ARM_DELAY_MS, 2 s, which its flavour sets)."""
    landed_armed_s: float = 0.0
    """How long a vehicle stays armed after a touchdown: 0 disarms at
    touchdown (ArduCopter); PX4 waits COM_DISARM_LAND (2 s), and never
    disarms (inf) when that is 0 or less."""
    land_alt_high_m: float = 0.0
    """PX4's landing slows linearly from :attr:`descent_speed_m_s` here to
    :attr:`land_speed_m_s` at :attr:`land_alt_low_m` (here: MPC_LAND_ALT1,
    or lower when MPC_Z_V_AUTO_DN caps the descent). Not above
    ``land_alt_low_m`` (the default): one step there, as ArduCopter lands."""
    takeoff_speed_m_s: float | None = None
    """PX4's MPC_TKO_SPEED: a takeoff climbs this fast below
    :attr:`takeoff_slow_m`, at :attr:`climb_speed_m_s` above (None: one
    speed, as ArduCopter climbs)."""
    takeoff_slow_m: float = 0.0
    """Where a PX4 takeoff speeds up (MPC_LAND_ALT1)."""
    rtl_speed_m_s: float = 0.0
    """RTL's speed home (ArduCopter's RTL_SPEED); 0: the cruise speed. An RTL
    drops a mission's DO_CHANGE_SPEED (both autopilots reset it)."""
    rtl_climb_min_m: float = 0.0
    """ArduCopter's RTL_CLIMB_MIN: an RTL climbs at least this much first."""
    rtl_final_alt_m: float = 0.0
    """ArduCopter's RTL_ALT_FINAL: an RTL ends hovering this high (0: lands)."""
    rtl_descend_alt_m: float = math.inf
    """PX4's RTL_DESCEND_ALT: with a loiter over home (RTL_LAND_DELAY not 0)
    it descends to this height first (never climbs to it); inf: it loiters
    at the height it came home at, as ArduCopter does."""
    rtl_cone_slope: float = 0.0
    """ArduCopter's RTL_CONE_SLOPE (off below 0.5): near home an RTL climbs
    no higher than this many metres per metre of its way home."""
    rtl_cone_deg: float = 0.0
    """PX4's RTL_CONE_ANG (0: off): near home an RTL climbs less, to the
    cone's height over its distance (out to :attr:`rtl_min_dist_m`), at
    least twice the acceptance radius."""
    rtl_min_dist_m: float = 0.0
    """PX4's RTL_MIN_DIST: the cone's reach."""
    nav_acc_rad_m: float | None = None
    """PX4's NAV_ACC_RAD: a waypoint's hold starts once the vehicle is within
    its acceptance radius (param2, or this when param2 is 0), still flying
    in, so it hovers at the point for the rest of the hold only (PX4's
    ``MissionBlock``); it is also the radius of PX4's RTL cone. None: the
    hold starts at the waypoint, as ArduCopter's does."""
    rtl_item_is_mode: bool = False
    """PX4: a mission's RETURN_TO_LAUNCH item switches the vehicle to its
    RTL mode (commander's "switch to RTL which ends the mission"): the item
    is never reported reached, and the mission never finishes."""
    battery: BatteryModel = field(default_factory=BatteryModel)

    def __post_init__(self) -> None:
        for name in (
            "cruise_speed_m_s",
            "climb_speed_m_s",
            "descent_speed_m_s",
            "land_speed_m_s",
            "rssi_hz",
        ):
            value = getattr(self, name)
            if not math.isfinite(value) or value <= 0:
                raise ValueError(f"{name} must be a finite number > 0")
        for name in (
            "acceptance_radius_m",
            "takeoff_alt_m",
            "rtl_alt_m",
            "land_alt_low_m",
            "land_alt_high_m",
            "takeoff_slow_m",
            "spool_up_s",
            "disarm_delay_s",
            "arming_delay_s",
            "rtl_speed_m_s",
            "rtl_climb_min_m",
            "rtl_final_alt_m",
            "rtl_cone_slope",
            "rtl_cone_deg",
            "rtl_min_dist_m",
        ):
            value = getattr(self, name)
            if not math.isfinite(value) or value < 0:
                raise ValueError(f"{name} must be a finite number >= 0")
        for name, inf in (
            ("landed_armed_s", "never"),
            ("rtl_loiter_s", "without end"),
            ("rtl_descend_alt_m", "none"),
        ):
            if not getattr(self, name) >= 0:
                raise ValueError(f"{name} must be a number >= 0 (inf: {inf})")
        if self.nav_acc_rad_m is not None and not (
            math.isfinite(self.nav_acc_rad_m) and self.nav_acc_rad_m > 0
        ):
            raise ValueError("nav_acc_rad_m must be a finite number > 0")
        if self.takeoff_speed_m_s is not None and not (
            math.isfinite(self.takeoff_speed_m_s) and self.takeoff_speed_m_s > 0
        ):
            raise ValueError("takeoff_speed_m_s must be a finite number > 0")


@dataclass(frozen=True, slots=True, kw_only=True)
class PlanItem:
    """A mission item resolved into the local frame.

    ``en_m`` is the (east, north) target or None for "here" (lat = lon = 0 or a
    non-positional command); ``alt_m`` is the target height above home or None
    for "keep the current height".
    """

    seq: int
    command: int
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    en_m: tuple[float, float] | None = None
    alt_m: float | None = None


@dataclass(frozen=True, slots=True, kw_only=True)
class FlightPlan:
    """The mission as flown: items by seq, and where a (re)start begins."""

    items: tuple[PlanItem, ...] = ()
    first_seq: int = 0

    @property
    def has_items(self) -> bool:
        return len(self.items) > self.first_seq


@dataclass(frozen=True, slots=True, kw_only=True)
class FenceModel:
    """The enabled fence in the local frame (metres around home).

    ``types`` is the FENCE_TYPE bitmask of what is checked (1 max altitude,
    2 circle of ``radius_m`` around home, 4 the stored polygons and circles);
    ``action`` FENCE_ACTION (0 report only); ``margin_m`` FENCE_MARGIN.
    """

    types: int = 0
    alt_max_m: float = 100.0
    radius_m: float = 300.0
    margin_m: float = 2.0
    action: int = 1
    inclusion: tuple[tuple[tuple[float, float], ...], ...] = ()
    exclusion: tuple[tuple[tuple[float, float], ...], ...] = ()
    inclusion_circles: tuple[tuple[float, float, float], ...] = ()
    exclusion_circles: tuple[tuple[float, float, float], ...] = ()

    @property
    def rtl_ceiling_m(self) -> float | None:
        """The highest RTL returns at, with the altitude fence on."""
        if self.types & FENCE_ALT_MAX:
            return max(self.alt_max_m - self.margin_m, 0.0)
        return None


def inside_polygon(poly: Sequence[tuple[float, float]], e: float, n: float) -> bool:
    """Whether (``e``, ``n``) is inside ``poly`` (even-odd rule, metres ENU)."""
    inside = False
    j = len(poly) - 1
    for i in range(len(poly)):
        (ei, ni), (ej, nj) = poly[i], poly[j]
        if (ni > n) != (nj > n) and e < (ej - ei) * (n - ni) / (nj - ni) + ei:
            inside = not inside
        j = i
    return inside


def distance_to_edges(poly: Sequence[tuple[float, float]], e: float, n: float) -> float:
    """Metres from (``e``, ``n``) to the nearest edge of ``poly``."""
    best = math.inf
    for i in range(len(poly)):
        (ax, ay), (bx, by) = poly[i - 1], poly[i]
        dx, dy = bx - ax, by - ay
        seg = dx * dx + dy * dy
        t = (
            0.0
            if seg == 0
            else max(0.0, min(1.0, ((e - ax) * dx + (n - ay) * dy) / seg))
        )
        best = min(best, math.hypot(e - (ax + t * dx), n - (ay + t * dy)))
    return best


def fence_breaches(fence: FenceModel, pos_enu: Vec3) -> tuple[int, float]:
    """(the FENCE_TYPE bits breached at ``pos_enu``, the distance outside m)."""
    e, n, u = pos_enu
    bits, dist = 0, 0.0
    if fence.types & FENCE_ALT_MAX and u > fence.alt_max_m + _FENCE_TOL_M:
        bits |= FENCE_ALT_MAX
        dist = max(dist, u - fence.alt_max_m)
    if fence.types & FENCE_CIRCLE and math.hypot(e, n) > fence.radius_m:
        bits |= FENCE_CIRCLE
        dist = max(dist, math.hypot(e, n) - fence.radius_m)
    if fence.types & FENCE_POLYGON:
        out = 0.0
        hit = False
        for poly in fence.inclusion:
            if len(poly) >= 3 and not inside_polygon(poly, e, n):
                hit, out = True, max(out, distance_to_edges(poly, e, n))
        for poly in fence.exclusion:
            if len(poly) >= 3 and inside_polygon(poly, e, n):
                hit, out = True, max(out, distance_to_edges(poly, e, n))
        for ce, cn, r in fence.inclusion_circles:
            if math.hypot(e - ce, n - cn) > r:
                hit, out = True, max(out, math.hypot(e - ce, n - cn) - r)
        for ce, cn, r in fence.exclusion_circles:
            if math.hypot(e - ce, n - cn) < r:
                hit, out = True, max(out, r - math.hypot(e - ce, n - cn))
        if hit:
            bits |= FENCE_POLYGON
            dist = max(dist, out)
    return bits, dist


def fence_names(bits: int) -> str:
    """ArduPilot's words for ``bits`` (AC_Fence::get_fence_names): "Max Alt
    and Polygon fences"."""
    names = [name for bit, name in _FENCE_NAMES if bits & bit]
    if not names:
        return ""
    text = names[0] if len(names) == 1 else ", ".join(names[:-1]) + " and " + names[-1]
    return text + (" fences" if len(names) > 1 else " fence")


# Activities: the queue of what the vehicle does next.


@dataclass(frozen=True, slots=True, kw_only=True)
class Spool:
    """Motors spooling up on the ground before a takeoff (no energy, still landed)."""

    duration_s: float
    end_s: float | None = None


@dataclass(frozen=True, slots=True, kw_only=True)
class Climb:
    """Vertical move to ``target_u_m``; completing it reaches ``reach_seq``.

    ``takeoff`` marks a climb from the ground (MAV_LANDED_STATE_TAKEOFF).
    """

    target_u_m: float
    reach_seq: int | None = None
    takeoff: bool = False


@dataclass(frozen=True, slots=True, kw_only=True)
class Goto:
    """Straight-line move to ``target_enu``; ``reach_seq`` is reported once."""

    target_enu: Vec3
    reach_seq: int | None = None
    reached_sent: bool = False


@dataclass(frozen=True, slots=True, kw_only=True)
class Hold:
    """Hover in place for ``duration_s`` (inf = until told otherwise).

    ``rssi`` marks a measurement hover: the payload samples at ``rssi_hz``.
    ``end_s``/``next_sample_s`` are set when the hold starts.
    """

    duration_s: float
    seq: int | None = None
    rssi: bool = False
    reach_seq: int | None = None
    end_s: float | None = None
    next_sample_s: float | None = None


@dataclass(frozen=True, slots=True, kw_only=True)
class Land:
    """Descend to the ground here, then disarm."""

    reach_seq: int | None = None


Activity: TypeAlias = Spool | Climb | Goto | Hold | Land


# Events returned by step() and the command functions.


@dataclass(frozen=True, slots=True, kw_only=True)
class ItemReached:
    seq: int
    time_s: float


@dataclass(frozen=True, slots=True, kw_only=True)
class CurrentChanged:
    """The current item is now ``seq``; ``command`` (its MAV_CMD) when the
    item was started, None when it was only made current (not running)."""

    seq: int
    time_s: float
    command: int | None = None


@dataclass(frozen=True, slots=True, kw_only=True)
class HoverSample:
    """The payload takes one sample per beacon here (measurement hovers only)."""

    seq: int
    time_s: float
    pos_enu: Vec3


@dataclass(frozen=True, slots=True, kw_only=True)
class Landed:
    """Touched down; ``disarmed`` at once, or :attr:`FlightParams.landed_armed_s`
    later (:class:`LandDisarmed`). Each autopilot says so in its own words."""

    time_s: float
    disarmed: bool = True


@dataclass(frozen=True, slots=True, kw_only=True)
class LandDisarmed:
    """Disarmed :attr:`FlightParams.landed_armed_s` after a touchdown."""

    time_s: float


@dataclass(frozen=True, slots=True, kw_only=True)
class AutoDisarmed:
    """Disarmed on the ground after :attr:`FlightParams.disarm_delay_s` idle."""

    time_s: float


@dataclass(frozen=True, slots=True, kw_only=True)
class MissionComplete:
    """The mission ran past its last item."""

    time_s: float


@dataclass(frozen=True, slots=True, kw_only=True)
class FenceBreach:
    """The fence was breached (``bits`` newly, FENCE_TYPE bits) ``distance_m``
    outside; ``action`` the mode it switched to (None: report only)."""

    time_s: float
    bits: int
    distance_m: float
    action: Mode | None


@dataclass(frozen=True, slots=True, kw_only=True)
class Text:
    """Something a pilot should read (sent as STATUSTEXT). Severity per MAV_SEVERITY."""

    severity: int
    text: str


Event: TypeAlias = (
    ItemReached
    | CurrentChanged
    | HoverSample
    | Landed
    | LandDisarmed
    | AutoDisarmed
    | MissionComplete
    | FenceBreach
    | Text
)

SEVERITY_CRITICAL = 2
SEVERITY_WARNING = 4
SEVERITY_NOTICE = 5
SEVERITY_INFO = 6


@dataclass(frozen=True, slots=True, kw_only=True)
class VehicleState:
    """Everything that changes during a flight."""

    time_s: float = 0.0
    pos_enu: Vec3 = (0.0, 0.0, 0.0)
    vel_enu_m_s: Vec3 = (0.0, 0.0, 0.0)
    armed: bool = False
    landed: bool = True
    mode: Mode = Mode.MANUAL
    queue: tuple[Activity, ...] = ()
    current_seq: int = 0
    mission_running: bool = False
    mission_complete: bool = False
    speed_m_s: float | None = None  # DO_CHANGE_SPEED override of cruise speed
    consumed_j: float = 0.0
    horizontal_m: float = 0.0
    hover_s: float = 0.0
    fence_breached: int = 0
    """The FENCE_TYPE bits breached at the last check."""
    rtl_ceiling_m: float | None = None
    """RTL returns no higher than this (the altitude fence's, when on)."""
    idle_since_s: float | None = None
    """Since when it sits armed on the ground with nothing to do (None: it
    does not): the auto-disarm's timer."""
    armed_s: float | None = None
    """When it armed (None: disarmed): the arming delay counts from here."""
    landed_disarm_s: float | None = None
    """When the disarm after its touchdown falls due (None: none pending)."""


def prepare_plan(
    items: tuple[MissionItem, ...],
    *,
    frame: LocalFrame,
    home_alt_m: float,
    first_seq: int,
) -> FlightPlan:
    """Resolve mission items (degE7, frames) into local ENU targets.

    Frames 0/5 (AMSL) become height above home by subtracting ``home_alt_m``;
    3/6 (relative) and 10/11 (terrain, flat here) are taken as they are.
    """
    if not items:
        return FlightPlan(items=(), first_seq=first_seq)
    latlon = np.array(
        [[it.x_e7 / 1e7, it.y_e7 / 1e7, home_alt_m] for it in items], dtype=np.float64
    )
    enu = frame.to_enu(latlon)
    out = []
    for it, row in zip(items, enu, strict=True):
        en: tuple[float, float] | None = None
        alt: float | None = None
        if it.command in _POSITIONAL and it.frame != 2:
            if it.x_e7 != 0 or it.y_e7 != 0:
                en = (float(row[0]), float(row[1]))
            alt = it.z_m - home_alt_m if it.frame in (0, 5) else it.z_m
            if alt == 0.0 and it.command != CMD_NAV_LAND:
                alt = None  # ArduPilot: altitude 0 = keep the current height
        out.append(
            PlanItem(
                seq=it.seq,
                command=it.command,
                param1=it.param1,
                param2=it.param2,
                param3=it.param3,
                param4=it.param4,
                en_m=en,
                alt_m=alt,
            )
        )
    return FlightPlan(items=tuple(out), first_seq=first_seq)


# Commands: pure transitions, each returning (state, events).


def arm(state: VehicleState) -> VehicleState:
    """Arm (the caller checks the preconditions). Arming in AUTO starts the mission."""
    return replace(state, armed=True, armed_s=state.time_s, idle_since_s=None)


def disarm(state: VehicleState) -> VehicleState:
    return replace(
        state,
        armed=False,
        queue=(),
        mission_running=False,
        vel_enu_m_s=(0.0, 0.0, 0.0),
        idle_since_s=None,
        armed_s=None,
        landed_disarm_s=None,
    )


def takeoff(
    state: VehicleState, *, alt_m: float | None, params: FlightParams
) -> VehicleState:
    """Climb straight up to ``alt_m`` (None = ``takeoff_alt_m``) and hover."""
    target = params.takeoff_alt_m if alt_m is None or alt_m <= 0 else alt_m
    climb = Climb(target_u_m=max(target, state.pos_enu[2]), takeoff=state.landed)
    return replace(
        state, queue=_lift_off(state, (climb,), params), mission_running=False
    )


def _lift_off(
    state: VehicleState, queue: tuple[Activity, ...], params: FlightParams
) -> tuple[Activity, ...]:
    """``queue`` preceded by a spool-up when it climbs away from the ground."""
    delayed = params.spool_up_s > 0 or params.arming_delay_s > 0
    if state.landed and queue and isinstance(queue[0], Climb) and delayed:
        return (Spool(duration_s=params.spool_up_s), *queue)
    return queue


def _motors_live_s(state: VehicleState, params: FlightParams) -> float:
    """When the arming delay ends (its motors may spin from then on)."""
    if state.armed_s is None:
        return state.time_s
    return state.armed_s + params.arming_delay_s


def _idle(state: VehicleState, params: FlightParams) -> bool:
    """Armed on the ground with nothing to do, or a spool-up still waiting
    for the arming delay: what the auto-disarm counts."""
    if not (state.armed and state.landed):
        return False
    if not state.queue:
        return True
    head = state.queue[0]
    waiting = state.time_s < _motors_live_s(state, params) - _EPS
    return isinstance(head, Spool) and head.end_s is None and waiting


def set_mode(
    state: VehicleState,
    mode: Mode,
    *,
    plan: FlightPlan,
    params: FlightParams,
    lift_off: bool = True,
) -> tuple[VehicleState, list[Event]]:
    """Switch mode. AUTO while armed starts or resumes the mission; on the
    ground only with ``lift_off`` (PX4). ArduCopter's takeoff waits for
    ``auto_armed``, which MISSION_START (or a raised throttle) sets, so an
    ArduPilot vehicle armed in AUTO on the ground waits for MISSION_START."""
    events: list[Event] = []
    if mode is Mode.AUTO:
        state = replace(state, mode=mode)
        if state.armed and not state.mission_running and (lift_off or not state.landed):
            return begin_mission(state, plan=plan, first=None, params=params)
        return state, events
    state = replace(state, mode=mode, mission_running=False)
    if state.landed:
        return replace(state, queue=()), events
    if mode is Mode.RTL:
        return _start_rtl(state, None, params), events
    if mode is Mode.LAND:
        return replace(state, queue=(Land(),)), events
    if mode is Mode.TAKEOFF:
        return state, events
    return replace(state, queue=()), events  # GUIDED, HOLD, MANUAL: hover here


def resume_seq(state: VehicleState, plan: FlightPlan) -> int:
    """The item a mission starts at: the current one, or the first when the
    mission is complete or was never started."""
    if (
        state.mission_complete
        or state.current_seq < plan.first_seq
        or state.current_seq >= len(plan.items)
    ):
        return plan.first_seq
    return state.current_seq


def begin_mission(
    state: VehicleState,
    *,
    plan: FlightPlan,
    first: int | None,
    params: FlightParams,
) -> tuple[VehicleState, list[Event]]:
    """Start the mission at ``first`` (None = :func:`resume_seq`)."""
    if first is None or first < plan.first_seq:
        first = resume_seq(state, plan)
    state = replace(state, mode=Mode.AUTO, mission_running=True, mission_complete=False)
    return _begin_item(state, plan, first, params)


def set_current(
    state: VehicleState, seq: int, *, plan: FlightPlan, params: FlightParams
) -> tuple[VehicleState, list[Event]]:
    """MISSION_SET_CURRENT / DO_SET_MISSION_CURRENT: jump to ``seq``."""
    if state.mission_running:
        return _begin_item(state, plan, seq, params)
    return replace(state, current_seq=seq, mission_complete=False), [
        CurrentChanged(seq=seq, time_s=state.time_s)
    ]


def return_alt_m(state: VehicleState, params: FlightParams) -> float:
    """The height an RTL from here goes home at: the return height
    (ArduCopter's RTL_ALT, PX4's RTL_RETURN_ALT), or RTL_CLIMB_MIN more than
    now, lowered near home by the autopilot's cone, never below the height
    it is at, and capped by the altitude fence (ArduCopter's
    ``compute_return_target``, PX4's return-altitude computation)."""
    e, n, u = state.pos_enu
    d = math.hypot(e, n)
    least = u + params.rtl_climb_min_m
    alt = max(params.rtl_alt_m, least)
    if params.rtl_cone_slope >= 0.5:
        alt = min(alt, max(d * params.rtl_cone_slope, least))
    if params.rtl_cone_deg > 0:
        acc = params.nav_acc_rad_m or params.acceptance_radius_m
        if d <= acc:
            cone = 2.0 * d
        elif d <= params.rtl_min_dist_m:
            half = math.radians(min(max(params.rtl_cone_deg, 1.0), 89.0))
            cone = max(min(d / math.tan(half), params.rtl_alt_m), 2.0 * acc)
        else:
            cone = params.rtl_alt_m
        alt = min(alt, cone)
    alt = max(alt, u)
    if state.rtl_ceiling_m is not None:
        alt = min(alt, state.rtl_ceiling_m)
    return alt


def _start_rtl(
    state: VehicleState, seq: int | None, params: FlightParams
) -> VehicleState:
    """An RTL from here: up to :func:`return_alt_m`, straight home, the
    loiter (PX4: after descending to RTL_DESCEND_ALT), then the landing, or
    ArduCopter's RTL_ALT_FINAL hover. Both autopilots fly it at their own
    RTL speed, dropping a mission's DO_CHANGE_SPEED."""
    alt = return_alt_m(state, params)
    queue: list[Activity] = [Climb(target_u_m=alt), Goto(target_enu=(0.0, 0.0, alt))]
    if params.rtl_loiter_s > 0:
        low = min(params.rtl_descend_alt_m, alt)
        if low < alt - _EPS:
            queue.append(Climb(target_u_m=low))
        queue.append(Hold(duration_s=params.rtl_loiter_s))
    if params.rtl_final_alt_m > 0:
        queue += [
            Climb(target_u_m=params.rtl_final_alt_m, reach_seq=seq),
            Hold(duration_s=math.inf),
        ]
    else:
        queue.append(Land(reach_seq=seq))
    speed = params.rtl_speed_m_s if params.rtl_speed_m_s > 0 else None
    return replace(state, queue=tuple(queue), speed_m_s=speed)


def _goto_s(
    state: VehicleState, start: Vec3, target: Vec3, params: FlightParams
) -> tuple[float, float]:
    """A straight flight from ``start`` to ``target``: (its time, its
    horizontal length); the slower of the horizontal and the vertical part."""
    dh = math.hypot(target[0] - start[0], target[1] - start[1])
    du = target[2] - start[2]
    vrate = params.climb_speed_m_s if du > 0 else params.descent_speed_m_s
    return max(dh / _speed(state, params), abs(du) / vrate), dh


def _inside_s(
    state: VehicleState,
    start: Vec3,
    target: Vec3,
    radius_m: float,
    params: FlightParams,
) -> float:
    """How long the straight flight from ``start`` to ``target`` is within
    ``radius_m`` of it (horizontally, as PX4 accepts a waypoint)."""
    need, dh = _goto_s(state, start, target, params)
    return need if dh <= radius_m else need * radius_m / dh


def _target(state: VehicleState, item: PlanItem) -> Vec3:
    e, n = item.en_m if item.en_m is not None else state.pos_enu[:2]
    u = item.alt_m if item.alt_m is not None else state.pos_enu[2]
    return (e, n, u)


def _begin_item(
    state: VehicleState, plan: FlightPlan, seq: int, params: FlightParams
) -> tuple[VehicleState, list[Event]]:
    t = state.time_s
    if seq >= len(plan.items):
        state = replace(
            state,
            queue=(),
            current_seq=max(len(plan.items) - 1, plan.first_seq, 0),
            mission_running=False,
            mission_complete=True,
        )
        return state, [MissionComplete(time_s=t)]
    item = plan.items[seq]
    events: list[Event] = [CurrentChanged(seq=seq, time_s=t, command=item.command)]
    state = replace(state, current_seq=seq)
    cmd = item.command
    queue: tuple[Activity, ...] = ()
    climb_first: tuple[Activity, ...] = ()
    if cmd == CMD_NAV_TAKEOFF:
        alt = item.alt_m if item.alt_m is not None else params.takeoff_alt_m
        if state.landed or state.pos_enu[2] < alt - _EPS:
            queue = (
                Climb(
                    target_u_m=max(alt, state.pos_enu[2]),
                    reach_seq=seq,
                    takeoff=state.landed,
                ),
            )
        else:
            events.append(ItemReached(seq=seq, time_s=t))
    elif cmd in (CMD_NAV_WAYPOINT, CMD_NAV_LOITER_TIME, CMD_NAV_LOITER_UNLIM):
        target = _target(state, item)
        start = state.pos_enu
        if state.landed:
            lift = target[2] if target[2] > 0 else params.takeoff_alt_m
            target = (target[0], target[1], lift)
            climb_first = (Climb(target_u_m=lift, takeoff=True),)
            start = (start[0], start[1], lift)  # the leg starts after the climb
        hold_s = math.inf if cmd == CMD_NAV_LOITER_UNLIM else item.param1
        if cmd == CMD_NAV_WAYPOINT and params.nav_acc_rad_m is not None:
            # PX4: the hold began at its acceptance radius, on the way in
            radius = item.param2 if item.param2 > 0 else params.nav_acc_rad_m
            inside = _inside_s(state, start, target, radius, params)
            hold_s = max(hold_s - inside, 0.0)
        # ArduCopter reports an item reached when it is done (verify_nav_wp:
        # "Reached command #N" and MISSION_ITEM_REACHED once the hold time has
        # run out), so a hold's report comes at its end, not on arrival.
        if (math.isfinite(hold_s) and hold_s > 0) or math.isinf(hold_s):
            queue = (
                *climb_first,
                Goto(target_enu=target),
                Hold(
                    duration_s=hold_s,
                    seq=seq,
                    rssi=cmd == CMD_NAV_WAYPOINT,
                    reach_seq=seq,
                ),
            )
        else:
            queue = (*climb_first, Goto(target_enu=target, reach_seq=seq))
    elif cmd == CMD_NAV_DELAY:
        if item.param1 >= 0:
            queue = (Hold(duration_s=item.param1, seq=seq),)
        else:
            events.append(
                Text(
                    severity=SEVERITY_WARNING,
                    text=f"NAV_DELAY seq {seq}: time-of-day form not simulated",
                )
            )
    elif cmd == CMD_DO_CHANGE_SPEED:
        if item.param2 > 0:
            state = replace(state, speed_m_s=item.param2)
        elif item.param2 == -2:
            state = replace(state, speed_m_s=None)
    elif cmd == CMD_NAV_RETURN_TO_LAUNCH:
        if not state.landed and params.rtl_item_is_mode:
            state = replace(state, mode=Mode.RTL, mission_running=False)
            state = _start_rtl(state, None, params)
        elif not state.landed:
            state = _start_rtl(state, seq, params)
        queue = state.queue if not state.landed else ()
    elif cmd == CMD_NAV_LAND:
        if state.landed:
            events.append(ItemReached(seq=seq, time_s=t))
        else:
            here = state.pos_enu
            if item.en_m is not None:
                queue = (
                    Goto(target_enu=(item.en_m[0], item.en_m[1], here[2])),
                    Land(reach_seq=seq),
                )
            else:
                queue = (Land(reach_seq=seq),)
    else:
        events.append(
            Text(
                severity=SEVERITY_WARNING,
                text=f"Skipping seq {seq}: command {cmd} not simulated",
            )
        )
    return replace(state, queue=_lift_off(state, queue, params)), events


def step(
    state: VehicleState,
    *,
    plan: FlightPlan,
    dt_s: float,
    params: FlightParams,
    fence: FenceModel | None = None,
) -> tuple[VehicleState, list[Event]]:
    """Advance ``dt_s`` simulated seconds; events carry exact times. With a
    ``fence`` whose ``types`` are set, it is checked every
    :data:`FENCE_CHECK_S` while armed and airborne."""
    events: list[Event] = []
    t_end = state.time_s + dt_s
    zero_time = 0
    watch = fence is not None and fence.types != 0
    while t_end - state.time_s > _EPS:
        before = state.time_s
        until = t_end
        if watch and state.armed and not state.landed:
            until = min(t_end, state.time_s + FENCE_CHECK_S)
        state, evs = _advance(state, plan, until, params)
        if state.idle_since_s is not None and not _idle(state, params):
            state = replace(state, idle_since_s=None)  # a takeoff began
        if state.landed_disarm_s is not None and not _idle(state, params):
            state = replace(state, landed_disarm_s=None)  # off again
        events.extend(evs)
        state, events = _battery_failsafe(state, plan, params, events)
        if watch and fence is not None and state.time_s >= until - _EPS:
            state, events = _fence_check(state, plan, params, fence, events)
        if state.time_s <= before:
            zero_time += 1
            if zero_time > _MAX_ZERO_TIME_ADVANCES:  # a loop in the plan
                break
    return replace(state, time_s=t_end), events


def _fence_check(
    state: VehicleState,
    plan: FlightPlan,
    params: FlightParams,
    fence: FenceModel,
    events: list[Event],
) -> tuple[VehicleState, list[Event]]:
    """Copter::fence_check: act on a new breach while armed and flying."""
    bits, distance = fence_breaches(fence, state.pos_enu)
    new = bits & ~state.fence_breached
    state = replace(state, fence_breached=bits)
    if not new or not state.armed or state.landed:
        return state, events
    events.append(Text(severity=SEVERITY_NOTICE, text=f"{fence_names(new)} breached"))
    action: Mode | None = None
    if fence.action != 0:
        action = Mode.LAND if distance > FENCE_GIVE_UP_M else Mode.RTL
        if state.mode is not action and state.mode is not Mode.LAND:
            state, evs = set_mode(state, action, plan=plan, params=params)
            events.extend(evs)
        else:
            action = state.mode
    events.append(
        FenceBreach(time_s=state.time_s, bits=new, distance_m=distance, action=action)
    )
    return state, events


def _returning(state: VehicleState) -> bool:
    return state.mode in (Mode.RTL, Mode.LAND) or any(
        isinstance(a, Land) for a in state.queue
    )


def _margin_j(
    state: VehicleState,
    params: FlightParams,
    *,
    consumed_j: float,
    e: float,
    n: float,
    u: float,
) -> float:
    """Energy left above what the failsafe needs: the flight home, the loiter
    and the landing (hover power) and the reserve (or, once returning, just
    above empty)."""
    b = params.battery
    left = b.capacity_j - consumed_j
    if _returning(state):
        return left
    # a loiter without end (PX4's RTL_LAND_DELAY < 0) budgets none
    loiter_s = params.rtl_loiter_s if math.isfinite(params.rtl_loiter_s) else 0.0
    descent_j = b.hover_j_per_s * (loiter_s + landing_s(u, params))
    return left - b.move_j_per_m * math.hypot(e, n) - descent_j - b.reserve_j


def _band(params: FlightParams) -> tuple[float, float, float] | None:
    """PX4's slowing band of a landing: (bottom, top, speed gain per metre),
    the speed ``land_speed + gain * (u - bottom)`` inside; None: a step."""
    low, high = params.land_alt_low_m, params.land_alt_high_m
    gain = (params.descent_speed_m_s - params.land_speed_m_s) / (high - low or 1.0)
    if high <= low + _EPS or gain <= 0:
        return None
    return low, high, gain


def landing_s(height_m: float, params: FlightParams) -> float:
    """How long a landing from ``height_m`` takes: the descent speed down to
    LAND_ALT_LOW (PX4: to MPC_LAND_ALT1, then slowing linearly to
    MPC_LAND_ALT2), LAND_SPEED below it."""
    u = max(height_m, 0.0)
    band = _band(params)
    if band is None:
        low = min(u, params.land_alt_low_m)
        return (u - low) / params.descent_speed_m_s + low / params.land_speed_m_s
    bottom, top, gain = band
    ls = params.land_speed_m_s
    above = max(u - top, 0.0) / params.descent_speed_m_s
    inside = min(max(u - bottom, 0.0), top - bottom)
    return above + math.log1p(gain * inside / ls) / gain + min(u, bottom) / ls


def _goto_cut(
    state: VehicleState,
    params: FlightParams,
    de: float,
    dn: float,
    dh: float,
    frac: float,
    du: float = 0.0,
) -> float:
    """The largest fraction <= ``frac`` of this leg before the failsafe point,
    so that RTL / landing starts exactly where the battery says it must."""
    e0, n0, u0 = state.pos_enu
    e_mo = params.battery.move_j_per_m

    def g(f: float) -> float:
        return _margin_j(
            state,
            params,
            consumed_j=state.consumed_j + e_mo * dh * f,
            e=e0 + de * f,
            n=n0 + dn * f,
            u=u0 + du * f,
        )

    if state.landed or g(0.0) <= _FAILSAFE_TOL_J or g(frac) >= 0.0:
        return frac
    lo, hi = 0.0, frac  # g(lo) > 0 > g(hi); g is concave along a straight leg
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if g(mid) > 0.0:
            lo = mid
        else:
            hi = mid
    return hi


def _hover_cut(state: VehicleState, params: FlightParams, seconds: float) -> float:
    rate = params.battery.hover_j_per_s
    if state.landed or rate <= 0:
        return seconds
    e, n, u = state.pos_enu
    m0 = _margin_j(state, params, consumed_j=state.consumed_j, e=e, n=n, u=u)
    if m0 <= _FAILSAFE_TOL_J or m0 - rate * seconds >= 0.0:
        return seconds
    return m0 / rate


def _speed(state: VehicleState, params: FlightParams) -> float:
    return state.speed_m_s if state.speed_m_s is not None else params.cruise_speed_m_s


def _charge(
    state: VehicleState, params: FlightParams, *, horizontal_m: float, hover_s: float
) -> VehicleState:
    return replace(
        state,
        consumed_j=state.consumed_j
        + params.battery.cost_j(horizontal_m=horizontal_m, hover_s=hover_s),
        horizontal_m=state.horizontal_m + horizontal_m,
        hover_s=state.hover_s + hover_s,
    )


def _advance(
    state: VehicleState, plan: FlightPlan, t_end: float, params: FlightParams
) -> tuple[VehicleState, list[Event]]:
    """Do the head of the queue until it finishes or time runs out."""
    avail = t_end - state.time_s
    if not state.queue:
        if state.mission_running and state.armed:
            return _begin_item(state, plan, state.current_seq + 1, params)
        if state.landed:
            return _idle_on_ground(state, t_end, params)
        avail = _hover_cut(state, params, avail)
        still = replace(state, time_s=state.time_s + avail, vel_enu_m_s=(0.0, 0.0, 0.0))
        return _charge(still, params, horizontal_m=0.0, hover_s=avail), []
    head, rest = state.queue[0], state.queue[1:]
    e, n, u = state.pos_enu
    if isinstance(head, Spool):
        live = _motors_live_s(state, params)
        if head.end_s is None and state.time_s < live - _EPS:
            return _idle_on_ground(state, min(t_end, live), params)
        if head.end_s is None:
            # The arming delay is over; an auto-disarm due now comes first
            # (ArduCopter with DISARM_DELAY 2 s disarms as the delay ends).
            disarmed, disarm_events = _idle_on_ground(state, state.time_s, params)
            if disarm_events:
                return disarmed, disarm_events
            head = replace(head, end_s=state.time_s + head.duration_s)
        assert head.end_s is not None
        if head.end_s <= t_end:
            return replace(state, time_s=head.end_s, queue=rest), []
        return replace(state, time_s=t_end, queue=(head, *rest)), []
    if isinstance(head, Climb):
        dz = head.target_u_m - u
        rate = params.climb_speed_m_s if dz > 0 else params.descent_speed_m_s
        to = head.target_u_m
        slow = params.takeoff_speed_m_s
        if head.takeoff and slow is not None and u < params.takeoff_slow_m - _EPS:
            # PX4: MPC_TKO_SPEED up to MPC_LAND_ALT1, then MPC_Z_V_AUTO_UP
            rate, to = slow, min(to, params.takeoff_slow_m)
        need = abs(to - u) / rate
        used = _air_cut(state, params, min(need, avail))
        if need <= used and to < head.target_u_m:
            at_slow = replace(
                state, time_s=state.time_s + need, pos_enu=(e, n, to), landed=False
            )
            return _charge(at_slow, params, horizontal_m=0.0, hover_s=need), []
        if need <= used:
            done = replace(
                state,
                time_s=state.time_s + need,
                pos_enu=(e, n, head.target_u_m),
                vel_enu_m_s=(0.0, 0.0, 0.0),
                queue=rest,
                landed=False,
            )
            evs: list[Event] = []
            if head.reach_seq is not None:
                evs.append(ItemReached(seq=head.reach_seq, time_s=done.time_s))
            return _charge(done, params, horizontal_m=0.0, hover_s=need), evs
        vz = math.copysign(rate, to - u)
        climbing = replace(
            state,
            time_s=state.time_s + used,
            pos_enu=(e, n, u + vz * used),
            vel_enu_m_s=(0.0, 0.0, vz),
            landed=False,
        )
        return _charge(climbing, params, horizontal_m=0.0, hover_s=used), []
    if isinstance(head, Goto):
        return _advance_goto(state, head, rest, avail, params)
    if isinstance(head, Hold):
        return _advance_hold(state, head, rest, t_end, params)
    # Land: at the descent speed down to LAND_ALT_LOW, at LAND_SPEED below
    # (PX4: slowing linearly through its band in between).
    low = params.land_alt_low_m
    band = _band(params)
    if band is not None and band[0] + _EPS < u <= band[1] + _EPS:
        return _land_in_band(state, head, rest, avail, params, band)
    rate, floor = (
        (params.descent_speed_m_s, low if band is None else band[1])
        if u > low + _EPS
        else (params.land_speed_m_s, 0.0)
    )
    need = (u - floor) / rate
    used = _air_cut(state, params, min(need, avail))
    if need <= used and floor > 0:
        at_low = replace(state, time_s=state.time_s + need, pos_enu=(e, n, floor))
        return _charge(at_low, params, horizontal_m=0.0, hover_s=need), []
    if need <= used:
        t = state.time_s + need
        stays = params.landed_armed_s > 0
        done = replace(
            state,
            time_s=t,
            pos_enu=(e, n, 0.0),
            vel_enu_m_s=(0.0, 0.0, 0.0),
            queue=(),
            landed=True,
            armed=stays and state.armed,
            mission_running=False,
            landed_disarm_s=t + params.landed_armed_s if stays else None,
        )
        evs = [Landed(time_s=t, disarmed=not done.armed)]
        if head.reach_seq is not None:
            evs.insert(0, ItemReached(seq=head.reach_seq, time_s=done.time_s))
            done = replace(done, mission_complete=True)
        return _charge(done, params, horizontal_m=0.0, hover_s=need), evs
    vz = -rate
    down = replace(
        state,
        time_s=state.time_s + used,
        pos_enu=(e, n, u + vz * used),
        vel_enu_m_s=(0.0, 0.0, vz),
    )
    return _charge(down, params, horizontal_m=0.0, hover_s=used), []


def _land_in_band(
    state: VehicleState,
    head: Land,
    rest: tuple[Activity, ...],
    avail: float,
    params: FlightParams,
    band: tuple[float, float, float],
) -> tuple[VehicleState, list[Event]]:
    """A landing inside PX4's slowing band: the speed ``v = ls + g (u - bottom)``
    falls with the height, so ``v(t) = v0 exp(-g t)``, exactly."""
    e, n, u = state.pos_enu
    bottom, _, gain = band
    ls = params.land_speed_m_s
    v0 = ls + gain * (u - bottom)
    need = math.log(v0 / ls) / gain
    used = _air_cut(state, params, min(need, avail))
    if need <= used:
        at_bottom = replace(state, time_s=state.time_s + need, pos_enu=(e, n, bottom))
        return _charge(at_bottom, params, horizontal_m=0.0, hover_s=need), []
    v = v0 * math.exp(-gain * used)
    down = replace(
        state,
        time_s=state.time_s + used,
        pos_enu=(e, n, bottom + (v - ls) / gain),
        vel_enu_m_s=(0.0, 0.0, -v),
        queue=(head, *rest),
    )
    return _charge(down, params, horizontal_m=0.0, hover_s=used), []


def _idle_on_ground(
    state: VehicleState, t_end: float, params: FlightParams
) -> tuple[VehicleState, list[Event]]:
    """On the ground, idle (:func:`_idle`) until ``t_end``; armed, it
    disarms once it has been so for ``disarm_delay_s``."""
    still = (0.0, 0.0, 0.0)
    due_after_landing = state.landed_disarm_s
    if state.armed and due_after_landing is not None:
        # After a flight the landing's timer counts, not the preflight one.
        if due_after_landing > t_end + _EPS:
            return replace(state, time_s=t_end, vel_enu_m_s=still), []
        at = max(due_after_landing, state.time_s)
        return disarm(replace(state, time_s=at)), [LandDisarmed(time_s=at)]
    if not state.armed or params.disarm_delay_s <= 0:
        idle = replace(state, time_s=t_end, vel_enu_m_s=still, idle_since_s=None)
        return idle, []
    since = state.time_s if state.idle_since_s is None else state.idle_since_s
    due = since + params.disarm_delay_s
    if due > t_end + _EPS:
        idle = replace(state, time_s=t_end, vel_enu_m_s=still, idle_since_s=since)
        return idle, []
    at = max(due, state.time_s)
    return disarm(replace(state, time_s=at)), [AutoDisarmed(time_s=at)]


def _air_cut(state: VehicleState, params: FlightParams, seconds: float) -> float:
    """:func:`_hover_cut` for a vertical move, which is airborne from its start."""
    return _hover_cut(replace(state, landed=False), params, seconds)


def _advance_goto(
    state: VehicleState,
    head: Goto,
    rest: tuple[Activity, ...],
    avail: float,
    params: FlightParams,
) -> tuple[VehicleState, list[Event]]:
    e, n, u = state.pos_enu
    te, tn, tu = head.target_enu
    de, dn, du = te - e, tn - n, tu - u
    need, dh = _goto_s(state, state.pos_enu, head.target_enu, params)
    dist = math.sqrt(dh * dh + du * du)
    evs: list[Event] = []
    vertical = dh <= _EPS  # straight up or down: hover power, not e_mo
    frac = 1.0 if need <= avail else avail / need
    if vertical:
        cut = _air_cut(state, params, need * frac) / need if need > 0 else frac
    else:
        cut = _goto_cut(state, params, de, dn, dh, frac, du)
    if cut < frac:
        frac = cut
    used = need * frac if frac < 1.0 else need
    if head.reach_seq is not None and not head.reached_sent:
        radius = params.acceptance_radius_m
        reach_frac = 0.0 if dist <= radius else 1.0 - radius / dist
        if frac >= reach_frac:
            evs.append(
                ItemReached(seq=head.reach_seq, time_s=state.time_s + reach_frac * need)
            )
            head = replace(head, reached_sent=True)
    vel = (de / need, dn / need, du / need) if need > 0 else (0.0, 0.0, 0.0)
    if frac >= 1.0:
        # Arrived: a vehicle that holds there has stopped (a report at this
        # very moment said 10 m/s at the waypoint, and placed a sample taken
        # there outside its hold).
        stops = bool(rest) and isinstance(rest[0], Hold)
        moved = replace(
            state,
            time_s=state.time_s + used,
            pos_enu=head.target_enu,
            vel_enu_m_s=(0.0, 0.0, 0.0) if stops else vel,
            queue=rest,
        )
    else:
        moved = replace(
            state,
            time_s=state.time_s + used,
            pos_enu=(e + de * frac, n + dn * frac, u + du * frac),
            vel_enu_m_s=vel,
            queue=(head, *rest),
        )
    if vertical:
        return _charge(moved, params, horizontal_m=0.0, hover_s=used), evs
    return _charge(moved, params, horizontal_m=dh * frac, hover_s=0.0), evs


def _advance_hold(
    state: VehicleState,
    head: Hold,
    rest: tuple[Activity, ...],
    t_end: float,
    params: FlightParams,
) -> tuple[VehicleState, list[Event]]:
    if head.end_s is None:
        head = replace(
            head, end_s=state.time_s + head.duration_s, next_sample_s=state.time_s
        )
    end_s = head.end_s
    assert end_s is not None
    stop = state.time_s + _hover_cut(state, params, min(end_s, t_end) - state.time_s)
    evs: list[Event] = []
    if head.rssi and head.seq is not None and head.next_sample_s is not None:
        period = 1.0 / params.rssi_hz
        k = 0
        t0 = head.next_sample_s
        sample_t = t0
        while sample_t < stop - _EPS and sample_t < end_s - _EPS:
            evs.append(
                HoverSample(seq=head.seq, time_s=sample_t, pos_enu=state.pos_enu)
            )
            k += 1
            sample_t = t0 + k * period
        head = replace(head, next_sample_s=sample_t)
    finished = end_s <= stop
    if finished and head.reach_seq is not None:
        evs.append(ItemReached(seq=head.reach_seq, time_s=end_s))
    held = replace(
        state,
        time_s=stop,
        vel_enu_m_s=(0.0, 0.0, 0.0),
        queue=rest if finished else (head, *rest),
    )
    return _charge(held, params, horizontal_m=0.0, hover_s=stop - state.time_s), evs


def _battery_failsafe(
    state: VehicleState,
    plan: FlightPlan,
    params: FlightParams,
    events: list[Event],
) -> tuple[VehicleState, list[Event]]:
    if state.landed:
        return state, events
    battery = params.battery
    remaining = battery.capacity_j - state.consumed_j
    returning = any(isinstance(a, Land) for a in state.queue)
    if remaining <= _FAILSAFE_TOL_J:
        if state.mode is not Mode.LAND:
            state, evs = set_mode(state, Mode.LAND, plan=plan, params=params)
            events.extend(evs)
            events.append(
                Text(severity=SEVERITY_CRITICAL, text="Battery empty: landing")
            )
        return state, events
    if returning or state.mode in (Mode.RTL, Mode.LAND):
        return state, events
    e, n, u = state.pos_enu
    if (
        _margin_j(state, params, consumed_j=state.consumed_j, e=e, n=n, u=u)
        <= _FAILSAFE_TOL_J
    ):
        state, evs = set_mode(state, Mode.RTL, plan=plan, params=params)
        events.extend(evs)
        events.append(
            Text(severity=SEVERITY_CRITICAL, text="Battery reserve reached: RTL")
        )
    return state, events


def power_w(state: VehicleState, params: FlightParams) -> float:
    """Electrical power drawn now, by the same rules as the energy charged."""
    if state.landed or not state.armed:
        return 0.0
    ve, vn, _ = state.vel_enu_m_s
    speed = math.hypot(ve, vn)
    if speed > _EPS:
        return params.battery.move_j_per_m * speed
    return params.battery.hover_j_per_s

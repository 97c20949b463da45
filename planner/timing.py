"""Measurement timing: ETAs, the per-target spread δ_t, and ``--sync`` padding.

The time model (pure, over a :class:`~planner.types.Plan`):

- t = 0 is the start of the takeoff at home; the climb to the flight altitude
  takes ``altitude_m / climb_m_s`` (``--climb-speed``, ``PlanParams.climb_m_s``),
  and the landing after the return, straight down as a copter's RTL lands,
  after a ``rtl_loiter_s`` hover, at ``descent_m_s`` (``--descent-speed``)
  down to ``land_alt_low_m`` and ``land_speed_m_s`` below (ArduCopter's
  RTL_LOIT_TIME, WPNAV_SPEED_DN, LAND_ALT_LOW, LAND_SPEED);
- legs are flown at ``speed_m_s`` over their horizontal length (home -> the
  route's waypoints in order -> home), as the energy model counts them;
- at each measurement waypoint the vehicle holds for its hover time
  (``param1``); the measurement *completes* when it leaves, so a target's
  measurement time by one vehicle is that waypoint's departure time.

δ_t of a target (the paper's C6-3) is the spread between the first and last of
its measurement times. ``--sync`` (:func:`synchronise`) lengthens holds, never
shortens them, so that the vehicles of a group complete each target's
measurements within ``max_spread_s`` of each other; the extra hovering costs
``hover_power_w`` per second, by default e_p / hover_s (the measurement energy
spread over the nominal hover time).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace

import numpy as np

from planner.errors import InvalidScenarioError
from planner.types import Plan, VehicleRoute

__all__ = [
    "Timing",
    "VehicleTiming",
    "VisitTime",
    "default_hover_power_w",
    "plan_timing",
    "retime",
    "synchronise",
]

_EPS_S = 1e-9


@dataclass(frozen=True, slots=True, kw_only=True)
class VisitTime:
    """One measurement waypoint's schedule (seconds since takeoff)."""

    target: int
    anchor: int
    arrive_s: float
    hold_s: float

    @property
    def depart_s(self) -> float:
        """When the hold ends: the moment the measurement is complete."""
        return self.arrive_s + self.hold_s


@dataclass(frozen=True, slots=True, kw_only=True)
class VehicleTiming:
    """The schedule of one vehicle.

    ``padding_s`` is the hold time added by ``--sync`` over the nominal hover
    time, and ``extra_hover_j`` what it costs; ``end_s`` is the arrival back
    over home (over its own launch point after :func:`retime`);
    ``takeoff_s`` when the vehicle leaves the ground (0 unless
    :func:`planner.separation.deconflict` staggered it).
    """

    sysid: int
    group: int
    visits: tuple[VisitTime, ...]
    end_s: float
    padding_s: float = 0.0
    extra_hover_j: float = 0.0
    takeoff_s: float = 0.0


@dataclass(frozen=True, slots=True, kw_only=True)
class Timing:
    """ETAs and measurement spreads of a whole plan.

    ``spread_s[m]`` is δ_t of target ``m`` (0 if fewer than two measurements);
    ``max_spread_s`` is the ``--sync`` goal, or None when no padding was applied.
    """

    speed_m_s: float
    hover_s: float
    climb_m_s: float
    descent_m_s: float
    vehicles: tuple[VehicleTiming, ...]
    spread_s: tuple[float, ...]
    max_spread_s: float | None = None
    land_speed_m_s: float = 1.0
    """The landing below ``land_alt_low_m`` (no slow part when that is 0)."""
    land_alt_low_m: float = 0.0
    rtl_loiter_s: float = 0.0
    """The hover over the launch point before the landing."""

    def landing_s(self, height_m: float) -> float:
        """How long the landing from ``height_m`` takes: the descent speed down
        to ``land_alt_low_m``, ``land_speed_m_s`` below (as ArduCopter lands)."""
        u = max(height_m, 0.0)
        low = min(u, self.land_alt_low_m)
        return (u - low) / self.descent_m_s + low / self.land_speed_m_s

    @property
    def worst_spread_s(self) -> float:
        """The largest δ_t over all targets (0 for a plan without targets)."""
        return max(self.spread_s, default=0.0)

    @property
    def worst_target(self) -> int | None:
        """Index of the target with the largest δ_t, or None without targets."""
        if not self.spread_s:
            return None
        return int(np.argmax(self.spread_s))

    @property
    def holds_s(self) -> dict[int, tuple[float, ...]]:
        """``sysid -> hold per visit`` (s), as ``build_missions(holds_s=...)`` takes."""
        return {v.sysid: tuple(x.hold_s for x in v.visits) for v in self.vehicles}

    @property
    def extra_hover_j(self) -> dict[int, float]:
        """``sysid -> extra hover energy (J)`` spent on ``--sync`` padding."""
        return {v.sysid: v.extra_hover_j for v in self.vehicles}

    def vehicle(self, sysid: int) -> VehicleTiming:
        for v in self.vehicles:
            if v.sysid == sysid:
                return v
        raise KeyError(sysid)


def default_hover_power_w(plan: Plan, hover_s: float | None = None) -> float:
    """J per second of hovering: e_p / hover time (paper Table 2: 308.71 J / 2 s)."""
    hover = plan.params.hover_s if hover_s is None else hover_s
    if hover <= 0:
        raise InvalidScenarioError(
            "hover power is e_p / hover time, and the hover time is 0; "
            "give hover_power_w explicitly"
        )
    return plan.params.energy.measure_j / hover


def _positive(name: str, value: float) -> float:
    if not math.isfinite(value) or value <= 0:
        raise InvalidScenarioError(f"{name} must be > 0, got {value!r}")
    return float(value)


def _non_negative(name: str, value: float) -> float:
    if not math.isfinite(value) or value < 0:
        raise InvalidScenarioError(f"{name} must be >= 0, got {value!r}")
    return float(value)


def _leg_lengths_m(route: VehicleRoute) -> tuple[list[float], float]:
    """Horizontal lengths home -> wp0 -> ... -> wp(K-1), and wp(K-1) -> home."""
    xy = np.array(route.waypoints_enu, dtype=np.float64)[:, :2]
    points = np.vstack([np.zeros((1, 2)), xy])
    legs = np.hypot(*np.diff(points, axis=0).T)
    back = float(np.hypot(*points[-1])) if len(xy) else 0.0
    return [float(v) for v in legs], back


def _vehicle_timing(
    route: VehicleRoute,
    holds: Sequence[float],
    *,
    speed_m_s: float,
    start_s: float,
) -> VehicleTiming:
    legs, back = _leg_lengths_m(route)
    t = start_s
    visits = []
    for (target, anchor), leg, hold in zip(route.visits, legs, holds, strict=True):
        t += leg / speed_m_s
        visits.append(VisitTime(target=target, anchor=anchor, arrive_s=t, hold_s=hold))
        t += hold
    return VehicleTiming(
        sysid=route.sysid,
        group=route.group,
        visits=tuple(visits),
        end_s=t + back / speed_m_s,
    )


def _spreads(plan: Plan, vehicles: Sequence[VehicleTiming]) -> tuple[float, ...]:
    times: list[list[float]] = [[] for _ in plan.scenario.targets]
    for v in vehicles:
        for x in v.visits:
            times[x.target].append(x.depart_s)
    return tuple(max(ts) - min(ts) if len(ts) > 1 else 0.0 for ts in times)


def _resolve(
    plan: Plan,
    speed_m_s: float | None,
    hover_s: float | None,
    climb_m_s: float | None,
    descent_m_s: float | None,
) -> tuple[float, float, float, float]:
    p = plan.params
    speed = _positive("--speed", p.speed_m_s if speed_m_s is None else speed_m_s)
    hover = _non_negative("--hover-s", p.hover_s if hover_s is None else hover_s)
    climb = _positive("--climb-speed", p.climb_m_s if climb_m_s is None else climb_m_s)
    descent = _positive(
        "--descent-speed", p.descent_m_s if descent_m_s is None else descent_m_s
    )
    return speed, hover, climb, descent


def _landing(plan: Plan) -> dict[str, float]:
    p = plan.params
    return {
        "land_speed_m_s": p.land_speed_m_s,
        "land_alt_low_m": p.land_alt_low_m,
        "rtl_loiter_s": p.rtl_loiter_s,
    }


def _schedule(
    plan: Plan,
    holds: Mapping[int, Sequence[float]],
    *,
    speed: float,
    climb: float,
) -> list[VehicleTiming]:
    start = plan.params.altitude_m / climb
    return [
        _vehicle_timing(r, holds[r.sysid], speed_m_s=speed, start_s=start)
        for r in plan.routes
    ]


def plan_timing(
    plan: Plan,
    *,
    speed_m_s: float | None = None,
    hover_s: float | None = None,
    climb_m_s: float | None = None,
    descent_m_s: float | None = None,
) -> Timing:
    """ETAs and δ_t of ``plan`` with every hold equal to ``hover_s``.

    Parameters default to ``plan.params`` (``--speed``, ``--hover-s``,
    ``--climb-speed``, ``--descent-speed``).
    """
    speed, hover, climb, descent = _resolve(
        plan, speed_m_s, hover_s, climb_m_s, descent_m_s
    )
    holds = {r.sysid: [hover] * len(r.visits) for r in plan.routes}
    vehicles = _schedule(plan, holds, speed=speed, climb=climb)
    return Timing(
        speed_m_s=speed,
        hover_s=hover,
        climb_m_s=climb,
        descent_m_s=descent,
        vehicles=tuple(vehicles),
        spread_s=_spreads(plan, vehicles),
        **_landing(plan),
    )


def synchronise(
    plan: Plan,
    *,
    max_spread_s: float,
    speed_m_s: float | None = None,
    hover_s: float | None = None,
    climb_m_s: float | None = None,
    descent_m_s: float | None = None,
    hover_power_w: float | None = None,
) -> Timing:
    """Pad holds so every target's measurements complete within ``max_spread_s``.

    Targets are settled in the order their first measurement completes: the
    vehicles that would finish a target more than ``max_spread_s`` before the
    last one wait at that waypoint just long enough. Padding only ever delays
    later events, so when the three vehicles of a group visit their targets in
    the same order (as the group tour makes them) one pass settles everything,
    with the least padding; a second pass confirms it.

    Returns
    -------
    Timing
        With the padded holds (``holds_s``), each vehicle's ``padding_s`` and
        ``extra_hover_j`` (padding x ``hover_power_w``, default e_p / hover_s).

    Raises
    ------
    InvalidScenarioError
        A negative ``max_spread_s``, or visit orders that cross so that no
        padding can meet the goal.
    """
    goal = _non_negative("--max-spread-s", max_spread_s)
    speed, hover, climb, descent = _resolve(
        plan, speed_m_s, hover_s, climb_m_s, descent_m_s
    )
    power = (
        _non_negative("hover power", hover_power_w)
        if hover_power_w is not None
        else (default_hover_power_w(plan, hover) if hover > 0 else 0.0)
    )
    holds = {r.sysid: [hover] * len(r.visits) for r in plan.routes}
    n_targets = len(plan.scenario.targets)
    vehicles = _schedule(plan, holds, speed=speed, climb=climb)
    for _ in range(n_targets + 2):
        changed = False
        firsts = _first_times(n_targets, vehicles)
        for target in sorted(range(n_targets), key=lambda m: firsts[m]):
            visits = [
                (v.sysid, k, x.depart_s)
                for v in vehicles
                for k, x in enumerate(v.visits)
                if x.target == target
            ]
            if len(visits) < 2:
                continue
            due = max(d for _, _, d in visits) - goal
            late = [(s, k, d) for s, k, d in visits if d < due - _EPS_S]
            for sysid, k, depart in late:
                holds[sysid][k] += due - depart
            if late:
                changed = True
                vehicles = _schedule(plan, holds, speed=speed, climb=climb)
        if not changed:
            break
    spreads = _spreads(plan, vehicles)
    worst = max(spreads, default=0.0)
    if worst > goal + 1e-6:
        raise InvalidScenarioError(
            f"--sync cannot bring every target within --max-spread-s {goal:g}: "
            f"the vehicles' visit orders cross (worst spread {worst:.1f} s)"
        )
    padded = []
    for v in vehicles:
        pad = sum(x.hold_s for x in v.visits) - hover * len(v.visits)
        pad = max(pad, 0.0)
        padded.append(
            VehicleTiming(
                sysid=v.sysid,
                group=v.group,
                visits=v.visits,
                end_s=v.end_s,
                padding_s=pad,
                extra_hover_j=pad * power,
            )
        )
    return Timing(
        speed_m_s=speed,
        hover_s=hover,
        climb_m_s=climb,
        descent_m_s=descent,
        vehicles=tuple(padded),
        spread_s=spreads,
        max_spread_s=goal,
        **_landing(plan),
    )


def _first_times(n_targets: int, vehicles: Sequence[VehicleTiming]) -> list[float]:
    firsts = [math.inf] * n_targets
    for v in vehicles:
        for x in v.visits:
            firsts[x.target] = min(firsts[x.target], x.depart_s)
    return firsts


def retime(
    plan: Plan,
    timing: Timing,
    *,
    launch_enu: Mapping[int, tuple[float, float, float]],
    altitudes_m: Mapping[int, float],
    takeoff_s: Mapping[int, float],
) -> Timing:
    """``timing`` with each vehicle's own launch point, cruise altitude and takeoff.

    The same model as :func:`plan_timing`: the climb from the launch point to
    ``altitudes_m[sysid]`` (above that point) at ``timing.climb_m_s``, then
    the legs at ``timing.speed_m_s`` from the launch point's horizontal
    position through the waypoints and back to it, holding each visit's
    recorded hold; everything starts at ``takeoff_s[sysid]``. Holds, padding
    and extra hover energy are kept; δ_t is recomputed.
    """
    speed, climb = timing.speed_m_s, timing.climb_m_s
    vehicles = []
    for r in plan.routes:
        old = timing.vehicle(r.sysid)
        x0, y0, _ = launch_enu[r.sysid]
        t0 = _non_negative("takeoff time", takeoff_s[r.sysid])
        alt = _positive("cruise altitude", altitudes_m[r.sysid])
        xy = np.array(r.waypoints_enu, dtype=np.float64)[:, :2]
        points = np.vstack([[[x0, y0]], xy])
        legs = np.hypot(*np.diff(points, axis=0).T)
        t = t0 + alt / climb
        visits = []
        for x, leg in zip(old.visits, legs, strict=True):
            t += float(leg) / speed
            visits.append(replace(x, arrive_s=t))
            t += x.hold_s
        back = float(np.hypot(*(points[-1] - points[0])))
        vehicles.append(
            replace(old, visits=tuple(visits), end_s=t + back / speed, takeoff_s=t0)
        )
    return replace(timing, vehicles=tuple(vehicles), spread_s=_spreads(plan, vehicles))

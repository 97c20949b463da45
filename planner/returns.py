"""Separated returns: when each vehicle of a held fleet is sent home.

Aborting a separated plan by sending every vehicle home at once undoes the
separation: the ways home converge on launch points a few metres apart, on
two or three layers, and a vehicle landing where it is can come down onto one
under it. So an abort (``gcs rtl``) first holds every vehicle where it is,
and this module says, from the held positions, when each one leaves (pure):

- **The way home** (:func:`return_trajectory`), as ArduCopter's RTL flies it
  and :func:`planner.separation.trajectory` plans a mission's end: a climb
  in place to :data:`RTL_ALT_M` above the launch point when lower (near it
  less: :data:`RTL_CONE_SLOPE`), straight
  over the launch point at ``speed_m_s`` at the altitude held, the loiter,
  the landing; with ``land`` the landing where it holds.
- **Order.** Nearest its launch point first. A vehicle whose way home passes
  within the minimum of one still holding waits until that one has been
  given its time: so no way home runs through a vehicle holding for its own
  turn. When every vehicle left is so blocked (a cycle), the one whose way
  comes least close to a held one goes next, and the closing check reports
  the pair.
- **Times.** In that order each takes the smallest delay, a multiple of
  ``delay_step_s``, at which its way home keeps the minimum plus
  :data:`planner.separation.PLAN_MARGIN_M` from every vehicle timed before
  it (holding, then on its way), leaving up to ``takeoff_tolerance_s`` early
  or late: the search of the takeoff stagger, on its exact kernel. Past the last landing of those
  the air is clear, so the search ends. Two vehicles held closer than the
  minimum are not the schedule's to fix: only the ways home are timed.
- **Closing check**: every pair's closest approach over the whole abort
  (holds included); pairs under the minimum are :attr:`Returns.conflicts`.

A vehicle less than :data:`planner.separation.AIRBORNE_ABOVE_M` above its
launch point is on the ground: it is sent its command at once and is no
obstacle. Times are seconds after the fleet is held, on the vehicles' clock.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np

from planner.errors import InvalidScenarioError
from planner.separation import (
    AIRBORNE_ABOVE_M,
    PLAN_MARGIN_M,
    SHIFT_STEP_S,
    Approach,
    Knots,
    SafetyParams,
    Trajectory,
    closest_and_under,
    search_delay,
    segment_minima,
)
from planner.timing import Timing
from planner.types import FloatArray

__all__ = [
    "RTL_ALT_M",
    "RTL_CONE_SLOPE",
    "Returns",
    "abort_energy_j",
    "return_trajectory",
    "schedule_returns",
]

RTL_ALT_M = 15.0
"""The least height above its launch point a vehicle returns at: ArduCopter's
RTL_ALT default (1500 cm) and the embedded simulator's; the plan's layers are
above it, so only a vehicle caught in its climb or its landing climbs first."""

RTL_CONE_SLOPE = 3.0
"""ArduCopter's RTL_CONE_SLOPE default (and the embedded simulator's): near
its launch point an RTL climbs to at most this many metres per metre of its
way home, so a vehicle straight over it does not climb at all."""

Vec3 = tuple[float, float, float]


def _hold_lead_s(params: SafetyParams) -> float:
    """How long before the fleet is held every hold begins: earlier than any
    way home can leave, a tolerance early."""
    return params.takeoff_tolerance_s + 2 * SHIFT_STEP_S


def return_trajectory(
    sysid: int,
    start_enu: Vec3,
    launch_enu: Vec3,
    timing: Timing,
    *,
    land: bool = False,
) -> Trajectory:
    """Vehicle ``sysid``'s way from ``start_enu`` (held there, ENU of home)
    down to :data:`~planner.separation.AIRBORNE_ABOVE_M` over its launch point
    (or, with ``land``, under ``start_enu``), leaving at time 0; the module
    doc says how it flies. The ground is at the launch point's height."""
    x, y, z = start_enu
    x0, y0, z0 = launch_enu
    low = z0 + AIRBORNE_ABOVE_M
    times, points = [0.0], [(x, y, z)]
    t = 0.0
    if land:
        bx, by, top = x, y, z
    else:
        # ArduCopter's cone: near its launch point it climbs no higher than
        # RTL_CONE_SLOPE metres per metre of its way home (none straight over it)
        reach = RTL_CONE_SLOPE * math.hypot(x0 - x, y0 - y)
        top = max(z, z0 + min(RTL_ALT_M, reach))
        if top > z:
            t += (top - z) / timing.climb_m_s
            times.append(t)
            points.append((x, y, top))
        t += math.hypot(x0 - x, y0 - y) / timing.speed_m_s
        times.append(t)
        points.append((x0, y0, top))
        if timing.rtl_loiter_s > 0:
            t += timing.rtl_loiter_s
            times.append(t)
            points.append((x0, y0, top))
        bx, by = x0, y0
    height = top - z0
    slow = timing.land_alt_low_m
    down = timing.landing_s(height)
    if AIRBORNE_ABOVE_M < slow < height:
        times.append(t + down - timing.landing_s(slow))
        points.append((bx, by, z0 + slow))
    if height > AIRBORNE_ABOVE_M:
        times.append(t + down - timing.landing_s(AIRBORNE_ABOVE_M))
        points.append((bx, by, low))
    if len(times) == 1:  # nothing to fly: already at the ground's height
        times.append(0.0)
        points.append((x, y, z))
    return Trajectory(sysid=sysid, times_s=np.array(times), points_enu=np.array(points))


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class Returns:
    """When each vehicle is sent home, seconds after the fleet is held.

    ``delays_s`` per sysid (0 for those ``on_ground``); ``order`` the airborne
    vehicles in the order they were given their times; ``trajectories`` each
    airborne vehicle's whole abort (held from before time 0, then its way
    home); ``closest`` the closest pair over the abort (None: fewer than two
    airborne); ``conflicts`` the pairs closer than the minimum, closest first.
    """

    delays_s: Mapping[int, float]
    order: tuple[int, ...]
    on_ground: frozenset[int]
    trajectories: Mapping[int, Trajectory]
    closest: Approach | None
    conflicts: tuple[Approach, ...]

    @property
    def end_s(self) -> float:
        """When the last airborne vehicle is down (0: none airborne)."""
        return max(
            (float(t.times_s[-1]) for t in self.trajectories.values()), default=0.0
        )


def abort_energy_j(
    tr: Trajectory,
    depart_s: float,
    *,
    move_j_per_m: float,
    hover_w: float,
    vertical_j_per_m: float = 0.0,
) -> float:
    """What a vehicle's abort costs from the hold on: eq. 5's ``move_j_per_m``
    per horizontal metre of its way home, ``hover_w`` for every second it
    holds (``depart_s`` of them) or loiters, and for its climbs and landing
    ``vertical_j_per_m`` per metre, or ``hover_w`` for their time when that is
    0 (a multirotor carries its weight going up or down, as the simulator
    charges it). ``tr`` is a :attr:`Returns.trajectories` entry."""
    pts, times = tr.points_enu, tr.times_s
    left = int(np.searchsorted(times, depart_s, side="left"))  # its way's first knot
    energy = hover_w * max(depart_s, 0.0)
    for k in range(left + 1, len(times)):
        d = pts[k] - pts[k - 1]
        dt = float(times[k] - times[k - 1])
        flat = math.hypot(float(d[0]), float(d[1]))
        if flat > 1e-9:
            energy += move_j_per_m * flat
        elif abs(float(d[2])) > 1e-9 and vertical_j_per_m > 0:
            energy += vertical_j_per_m * abs(float(d[2]))
        else:
            energy += hover_w * dt
    return energy


def _held(tr: Trajectory, lead_s: float, depart_s: float) -> Trajectory:
    """``tr`` (a way home leaving at 0) preceded by its hold from ``-lead_s``,
    leaving at ``depart_s``."""
    start = tr.points_enu[:1]
    return Trajectory(
        sysid=tr.sysid,
        times_s=np.concatenate([[min(-lead_s, depart_s)], tr.times_s + depart_s]),
        points_enu=np.concatenate([start, tr.points_enu]),
    )


@dataclass(slots=True)
class _Placed:
    """The trajectories timed so far. A way's clearance to all of them is
    one call of the stagger's exact kernel
    (:func:`planner.separation.segment_minima`) on every pair of a way
    segment and a timed one, the way shifted in time."""

    trs: list[Trajectory] = field(default_factory=list)

    def add(self, tr: Trajectory) -> None:
        self.trs.append(tr)

    @property
    def end_s(self) -> float:
        return max((float(t.times_s[-1]) for t in self.trs), default=0.0)

    def against(self, way: Trajectory, reach_m: float) -> Callable[[float], float]:
        """``shift_s -> `` the least distance between ``way``, ``shift_s``
        later, and any timed trajectory while both fly, exact when under
        ``reach_m`` (what the delay search needs); inf when none comes that
        close. Segment pairs whose boxes lie ``reach_m`` or more apart are
        left out: no shift in time brings them nearer."""
        if not self.trs:
            return lambda shift_s: math.inf
        kn = Knots.of([*self.trs, way])
        ends = np.append(kn.start[1:], len(kn.times))  # one past each last knot
        firsts = [np.arange(a, b - 1) for a, b in zip(kn.start, ends, strict=True)]
        a = np.concatenate(firsts[:-1])  # the timed trajectories' segments
        b = firsts[-1]  # the way's
        a, b = np.repeat(a, len(b)), np.tile(b, len(a))
        lo = np.minimum(kn.points[:-1], kn.points[1:])
        hi = np.maximum(kn.points[:-1], kn.points[1:])
        gap = np.maximum(0.0, np.maximum(lo[b] - hi[a], lo[a] - hi[b]))
        near = np.einsum("ij,ij->i", gap, gap) < reach_m * reach_m
        a, b = a[near], b[near]
        zero = np.zeros(len(a))

        def clearance(shift_s: float) -> float:
            if not len(a):
                return math.inf
            dist, _, _, _, both = segment_minima(kn, a, zero, b, zero + shift_s)
            return float(dist[both].min()) if both.any() else math.inf

        return clearance


def _path_to_points(path: FloatArray, points: FloatArray) -> FloatArray:
    """The least distance from each of ``points`` (P, 3) to the polyline
    ``path`` (K, 3)."""
    a, b = path[:-1], path[1:]
    d = b - a
    dd = np.einsum("ij,ij->i", d, d)
    rel = points[:, None, :] - a[None, :, :]
    with np.errstate(invalid="ignore", divide="ignore"):
        s = np.where(dd > 0, np.einsum("pij,ij->pi", rel, d) / dd, 0.0)
    s = np.clip(s, 0.0, 1.0)
    gap = rel - s[..., None] * d[None, :, :]
    out: FloatArray = np.sqrt(np.einsum("pij,pij->pi", gap, gap)).min(axis=1)
    return out


def schedule_returns(
    starts_enu: Mapping[int, Vec3],
    launch_enu: Mapping[int, Vec3],
    timing: Timing,
    params: SafetyParams,
    *,
    land: bool = False,
) -> Returns:
    """The delays after which each held vehicle of ``starts_enu`` is sent home
    (or down, with ``land``): the module doc.

    Raises
    ------
    InvalidScenarioError
        A vehicle with no launch point, or a position that is not finite.
    """
    for s, p in starts_enu.items():
        if s not in launch_enu:
            raise InvalidScenarioError(f"sysid {s}: no launch point to return to")
        if not all(math.isfinite(v) for v in p):
            raise InvalidScenarioError(f"sysid {s}: position {p} is not finite")
    sep = params.min_separation_m + PLAN_MARGIN_M
    on_ground = frozenset(
        s for s, p in starts_enu.items() if p[2] - launch_enu[s][2] < AIRBORNE_ABOVE_M
    )
    air = sorted(
        (s for s in starts_enu if s not in on_ground),
        key=lambda s: (
            math.dist(starts_enu[s][:2], launch_enu[s][:2]),
            s,
        ),
    )
    ways = {
        s: return_trajectory(s, starts_enu[s], launch_enu[s], timing, land=land)
        for s in air
    }
    # near[u, w]: how close u's way home comes to w holding
    held_at = np.array([starts_enu[s] for s in air], dtype=np.float64).reshape(-1, 3)
    near = np.array(
        [_path_to_points(ways[s].points_enu, held_at) for s in air], dtype=np.float64
    ).reshape(len(air), len(air))
    np.fill_diagonal(near, math.inf)
    lead = _hold_lead_s(params)
    h = SHIFT_STEP_S
    pending = list(range(len(air)))
    placed = _Placed()
    delays: dict[int, float] = dict.fromkeys(on_ground, 0.0)
    order: list[int] = []
    whole: dict[int, Trajectory] = {}
    while pending:
        rest = np.array(pending)
        room = near[np.ix_(rest, rest)].min(axis=1)
        free = np.flatnonzero(room >= sep - 1e-9)
        # nearest home first among the free; in a cycle the least blocked
        i = int(rest[free[0]]) if len(free) else int(rest[int(np.argmax(room))])
        pending.remove(i)
        s = air[i]
        way = ways[s]

        # Its way home against theirs and their holds; its own hold was kept
        # clear of their ways when they were given their times.
        clearance = placed.against(way, sep)

        def at(k: int, clearance: Callable[[float], float] = clearance) -> float:
            return clearance(k * h)

        d = search_delay(0.0, placed.end_s, params, at) if placed.trs else 0.0
        delays[s] = d
        order.append(s)
        whole[s] = _held(way, lead, d)
        placed.add(whole[s])
    closest, conflicts = closest_and_under(
        [whole[s] for s in sorted(whole)], params.min_separation_m
    )
    return Returns(
        delays_s=MappingProxyType(dict(sorted(delays.items()))),
        order=tuple(order),
        on_ground=on_ground,
        trajectories=MappingProxyType(dict(sorted(whole.items()))),
        closest=closest,
        conflicts=conflicts,
    )

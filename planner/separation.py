"""Separation by construction: launch points, cruise layers, staggered takeoffs,
and the 4-D closest-approach check.

The model (pure, over a :class:`~planner.types.Plan` and its
:class:`~planner.timing.Timing`):

- **Launch points.** Each vehicle takes off from and lands at its own point:
  the scenario's ``launch`` rows, or :func:`launch_grid`, a square grid
  centred on home with ``launch_spacing_m`` between neighbours, filled in
  sysid order row by row (north to south, west to east).
- **Cruise layers.** Layers are the measurement altitude (``altitude_m``)
  plus whole multiples of ``min_separation_m``, up to
  :data:`CEILING_HEADROOM_M` under ``ceiling_m`` above home. Vehicle ``sysid`` flies its whole mission, measurements included, on
  layer ``(sysid - 1) mod K`` of the ``K`` that fit (above its own launch
  point). Why: the three vehicles of a group fly parallel tours at the same
  time, side by side for the whole sortie, so they are the pairs that most
  need apart layers; with 3 layers (e.g. 100, 110, 120 m under a 125 m ceiling)
  slot k of every group gets layer k; the default 120 m ceiling holds 2 (100, 110 m). Vehicles of different groups share layers, and
  meet mainly near the launch area (TDCA gives groups separate regions):
  staggering handles that.
- **Staggered takeoffs.** Prioritised planning with ground delays: vehicles
  in sysid order, each takes the smallest takeoff delay (a multiple of
  ``delay_step_s``) at which its trajectory keeps ``min_separation_m`` from
  every vehicle already scheduled. The delay shifts the vehicle's whole
  timeline, so the landing order follows the takeoff order. Waiting on the
  ground is free (disarmed), and a delay past every scheduled vehicle's
  landing always clears (vehicles on the ground are not counted), so the
  search ends; ``max_delay_s`` bounds it, and a vehicle that no delay up to
  it clears keeps the delay with the largest clearance and is reported in
  :attr:`Safety.conflicts`.
- **Trajectories** (:func:`trajectory`) follow :func:`planner.timing.retime`:
  vertical climb at ``climb_m_s`` over the launch point, legs at
  ``speed_m_s`` at the layer, holds at the waypoints, back over the launch
  point, a loiter of ``rtl_loiter_s`` and a vertical landing at
  ``descent_m_s`` down to ``land_alt_low_m``, ``land_speed_m_s`` below (the
  RTL of the mission's last item as ArduCopter flies it: it returns at the
  layer, which is above RTL_ALT, loiters RTL_LOIT_TIME and lands). A vehicle
  counts as flying while it is more than :data:`AIRBORNE_ABOVE_M` above its
  launch point, as the flight check of ``out/flight.tlog`` counts it.
- **Takeoff tolerance.** The stagger keeps the minimum for takeoffs up to
  ``takeoff_tolerance_s`` earlier or later than planned, relative to each
  vehicle already scheduled (:func:`_stagger`).
- **Closest approach** (:func:`closest_approach`): between two piecewise-linear
  trajectories the relative position is linear on each interval between the
  union of their knots, so the exact minimum distance on each interval is the
  clipped minimum of a quadratic; no sampling.

Energy: the climbs are charged at ``climb_j_per_m`` per metre up and down
(:func:`climb_j_per_m`: the model's fitted ``vertical_j_per_m``, or, when it is
0 (the paper's model), the hover power over the vertical time the timing
model gives, :func:`landing_extra_j` adding the loiter and the slow end of
the landing), for the plan with and without the safety measures alike.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np

from planner.errors import InvalidScenarioError
from planner.timing import Timing, retime
from planner.types import FloatArray, GeoPoint, Plan, readonly

__all__ = [
    "AIRBORNE_ABOVE_M",
    "MAX_TAKEOFF_TOLERANCE_S",
    "PLAN_MARGIN_M",
    "SHIFT_STEP_S",
    "Approach",
    "Safety",
    "SafetyParams",
    "Trajectory",
    "climb_j_per_m",
    "closest_approach",
    "deconflict",
    "fleet_closest",
    "landing_extra_j",
    "launch_grid",
    "layer_altitudes_m",
    "trajectory",
]

AIRBORNE_ABOVE_M = 2.0
"""A vehicle counts as flying above this height over its launch point (m)."""
SHIFT_STEP_S = 0.25
"""The grid of takeoff-time errors the tolerance is checked on (s): between two
grid points a pair's distance changes by at most their relative speed times
half a step (2.5 m at two vehicles' 10 m/s head on, 1 m climbing past each
other)."""
PLAN_MARGIN_M = 0.5
"""What the stagger keeps beyond the minimum separation: a flight measured
from position reports (1e-7 degrees, millimetres of altitude, straight lines
between reports) must not read a pair planned at exactly the minimum, such as
two vehicles loitering on one layer over launch points twice the grid spacing
apart, as a breach of it."""
MAX_TAKEOFF_TOLERANCE_S = 60.0
"""The largest ``--takeoff-tolerance-s`` accepted: beyond a minute a fleet's
timeline is not a plan any more."""


@dataclass(frozen=True, slots=True, kw_only=True)
class SafetyParams:
    """``--min-separation-m``, ``--ceiling-m`` (above home), ``--launch-spacing-m``,
    ``--takeoff-tolerance-s``.

    ``max_delay_s`` bounds each vehicle's takeoff delay (None: unbounded, so
    staggering always succeeds); ``delay_step_s`` is the delay search's step;
    ``takeoff_tolerance_s`` how much earlier or later than planned, relative
    to any other vehicle, a vehicle may take off and still keep the minimum.
    """

    min_separation_m: float = 10.0
    ceiling_m: float = 120.0
    launch_spacing_m: float = 5.0
    max_delay_s: float | None = None
    delay_step_s: float = 1.0
    takeoff_tolerance_s: float = 3.0

    def __post_init__(self) -> None:
        for name in ("min_separation_m", "ceiling_m", "launch_spacing_m"):
            value = getattr(self, name)
            if not math.isfinite(value) or value <= 0:
                raise InvalidScenarioError(f"--{name.replace('_', '-')} must be > 0")
        if not math.isfinite(self.delay_step_s) or self.delay_step_s <= 0:
            raise InvalidScenarioError("delay_step_s must be > 0")
        tol = self.takeoff_tolerance_s
        if not (math.isfinite(tol) and 0 <= tol <= MAX_TAKEOFF_TOLERANCE_S):
            raise InvalidScenarioError(
                f"--takeoff-tolerance-s must be between 0 and "
                f"{MAX_TAKEOFF_TOLERANCE_S:g} s, got {tol!r}"
            )
        if self.max_delay_s is not None and not (
            math.isfinite(self.max_delay_s) and self.max_delay_s >= 0
        ):
            raise InvalidScenarioError("max_delay_s must be >= 0")


@dataclass(frozen=True, slots=True, kw_only=True)
class Approach:
    """Two vehicles' closest planned approach: where (ENU midpoint) and when."""

    sysid_a: int
    sysid_b: int
    distance_m: float
    time_s: float
    place_enu: tuple[float, float, float]


@dataclass(frozen=True, slots=True, kw_only=True)
class Trajectory:
    """Vehicle ``sysid`` while flying: ``times_s`` (K,) increasing, ``points_enu``
    (K, 3); linear between knots."""

    sysid: int
    times_s: FloatArray
    points_enu: FloatArray

    def __post_init__(self) -> None:
        k = len(np.asarray(self.times_s))
        object.__setattr__(self, "times_s", readonly(self.times_s, (k,)))
        object.__setattr__(self, "points_enu", readonly(self.points_enu, (k, 3)))
        if k < 2 or np.any(np.diff(self.times_s) < 0):
            raise InvalidScenarioError(
                f"sysid {self.sysid}: a trajectory needs >= 2 knots in time order"
            )

    def shifted(self, delay_s: float) -> Trajectory:
        """The same flight ``delay_s`` later."""
        return Trajectory(
            sysid=self.sysid, times_s=self.times_s + delay_s, points_enu=self.points_enu
        )


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class Safety:
    """The safety measures of a plan and what they give and cost.

    ``launch_enu`` / ``launch_points`` (alt above home) and ``altitudes_m``
    (cruise layer above the launch point) per sysid; ``timing`` is the plan's
    timing retimed with them and the ``takeoff_s`` delays; ``closest`` the
    closest approach over all pairs (None for one vehicle); ``conflicts`` the
    pairs closer than the minimum, worst first; ``energy_j`` per sysid with the
    safety measures, ``baseline_energy_j`` without (home launch, the
    measurement altitude), both charging the climbs at ``climb_j_per_m``.
    """

    params: SafetyParams
    launch_points: Mapping[int, GeoPoint]
    launch_enu: Mapping[int, tuple[float, float, float]]
    altitudes_m: Mapping[int, float]
    timing: Timing
    closest: Approach | None
    conflicts: tuple[Approach, ...]
    climb_j_per_m: float
    energy_j: Mapping[int, float]
    baseline_energy_j: Mapping[int, float]
    baseline_closest: Approach | None = field(default=None)

    @property
    def takeoff_s(self) -> dict[int, float]:
        """``sysid -> takeoff delay (s)`` after the first vehicle's start."""
        return {v.sysid: v.takeoff_s for v in self.timing.vehicles}

    @property
    def max_energy_j(self) -> float:
        return max(self.energy_j.values())

    @property
    def baseline_max_energy_j(self) -> float:
        return max(self.baseline_energy_j.values())


def climb_j_per_m(plan: Plan) -> float:
    """J per vertical metre (up or down, averaged over the two).

    The model's fitted ``vertical_j_per_m`` when it has one; else the hover
    power ``e_p / hover_s`` (a copter going straight up or down still carries
    its weight) over the vertical time, ``(1 / climb_m_s + 1 / descent_m_s) / 2``
    seconds per metre: 41.2 J/m with the paper's e_p = 308.71 J per 2 s hover and
    5 / 3 m/s. With no hover time to derive a power from, e_mo.
    """
    p = plan.params
    e = p.energy
    if e.vertical_j_per_m > 0:
        return e.vertical_j_per_m
    if p.hover_s <= 0:
        return e.move_j_per_m
    return e.measure_j / p.hover_s * (1.0 / p.climb_m_s + 1.0 / p.descent_m_s) / 2.0


def landing_extra_j(plan: Plan, timing: Timing, altitude_m: float) -> float:
    """What the RTL's loiter and slow landing cost beyond :func:`climb_j_per_m`
    per metre down: with no fitted ``vertical_j_per_m``, the hover power over
    ``rtl_loiter_s`` and over the landing's extra time below
    ``land_alt_low_m``; 0 with one (a fitted constant holds all of it)."""
    p = plan.params
    if p.energy.vertical_j_per_m > 0 or p.hover_s <= 0:
        return 0.0
    extra_s = timing.rtl_loiter_s + timing.landing_s(altitude_m)
    extra_s -= altitude_m / timing.descent_m_s
    return p.energy.measure_j / p.hover_s * extra_s


def launch_grid(n: int, spacing_m: float) -> FloatArray:
    """``(n, 3)`` ENU offsets of a square grid centred on home, row by row.

    ``ceil(sqrt(n))`` columns, rows from north to south, columns west to east;
    neighbours ``spacing_m`` apart, z = 0.
    """
    if n <= 0:
        return np.zeros((0, 3))
    cols = math.ceil(math.sqrt(n))
    rows = math.ceil(n / cols)
    out = np.zeros((n, 3))
    for k in range(n):
        r, c = divmod(k, cols)
        out[k, 0] = (c - (cols - 1) / 2) * spacing_m
        out[k, 1] = ((rows - 1) / 2 - r) * spacing_m
    return out


def _launch(
    plan: Plan, spacing_m: float
) -> tuple[dict[int, GeoPoint], dict[int, tuple[float, float, float]]]:
    sysids = [r.sysid for r in plan.routes]
    given = {p.sysid: p for p in plan.scenario.launch}
    frame, home = plan.frame, plan.scenario.home
    if given:
        missing = [s for s in sysids if s not in given]
        extra = sorted(set(given) - set(sysids))
        if missing or extra:
            what = []
            if missing:
                what.append(f"no launch row for sysid {', '.join(map(str, missing))}")
            if extra:
                what.append(
                    f"launch rows for sysid {', '.join(map(str, extra))}, which "
                    f"the plan does not fly (sysids {sysids[0]}..{sysids[-1]})"
                )
            raise InvalidScenarioError(
                "; ".join(what) + "; give one launch row per vehicle or none"
            )
        points = {s: given[s].position for s in sysids}
        lat_lon_h = np.array(
            [[p.lat_deg, p.lon_deg, home.alt_m] for p in points.values()]
        )
        enu = frame.to_enu(lat_lon_h)
        enu[:, 2] = [p.alt_m for p in points.values()]
    else:
        enu = launch_grid(len(sysids), spacing_m)
        ground = enu.copy()
        geo = frame.to_geodetic(ground)
        points = {
            s: GeoPoint(lat_deg=float(g[0]), lon_deg=float(g[1]), alt_m=0.0)
            for s, g in zip(sysids, geo, strict=True)
        }
    return points, {
        s: (float(e[0]), float(e[1]), float(e[2]))
        for s, e in zip(sysids, enu, strict=True)
    }


CEILING_HEADROOM_M = 5.0
"""The top layer stays this far under the ceiling: an autopilot overshoots a
climb by a few metres, and ArduCopter's altitude fence (``FENCE_ALT_MAX`` =
the ceiling, :mod:`gcs.fence`) sends a vehicle home that touches it (seen on
ArduCopter 4.7 SITL with a layer at the ceiling)."""


def layer_altitudes_m(
    plan: Plan,
    params: SafetyParams,
    launch_enu: Mapping[int, tuple[float, float, float]],
) -> dict[int, float]:
    """``sysid -> cruise altitude above its launch point``: layer (sysid-1) mod K.

    Raises
    ------
    InvalidScenarioError
        The measurement altitude does not fit under the ceiling.
    """
    base = plan.params.altitude_m
    out = {}
    for r in plan.routes:
        ground = launch_enu[r.sysid][2]
        room = params.ceiling_m - CEILING_HEADROOM_M - ground - base
        if room < -1e-9:
            raise InvalidScenarioError(
                f"--ceiling-m {params.ceiling_m:g} leaves less than "
                f"{CEILING_HEADROOM_M:g} m above the measurement altitude {base:g} m "
                f"(sysid {r.sysid}, launch {ground:g} m above home); raise the "
                "ceiling or lower --altitude"
            )
        k = math.floor(room / params.min_separation_m + 1e-9) + 1
        out[r.sysid] = base + params.min_separation_m * ((r.sysid - 1) % k)
    return out


def trajectory(
    plan: Plan,
    timing: Timing,
    sysid: int,
    *,
    launch_enu: tuple[float, float, float],
    altitude_m: float,
) -> Trajectory:
    """The flying part of vehicle ``sysid``'s planned flight (see the module doc).

    ``timing`` must be :func:`planner.timing.retime`'s for the same launch
    point and altitude; knots: leaving and reaching :data:`AIRBORNE_ABOVE_M`,
    the top of the climb, each visit's arrival and departure, back over the
    launch point.
    """
    v = timing.vehicle(sysid)
    climb = timing.climb_m_s
    x0, y0, z0 = launch_enu
    top = z0 + altitude_m
    low = z0 + min(AIRBORNE_ABOVE_M, altitude_m)
    t0 = v.takeoff_s
    times = [t0 + (low - z0) / climb, t0 + altitude_m / climb]
    points = [(x0, y0, low), (x0, y0, top)]
    wps = np.array(plan.route(sysid).waypoints_enu, dtype=np.float64)
    for x, wp in zip(v.visits, wps, strict=True):
        times += [x.arrive_s, x.depart_s]
        points += [(wp[0], wp[1], top)] * 2
    # The RTL: over the launch point, a loiter, the landing (two speeds).
    times.append(v.end_s)
    points.append((x0, y0, top))
    t = v.end_s + timing.rtl_loiter_s
    if timing.rtl_loiter_s > 0:
        times.append(t)
        points.append((x0, y0, top))
    slow = timing.land_alt_low_m
    floor = low - z0
    down = timing.landing_s(altitude_m)
    if floor < slow < altitude_m:
        times.append(t + down - timing.landing_s(slow))
        points.append((x0, y0, z0 + slow))
    times.append(t + down - timing.landing_s(floor))
    points.append((x0, y0, low))
    return Trajectory(sysid=sysid, times_s=np.array(times), points_enu=np.array(points))


def _at(tr: Trajectory, t: FloatArray) -> FloatArray:
    """Positions at times ``t`` (clamped to the flight): linear between knots."""
    times, pts = tr.times_s, tr.points_enu
    i = np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 2)
    span = times[i + 1] - times[i]
    with np.errstate(invalid="ignore", divide="ignore"):
        f = np.where(span > 0, (t - times[i]) / span, 0.0)
    f = np.clip(f, 0.0, 1.0)
    return pts[i] + f[:, None] * (pts[i + 1] - pts[i])


def closest_approach(a: Trajectory, b: Trajectory) -> Approach | None:
    """The exact closest approach of two flights while both fly (None: never both).

    On every interval between consecutive knots of either trajectory both move
    linearly, so ``d(s) = d0 + s (d1 - d0)``, and ``|d(s)|²`` is minimised at
    ``s = clip(-d0·Δ / |Δ|², 0, 1)``.
    """
    lo = max(a.times_s[0], b.times_s[0])
    hi = min(a.times_s[-1], b.times_s[-1])
    if hi < lo:
        return None
    inner = np.concatenate([a.times_s, b.times_s])
    t = np.unique(np.concatenate([[lo, hi], inner[(inner > lo) & (inner < hi)]]))
    pa, pb = _at(a, t), _at(b, t)
    d = pa - pb
    if len(t) == 1:
        k, s, dist = 0, 0.0, float(np.linalg.norm(d[0]))
        when, pos_a, pos_b = float(t[0]), pa[0], pb[0]
    else:
        d0, delta = d[:-1], np.diff(d, axis=0)
        dd = np.einsum("ij,ij->i", delta, delta)
        with np.errstate(invalid="ignore", divide="ignore"):
            s_all = np.where(dd > 0, -np.einsum("ij,ij->i", d0, delta) / dd, 0.0)
        s_all = np.clip(s_all, 0.0, 1.0)
        dist_all = np.linalg.norm(d0 + s_all[:, None] * delta, axis=1)
        k = int(np.argmin(dist_all))
        s, dist = float(s_all[k]), float(dist_all[k])
        when = float(t[k] + s * (t[k + 1] - t[k]))
        pos_a = pa[k] + s * (pa[k + 1] - pa[k])
        pos_b = pb[k] + s * (pb[k + 1] - pb[k])
    mid = (pos_a + pos_b) / 2
    return Approach(
        sysid_a=a.sysid,
        sysid_b=b.sysid,
        distance_m=dist,
        time_s=when,
        place_enu=(float(mid[0]), float(mid[1]), float(mid[2])),
    )


def fleet_closest(trajectories: Sequence[Trajectory]) -> tuple[Approach, ...]:
    """Every pair's closest approach (pairs that never fly together left out),
    closest first."""
    out = []
    for i, a in enumerate(trajectories):
        for b in trajectories[i + 1 :]:
            got = closest_approach(a, b)
            if got is not None:
                out.append(got)
    return tuple(sorted(out, key=lambda x: (x.distance_m, x.sysid_a, x.sysid_b)))


def _clearance(
    tr: Trajectory, others: list[Trajectory], below: float = -math.inf
) -> float:
    """``tr``'s closest approach to any of ``others`` (inf: never together);
    once one pair is under ``below`` that pair's distance (the answer is then
    only known to be under ``below``), and that trajectory moves to the front
    of ``others``: the next shift most likely conflicts with it too."""
    best = math.inf
    for i, o in enumerate(others):
        got = closest_approach(tr, o)
        if got is not None:
            best = min(best, got.distance_m)
            if best < below:
                others.insert(0, others.pop(i))
                break
    return best


def _energies(
    plan: Plan,
    timing: Timing,
    climb_j: float,
    launch_enu: Mapping[int, tuple[float, float, float]],
    altitudes_m: Mapping[int, float],
) -> dict[int, float]:
    """Eq. 5 on the closed tour from each launch point, plus the climb and descent
    (``climb_j * 2 * altitude``, :func:`landing_extra_j`) and any ``--sync``
    hover."""
    e = plan.params.energy
    out = {}
    for r in plan.routes:
        x0, y0, _ = launch_enu[r.sysid]
        xy = np.array(r.waypoints_enu, dtype=np.float64)[:, :2]
        path = np.vstack([[[x0, y0]], xy, [[x0, y0]]])
        length = float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())
        out[r.sysid] = (
            e.move_j_per_m * length
            + e.measure_j * len(r.visits)
            + climb_j * 2.0 * altitudes_m[r.sysid]
            + landing_extra_j(plan, timing, altitudes_m[r.sysid])
            + timing.vehicle(r.sysid).extra_hover_j
        )
    return out


def _stagger(
    tr: Trajectory, placed: Sequence[Trajectory], params: SafetyParams
) -> float:
    """The smallest takeoff delay (a multiple of ``delay_step_s``) at which
    ``tr`` keeps the minimum from every ``placed`` trajectory even when it
    takes off up to ``takeoff_tolerance_s`` earlier or later (the clearance's
    minimum over that window of delays, on the :data:`SHIFT_STEP_S` grid);
    else, within ``max_delay_s``, the delay with the largest such clearance.
    The stagger keeps :data:`PLAN_MARGIN_M` more than the minimum."""
    sep = params.min_separation_m + PLAN_MARGIN_M
    tol = params.takeoff_tolerance_s
    h = SHIFT_STEP_S
    reach = math.ceil(tol / h - 1e-9)
    nominal: dict[int, float] = {}
    # With a bounded delay the best failing delay is chosen by its clearance,
    # so it must be exact; otherwise the first pair under the minimum settles it.
    below = sep - 1e-9 if params.max_delay_s is None else -math.inf
    near = list(placed)

    def at(k: int) -> float:
        if k not in nominal:
            nominal[k] = _clearance(tr.shifted(k * h), near, below)
        return nominal[k]

    # Past every placed vehicle's landing (plus the tolerance) the air is clear.
    clear_after = max((p.times_s[-1] for p in placed), default=0.0)
    limit = clear_after - tr.times_s[0] + params.delay_step_s + tol
    if params.max_delay_s is not None:
        limit = min(limit, params.max_delay_s)
    # The nominal delay first, then outwards: a window fails on its first
    # shift under the minimum, so a failing delay usually costs one check.
    order = sorted(range(-reach, reach + 1), key=abs)
    best_d, best_c = 0.0, -1.0
    d = 0.0
    while True:
        centre = round(d / h)
        c = math.inf
        for j in order:
            c = min(c, at(centre + j))
            if c < sep - 1e-9:
                break
        if c >= sep - 1e-9:
            return d
        if c > best_c:
            best_d, best_c = d, c
        d += params.delay_step_s
        if d > limit + 1e-9:
            return best_d


def deconflict(plan: Plan, timing: Timing, params: SafetyParams) -> Safety:
    """Launch points, cruise layers and takeoff delays for ``plan`` (module doc).

    Parameters
    ----------
    plan, timing
        The plan and its timing (holds as recorded, ``--sync`` padding included).
    params
        Minimum separation, ceiling, launch spacing, delay bound.

    Raises
    ------
    InvalidScenarioError
        Launch rows that do not match the fleet; a ceiling below the
        measurement altitude.
    """
    points, launch_enu = _launch(plan, params.launch_spacing_m)
    alts = layer_altitudes_m(plan, params, launch_enu)
    sysids = [r.sysid for r in plan.routes]
    zero = dict.fromkeys(sysids, 0.0)
    base = retime(plan, timing, launch_enu=launch_enu, altitudes_m=alts, takeoff_s=zero)
    own = {
        s: trajectory(plan, base, s, launch_enu=launch_enu[s], altitude_m=alts[s])
        for s in sysids
    }
    sep = params.min_separation_m
    delays: dict[int, float] = {}
    placed: list[Trajectory] = []
    for s in sysids:
        delays[s] = _stagger(own[s], placed, params)
        placed.append(own[s].shifted(delays[s]))
    final = retime(
        plan, timing, launch_enu=launch_enu, altitudes_m=alts, takeoff_s=delays
    )
    trs = [
        trajectory(plan, final, s, launch_enu=launch_enu[s], altitude_m=alts[s])
        for s in sysids
    ]
    pairs = fleet_closest(trs)
    climb_j = climb_j_per_m(plan)
    home_enu = dict.fromkeys(sysids, (0.0, 0.0, 0.0))
    flat = dict.fromkeys(sysids, plan.params.altitude_m)
    plain = retime(plan, timing, launch_enu=home_enu, altitudes_m=flat, takeoff_s=zero)
    plain_pairs = fleet_closest(
        [
            trajectory(plan, plain, s, launch_enu=home_enu[s], altitude_m=flat[s])
            for s in sysids
        ]
    )
    return Safety(
        params=params,
        launch_points=MappingProxyType(points),
        launch_enu=MappingProxyType(launch_enu),
        altitudes_m=MappingProxyType(alts),
        timing=final,
        closest=pairs[0] if pairs else None,
        conflicts=tuple(p for p in pairs if p.distance_m < sep - 1e-9),
        climb_j_per_m=climb_j,
        energy_j=MappingProxyType(_energies(plan, final, climb_j, launch_enu, alts)),
        baseline_energy_j=MappingProxyType(
            _energies(plan, timing, climb_j, home_enu, flat)
        ),
        baseline_closest=plain_pairs[0] if plain_pairs else None,
    )

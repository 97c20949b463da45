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
- **At scale** (:func:`_staggered`, :func:`closest_and_under`): the same
  delays and the same closest pairs as checking every pair at every shift
  (:func:`_stagger`, :func:`fleet_closest`: the reference the tests compare
  against), but only segments that come near are checked: every trajectory
  is cut into pieces no longer than the minimum separation, pieces are paired
  on a grid of cells (place, and for the closing check also time) a block
  of candidates at a time (no array spans every pair of the fleet), pairs
  whose segments never come within the minimum (plus the plan margin) are
  dropped, and the rest are evaluated exactly, vectorised, at the shifts
  where they share time. 240 UAVs (10 000 targets) took 11-14 s of CPU, more
  than 8 minutes before. A ``stop`` criterion bounds the search
  (:func:`deconflict`): the vehicles it leaves take off one after another's
  landing, which is safe but long.

:class:`Knots`, :func:`segment_minima`, :func:`search_delay` and
:func:`closest_and_under` are shared with :mod:`planner.returns`, which
times an abort's returns with the same search (not in ``__all__``).

Energy: the climbs are charged at ``climb_j_per_m`` per metre up and down
(:func:`climb_j_per_m`: the model's fitted ``vertical_j_per_m``, or, when it is
0 (the paper's model), the hover power over the vertical time the timing
model gives, :func:`landing_extra_j` adding the loiter and the slow end of
the landing), for the plan with and without the safety measures alike.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np
import numpy.typing as npt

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
IntArray = npt.NDArray[np.int64]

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
    ``stagger_cut_sysid``: the first vehicle whose delay the time limit left
    to the fallback (it and every later one take off after all earlier ones
    landed; not recorded in plan.json); None when every delay was searched.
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
    stagger_cut_sysid: int | None = field(default=None)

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
    The stagger keeps :data:`PLAN_MARGIN_M` more than the minimum.

    Every placed trajectory is checked at every shift: the reference that
    :func:`_staggered` (what :func:`deconflict` runs) must agree with."""
    sep = params.min_separation_m + PLAN_MARGIN_M
    h = SHIFT_STEP_S
    nominal: dict[int, float] = {}
    # With a bounded delay the best failing delay is chosen by its clearance,
    # so it must be exact; otherwise the first pair under the minimum settles it.
    below = sep - 1e-9 if params.max_delay_s is None else -math.inf
    near = list(placed)

    def at(k: int) -> float:
        if k not in nominal:
            nominal[k] = _clearance(tr.shifted(k * h), near, below)
        return nominal[k]

    clear_after = max((p.times_s[-1] for p in placed), default=0.0)
    return search_delay(float(tr.times_s[0]), float(clear_after), params, at)


_EPS_M = 1e-6
"""Slack (m) on the pruning radius, far above the rounding of the piece geometry."""
_EPS_T = 1e-6
"""Slack (s) on the pruning's time windows, likewise."""
_BLOCK_PAIRS = 250_000
"""Piece pairs measured at once (bounds the temporaries to tens of MB)."""
_PIECE_S = 2.0
"""The closing check's pieces last at most this long (s): pairs are found
on a grid of place and time, so vehicles the stagger keeps apart in time
are not paired at all."""


@dataclass(frozen=True, slots=True)
class _Pieces:
    """Every trajectory cut into straight pieces of at most ``piece_m``: each
    piece's midpoint, trajectory (``owner``, an index), segment (knot ``seg``
    to ``seg + 1``) and time window (unshifted)."""

    mid: FloatArray
    owner: IntArray
    seg: IntArray
    t0: FloatArray
    t1: FloatArray
    half: FloatArray  # (P, 3): from the midpoint to the piece's end

    @classmethod
    def cut(
        cls, trs: Sequence[Trajectory], piece_m: float, piece_s: float = math.inf
    ) -> _Pieces:
        """Pieces of at most ``piece_m`` and at most ``piece_s`` seconds."""
        parts: list[
            tuple[FloatArray, IntArray, IntArray, FloatArray, FloatArray, FloatArray]
        ] = []
        for o, tr in enumerate(trs):
            p, t = tr.points_enu, tr.times_s
            a, step = p[:-1], np.diff(p, axis=0)
            n = np.ceil(np.linalg.norm(step, axis=1) / piece_m)
            if math.isfinite(piece_s):
                n = np.maximum(n, np.ceil(np.diff(t) / piece_s))
            n = np.maximum(n, 1).astype(np.int64)
            seg = np.repeat(np.arange(len(a), dtype=np.int64), n)
            j = np.arange(int(n.sum())) - np.repeat(np.cumsum(n) - n, n)
            f0, f1 = j / n[seg], (j + 1) / n[seg]
            dt = np.diff(t)[seg]
            mid = a[seg] + ((f0 + f1) / 2)[:, None] * step[seg]
            parts.append(
                (
                    mid,
                    np.full(len(seg), o, dtype=np.int64),
                    seg,
                    t[:-1][seg] + f0 * dt,
                    t[:-1][seg] + f1 * dt,
                    ((f1 - f0) / 2)[:, None] * step[seg],
                )
            )
        if not parts:
            z = np.zeros(0)
            i0 = z.astype(np.int64)
            return cls(np.zeros((0, 3)), i0, i0, z, z, np.zeros((0, 3)))
        mid, owner, seg, t0, t1, half = (
            np.concatenate(x) for x in zip(*parts, strict=True)
        )
        return cls(mid, owner, seg, t0, t1, half)


def _near_pair_blocks(
    pcs: _Pieces, reach_m: float, piece_s: float | None = None
) -> Iterator[tuple[IntArray, IntArray]]:
    """:func:`_near_pairs` in blocks, in its order: each block's candidate
    pairs number at most about :data:`_BLOCK_PAIRS` (one piece's candidates
    are never split), so no temporary spans every pair of the fleet."""
    n = len(pcs.mid)
    if n < 2:
        return
    if piece_s is None:
        coords = pcs.mid / reach_m
    else:
        t_mid = (pcs.t0 + pcs.t1) / 2
        coords = np.column_stack([pcs.mid[:, :2] / reach_m, t_mid / piece_s])
    cell = np.floor(coords).astype(np.int64)
    del coords
    cell -= cell.min(axis=0) - 1  # >= 1: neighbours stay >= 0
    dims = cell.max(axis=0) + 2
    code = (cell[:, 0] * dims[1] + cell[:, 1]) * dims[2] + cell[:, 2]
    del cell
    order = np.argsort(code, kind="stable")
    sorted_code = code[order]
    offsets = [
        (dx, dy, dz)
        for dx in (-1, 0, 1)
        for dy in (-1, 0, 1)
        for dz in (-1, 0, 1)
        if (dx, dy, dz) > (0, 0, 0)
    ]
    reach2 = reach_m * reach_m
    for dx, dy, dz in [(0, 0, 0), *offsets]:
        q = code + (dx * dims[1] + dy) * dims[2] + dz
        lo_all = np.searchsorted(sorted_code, q, side="left")
        cnt_all = np.searchsorted(sorted_code, q, side="right") - lo_all
        del q
        ends = np.cumsum(cnt_all)
        if int(ends[-1]) == 0:
            continue
        # piece ranges [first, last) holding about _BLOCK_PAIRS candidates each
        cuts = np.searchsorted(
            ends, np.arange(_BLOCK_PAIRS, int(ends[-1]), _BLOCK_PAIRS), side="left"
        )
        bounds = np.unique(np.concatenate([[0], cuts + 1, [n]]).clip(0, n))
        for first, last in zip(bounds[:-1].tolist(), bounds[1:].tolist(), strict=True):
            lo, cnt = lo_all[first:last], cnt_all[first:last]
            total = int(cnt.sum())
            if total == 0:
                continue
            i = np.repeat(np.arange(first, last, dtype=np.int64), cnt)
            j = order[
                np.repeat(lo, cnt)
                + np.arange(total)
                - np.repeat(np.cumsum(cnt) - cnt, cnt)
            ]
            keep = pcs.owner[i] != pcs.owner[j]
            if (dx, dy, dz) == (0, 0, 0):
                keep &= i < j
            if piece_s is not None:
                keep &= (pcs.t0[i] <= pcs.t1[j] + _EPS_T) & (
                    pcs.t0[j] <= pcs.t1[i] + _EPS_T
                )
            i, j = i[keep], j[keep]
            d = pcs.mid[i] - pcs.mid[j]
            near = np.einsum("ij,ij->i", d, d) <= reach2
            i, j = i[near], j[near]
            if len(i) == 0:
                continue
            later = pcs.owner[i] > pcs.owner[j]
            yield np.where(later, i, j), np.where(later, j, i)


def _near_pairs(
    pcs: _Pieces, reach_m: float, piece_s: float | None = None
) -> tuple[IntArray, IntArray]:
    """Pieces ``(i, j)`` of different trajectories, ``owner[i] > owner[j]``,
    whose midpoints are at most ``reach_m`` apart and, with ``piece_s`` (the
    pieces' longest duration), whose time windows meet: a grid of ``reach_m``
    cells (east, north, up; or east, north and ``piece_s`` of time), each
    cell joined with itself and half of its neighbours (computed in blocks,
    :func:`_near_pair_blocks`)."""
    blocks = list(_near_pair_blocks(pcs, reach_m, piece_s))
    if not blocks:
        none = np.zeros(0, dtype=np.int64)
        return none, none
    i, j = zip(*blocks, strict=True)
    return np.concatenate(i), np.concatenate(j)


@dataclass(frozen=True, slots=True)
class Knots:
    """Every trajectory's knots in flat arrays (``start[o]``: its first)."""

    times: FloatArray
    points: FloatArray
    start: IntArray

    @classmethod
    def of(cls, trs: Sequence[Trajectory]) -> Knots:
        sizes = [len(tr.times_s) for tr in trs]
        start = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.int64)
        return cls(
            np.concatenate([tr.times_s for tr in trs]),
            np.concatenate([tr.points_enu for tr in trs]),
            start,
        )


def segment_minima(
    kn: Knots,
    a: IntArray,
    shift_a: FloatArray,
    b: IntArray,
    shift_b: FloatArray,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, npt.NDArray[np.bool_]]:
    """Closest approach of segment pairs while both fly: knot indices ``a``
    and ``b`` (into ``kn``, each the first knot of its segment), each
    trajectory ``shift`` seconds later. On their common time both move
    linearly, so the minimum is :func:`closest_approach`'s clipped quadratic.
    Returns the distance, the time, both positions then, and which pairs share
    any time at all."""
    ta0, ta1 = kn.times[a] + shift_a, kn.times[a + 1] + shift_a
    tb0, tb1 = kn.times[b] + shift_b, kn.times[b + 1] + shift_b
    lo, hi = np.maximum(ta0, tb0), np.minimum(ta1, tb1)
    both = hi >= lo

    def at(k: IntArray, t0: FloatArray, t1: FloatArray, t: FloatArray) -> FloatArray:
        span = t1 - t0
        with np.errstate(invalid="ignore", divide="ignore"):
            f = np.where(span > 0, (t - t0) / span, 0.0)
        f = np.clip(f, 0.0, 1.0)
        p0 = kn.points[k]
        out: FloatArray = p0 + f[:, None] * (kn.points[k + 1] - p0)
        return out

    pa_lo, pa_hi = at(a, ta0, ta1, lo), at(a, ta0, ta1, hi)
    pb_lo, pb_hi = at(b, tb0, tb1, lo), at(b, tb0, tb1, hi)
    d0 = pa_lo - pb_lo
    delta = (pa_hi - pb_hi) - d0
    dd = np.einsum("ij,ij->i", delta, delta)
    with np.errstate(invalid="ignore", divide="ignore"):
        s = np.where(dd > 0, -np.einsum("ij,ij->i", d0, delta) / dd, 0.0)
    s = np.clip(s, 0.0, 1.0)
    dist = np.linalg.norm(d0 + s[:, None] * delta, axis=1)
    when = lo + s * (hi - lo)
    pos_a = pa_lo + s[:, None] * (pa_hi - pa_lo)
    pos_b = pb_lo + s[:, None] * (pb_hi - pb_lo)
    return dist, when, pos_a, pos_b, both


def search_delay(
    start_s: float,
    clear_after_s: float,
    params: SafetyParams,
    at: Callable[[int], float],
) -> float:
    """:func:`_stagger`'s search over delays, given ``at(k)``: the clearance
    when the vehicle takes off ``k`` :data:`SHIFT_STEP_S` later (exact when
    under the minimum; any value at or above it otherwise). ``start_s``: the
    vehicle's first airborne time undelayed; ``clear_after_s``: the last
    landing of the vehicles scheduled before it."""
    sep = params.min_separation_m + PLAN_MARGIN_M
    tol = params.takeoff_tolerance_s
    h = SHIFT_STEP_S
    reach = math.ceil(tol / h - 1e-9)
    # Past every placed vehicle's landing (plus the tolerance and the shift
    # grid's rounding) the air is clear: an unbounded search ends there.
    limit = clear_after_s - start_s + params.delay_step_s + tol + 2 * h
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


def _after_all_s(start_s: float, clear_after_s: float, params: SafetyParams) -> float:
    """The fallback delay: the first multiple of the delay step at which the
    vehicle, even ``takeoff_tolerance_s`` early, takes off after every
    vehicle scheduled before it has landed (within ``max_delay_s``)."""
    need = clear_after_s - start_s + params.takeoff_tolerance_s + 2 * SHIFT_STEP_S
    d = max(math.ceil(need / params.delay_step_s), 0) * params.delay_step_s
    return d if params.max_delay_s is None else min(d, params.max_delay_s)


def _piece_distances(pcs: _Pieces, i: IntArray, j: IntArray) -> FloatArray:
    """The least distance between pieces ``i`` and ``j`` (straight segments,
    whenever each is flown): the interior closest points where both lie
    inside, else the nearest of the four end-to-segment distances."""
    p0, u = pcs.mid[i] - pcs.half[i], 2 * pcs.half[i]
    q0, v = pcs.mid[j] - pcs.half[j], 2 * pcs.half[j]

    def to_segment(x: FloatArray, a: FloatArray, d: FloatArray) -> FloatArray:
        dd = np.einsum("ij,ij->i", d, d)
        with np.errstate(invalid="ignore", divide="ignore"):
            f = np.where(dd > 0, np.einsum("ij,ij->i", x - a, d) / dd, 0.0)
        gap: FloatArray = np.linalg.norm(
            x - (a + np.clip(f, 0.0, 1.0)[:, None] * d), axis=1
        )
        return gap

    best = np.minimum.reduce(
        [
            to_segment(p0, q0, v),
            to_segment(p0 + u, q0, v),
            to_segment(q0, p0, u),
            to_segment(q0 + v, p0, u),
        ]
    )
    w = p0 - q0
    a, b, c = (np.einsum("ij,ij->i", x, y) for x, y in ((u, u), (u, v), (v, v)))
    d, e = np.einsum("ij,ij->i", u, w), np.einsum("ij,ij->i", v, w)
    den = a * c - b * b
    with np.errstate(invalid="ignore", divide="ignore"):
        sa = np.where(den > 1e-12 * a * c, (b * e - c * d) / den, -1.0)
        tb = np.where(den > 1e-12 * a * c, (a * e - b * d) / den, -1.0)
    inside = (sa >= 0) & (sa <= 1) & (tb >= 0) & (tb <= 1)
    gap = np.linalg.norm(w + sa[:, None] * u - tb[:, None] * v, axis=1)
    out: FloatArray = np.where(inside, np.minimum(best, gap), best)
    return out


def _window_extremes(
    key: IntArray, lo: FloatArray, hi: FloatArray
) -> tuple[IntArray, FloatArray, FloatArray]:
    """The distinct ``key`` values, sorted, each with the least of its ``lo``
    and the greatest of its ``hi``."""
    uniq, inv = np.unique(key, return_inverse=True)
    least = np.full(len(uniq), math.inf)
    most = np.full(len(uniq), -math.inf)
    np.minimum.at(least, inv, lo)
    np.maximum.at(most, inv, hi)
    return uniq, least, most


@dataclass(frozen=True, slots=True)
class _NearSegments:
    """Segment pairs of two trajectories that come within reach somewhere:
    the first knots ``knot_a`` of the later trajectory (``owner_a``) and
    ``knot_b`` of the earlier one (into :class:`Knots`), and the window
    ``[lo_s, hi_s]`` of delays of the later relative to the earlier at which
    some pair of their near pieces shares time; sorted by ``owner_a``."""

    owner_a: IntArray
    owner_b: IntArray
    knot_a: IntArray
    knot_b: IntArray
    lo_s: FloatArray
    hi_s: FloatArray

    @classmethod
    def find(
        cls, pcs: _Pieces, kn: Knots, reach_m: float, within_m: float
    ) -> _NearSegments:
        # Of the near pairs, only pieces that really come within_m of each
        # other, a block at a time (each needs a dozen (n, 3) temporaries);
        # each block's segment pairs reduced to their windows' extremes at
        # once, so what is kept is the segment pairs, not the piece pairs.
        n_knots = len(kn.times)
        keys: list[IntArray] = []
        los: list[FloatArray] = []
        his: list[FloatArray] = []
        for block_later, block_earlier in _near_pair_blocks(pcs, reach_m):
            for first in range(0, len(block_later), _BLOCK_PAIRS):
                later = block_later[first : first + _BLOCK_PAIRS]
                earlier = block_earlier[first : first + _BLOCK_PAIRS]
                keep = _piece_distances(pcs, later, earlier) <= within_m + _EPS_M
                later, earlier = later[keep], earlier[keep]
                if len(later) == 0:
                    continue
                ka = kn.start[pcs.owner[later]] + pcs.seg[later]
                kb = kn.start[pcs.owner[earlier]] + pcs.seg[earlier]
                key, lo, hi = _window_extremes(
                    ka * n_knots + kb,
                    pcs.t0[earlier] - pcs.t1[later],
                    pcs.t1[earlier] - pcs.t0[later],
                )
                keys.append(key)
                los.append(lo)
                his.append(hi)
        if keys:
            uniq, lo, hi = _window_extremes(
                np.concatenate(keys), np.concatenate(los), np.concatenate(his)
            )
        else:
            uniq, lo, hi = np.zeros(0, dtype=np.int64), np.zeros(0), np.zeros(0)
        ka, kb = uniq // n_knots, uniq % n_knots
        owner = np.repeat(
            np.arange(len(kn.start), dtype=np.int64),
            np.diff([*kn.start, len(kn.times)]),
        )
        oa, ob = owner[ka], owner[kb]
        by = np.argsort(oa, kind="stable")
        return cls(oa[by], ob[by], ka[by], kb[by], lo[by], hi[by])


def _shift_clearances(
    kn: Knots, near: _NearSegments, sel: slice, delays: FloatArray
) -> tuple[int, FloatArray]:
    """The later trajectory's clearance from the scheduled ones (delayed by
    ``delays``) at every shift ``k`` :data:`SHIFT_STEP_S` at which its near
    segments ``near[sel]`` can meet them: ``(k_min, clearance[k - k_min])``,
    inf where none can; exact wherever the pruning radius could matter."""
    h = SHIFT_STEP_S
    db = delays[near.owner_b[sel]]
    k0 = np.ceil((near.lo_s[sel] + db - _EPS_T) / h).astype(np.int64)
    k1 = np.floor((near.hi_s[sel] + db + _EPS_T) / h).astype(np.int64)
    cnt = np.maximum(k1 - k0 + 1, 0)
    total = int(cnt.sum())
    if total == 0:
        return 0, np.zeros(0)
    pair = np.repeat(np.arange(len(k0)), cnt)
    k = np.repeat(k0, cnt) + np.arange(total) - np.repeat(np.cumsum(cnt) - cnt, cnt)
    dist, *_, both = segment_minima(
        kn, near.knot_a[sel][pair], k * h, near.knot_b[sel][pair], db[pair]
    )
    k_min = int(k.min())
    clear = np.full(int(k.max()) - k_min + 1, math.inf)
    np.minimum.at(clear, k[both] - k_min, dist[both])
    return k_min, clear


def _staggered(
    trs: Sequence[Trajectory],
    params: SafetyParams,
    stop: Callable[[], bool] | None = None,
) -> tuple[list[float], int | None]:
    """Every vehicle's takeoff delay, in order (:func:`_stagger` on each
    against those before it, the same delays), with the pairs that can come
    within reach found first: each trajectory is cut into pieces no longer
    than the minimum separation, and only segments with pieces whose
    midpoints are within twice it (plus the plan margin) are checked,
    exactly, at the shifts where those pieces share time.

    ``stop`` is polled before each vehicle; once it is true, that vehicle and
    every later one take off after all earlier ones have landed
    (:func:`_after_all_s`: safe, but long). Returns the delays and the index
    of the first vehicle so delayed (None: all searched).
    """
    n = len(trs)
    piece_m = params.min_separation_m
    reach_m = params.min_separation_m + PLAN_MARGIN_M + piece_m + _EPS_M
    kn = Knots.of(trs)
    near = _NearSegments.find(
        _Pieces.cut(trs, piece_m), kn, reach_m, params.min_separation_m + PLAN_MARGIN_M
    )
    bounds = np.searchsorted(near.owner_a, np.arange(n + 1))
    delays = np.zeros(n)
    ends = np.array([tr.times_s[-1] for tr in trs])
    cut: int | None = None
    for a, tr in enumerate(trs):
        start = float(tr.times_s[0])
        clear_after = float((ends[:a] + delays[:a]).max()) if a else 0.0
        if cut is None and stop is not None and stop():
            cut = a
        if cut is not None:
            delays[a] = _after_all_s(start, clear_after, params)
            continue
        sel = slice(int(bounds[a]), int(bounds[a + 1]))
        k_min, clear = _shift_clearances(kn, near, sel, delays)

        def at(k: int, k_min: int = k_min, clear: FloatArray = clear) -> float:
            i = k - k_min
            return float(clear[i]) if 0 <= i < len(clear) else math.inf

        delays[a] = search_delay(start, clear_after, params, at)
    return [float(x) for x in delays], cut


def _near_minima(trs: Sequence[Trajectory], radius_m: float) -> list[Approach]:
    """Each pair's closest approach (pairs in index order), exact for every
    pair that comes within ``radius_m``; pairs not listed stay farther."""
    piece_m = radius_m / 2
    pcs = _Pieces.cut(trs, piece_m, _PIECE_S)
    kn = Knots.of(trs)
    later, earlier = _near_pairs(pcs, radius_m + piece_m + _EPS_M, _PIECE_S)
    if len(later) == 0:
        return []
    oa, ob = pcs.owner[earlier], pcs.owner[later]
    ka = kn.start[oa] + pcs.seg[earlier]
    kb = kn.start[ob] + pcs.seg[later]
    _, first = np.unique(ka * len(kn.times) + kb, return_index=True)
    oa, ob, ka, kb = oa[first], ob[first], ka[first], kb[first]
    zero = np.zeros(len(ka))
    dist, when, pos_a, pos_b, both = segment_minima(kn, ka, zero, kb, zero)
    oa, ob, dist, when = oa[both], ob[both], dist[both], when[both]
    pos_a, pos_b = pos_a[both], pos_b[both]
    pair = oa * len(trs) + ob
    # per pair its smallest distance, the earliest on ties (as closest_approach)
    order = np.lexsort((when, dist, pair))
    keep = (
        order[np.r_[True, pair[order][1:] != pair[order][:-1]]] if len(order) else order
    )
    out = []
    for k in keep.tolist():
        mid = (pos_a[k] + pos_b[k]) / 2
        out.append(
            Approach(
                sysid_a=trs[int(oa[k])].sysid,
                sysid_b=trs[int(ob[k])].sysid,
                distance_m=float(dist[k]),
                time_s=float(when[k]),
                place_enu=(float(mid[0]), float(mid[1]), float(mid[2])),
            )
        )
    return out


def closest_and_under(
    trs: Sequence[Trajectory], under_m: float | None
) -> tuple[Approach | None, tuple[Approach, ...]]:
    """What :func:`fleet_closest` gives ``deconflict``: the closest pair, and
    (with ``under_m``) every pair closer than it, closest first; only pairs
    that come near are computed (:func:`_near_minima`, the radius growing
    until it holds the closest pair; all pairs past the fleet's extent)."""
    if len(trs) < 2:
        return None, ()
    first = closest_approach(trs[0], trs[1])
    if under_m is None and first is not None and first.distance_m == 0.0:
        return first, ()  # nothing is closer, and ties go to the smallest sysids
    pts = np.concatenate([tr.points_enu for tr in trs])
    extent = float(np.linalg.norm(pts.max(axis=0) - pts.min(axis=0)))
    radius = 2.0 * max(under_m or 0.0, 1.0)
    while radius <= 4 * extent:
        found = sorted(
            _near_minima(trs, radius),
            key=lambda x: (x.distance_m, x.sysid_a, x.sysid_b),
        )
        if found and found[0].distance_m <= radius:
            under = (
                ()
                if under_m is None
                else tuple(x for x in found if x.distance_m < under_m - 1e-9)
            )
            return found[0], under
        radius *= 4
    every = fleet_closest(trs)
    closest = every[0] if every else None
    if under_m is None:
        return closest, ()
    return closest, tuple(x for x in every if x.distance_m < under_m - 1e-9)


def deconflict(
    plan: Plan,
    timing: Timing,
    params: SafetyParams,
    *,
    stop: Callable[[], bool] | None = None,
) -> Safety:
    """Launch points, cruise layers and takeoff delays for ``plan`` (module doc).

    Parameters
    ----------
    plan, timing
        The plan and its timing (holds as recorded, ``--sync`` padding included).
    params
        Minimum separation, ceiling, launch spacing, delay bound.
    stop
        Polled before each vehicle's delay search (``gcs plan``'s time
        limit); once it is true that vehicle and every later one take off
        after all earlier ones have landed: safe, but a much longer stagger
        (:attr:`Safety.stagger_cut_sysid` names the first). The closing 4-D
        check runs in full either way.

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
    found, cut = _staggered([own[s] for s in sysids], params, stop)
    delays = dict(zip(sysids, found, strict=True))
    final = retime(
        plan, timing, launch_enu=launch_enu, altitudes_m=alts, takeoff_s=delays
    )
    trs = [
        trajectory(plan, final, s, launch_enu=launch_enu[s], altitude_m=alts[s])
        for s in sysids
    ]
    closest, conflicts = closest_and_under(trs, sep)
    climb_j = climb_j_per_m(plan)
    home_enu = dict.fromkeys(sysids, (0.0, 0.0, 0.0))
    flat = dict.fromkeys(sysids, plan.params.altitude_m)
    plain = retime(plan, timing, launch_enu=home_enu, altitudes_m=flat, takeoff_s=zero)
    plain_closest, _ = closest_and_under(
        [
            trajectory(plan, plain, s, launch_enu=home_enu[s], altitude_m=flat[s])
            for s in sysids
        ],
        None,
    )
    return Safety(
        params=params,
        launch_points=MappingProxyType(points),
        launch_enu=MappingProxyType(launch_enu),
        altitudes_m=MappingProxyType(alts),
        timing=final,
        closest=closest,
        conflicts=conflicts,
        climb_j_per_m=climb_j,
        energy_j=MappingProxyType(_energies(plan, final, climb_j, launch_enu, alts)),
        baseline_energy_j=MappingProxyType(
            _energies(plan, timing, climb_j, home_enu, flat)
        ),
        baseline_closest=plain_closest,
        stagger_cut_sysid=None if cut is None else sysids[cut],
    )

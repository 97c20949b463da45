"""How close the vehicles come to each other in flight, from their own reports.

:class:`ProximityMonitor` is a pure state machine: it is fed each vehicle's
position reports (GLOBAL_POSITION_INT turned into ENU metres of one frame, the
vehicle's height above its own home, and the time on one clock for all
vehicles: the time the gcs received it) and returns a warning
(:class:`Approach`) when a pair comes within ``warn_factor`` times the minimum
separation. It keeps the closest approach of the flight (:attr:`closest`).

Report times: a report is stamped with the vehicle's own ``time_boot_ms``
mapped onto the gcs's clock by :class:`BootClock` (a least-squares line through
every ``(time_boot_ms, received)`` pair of that vehicle), not with the time it
arrived: arrival jitters by milliseconds, which a simulator running 100 times
faster than real time turns into a second of flight (5 m at cruise speed),
while the vehicle's clock says exactly when it was there.

Each vehicle's track is its reports joined by straight lines (the position
interpolated between two reports). A pair is compared over the times both
tracks cover: between consecutive report times of either vehicle both move
along a straight line, so their distance there is the norm of an affine
function of time and its minimum has a closed form (no report time is needed
at the moment they pass). A pair counts only while both vehicles are more than
:data:`MIN_HEIGHT_M` above their own home (the height interpolated the same
way): vehicles on the ground or lifting off from neighbouring launch points
are not a conflict. Between two reports of one vehicle more than
``max_gap_s`` apart (a link dropout) nothing is interpolated.

Reports of one vehicle must come in time order (one not later than its last
is ignored); once every vehicle has reported, different vehicles' reports may
interleave in any order within ``max_gap_s`` (receive times are in order
anyway): a pair is compared up to the latest time both have reported.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Collection, Iterable
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import common as mavlink2

from gcs.mavlink import global_position
from gcs.vehicle_clock import BootClock
from planner.types import GeoPoint

__all__ = [
    "MAX_GAP_S",
    "MIN_HEIGHT_M",
    "WARN_FACTOR",
    "Approach",
    "FlatFrame",
    "ProximityMonitor",
    "approach_text",
    "closest_in_tlog",
    "position_feed",
]

MIN_HEIGHT_M = 2.0
"""A vehicle counts once it is more than this above its own home."""
WARN_FACTOR = 1.5
"""Warn when a pair comes within this many times the minimum separation."""
MAX_GAP_S = 2.0
"""No interpolation between two reports of one vehicle further apart."""
_REARM_FACTOR = 1.2
"""A pair warned about is warned about again only after it has been this many
times the warning distance apart (no warning per report while it hovers at
the threshold)."""

Vec3 = tuple[float, float, float]


@dataclass(frozen=True, slots=True, kw_only=True)
class Approach:
    """Two vehicles ``distance_m`` apart at ``time_s``; ``midpoint_enu`` is
    halfway between them (ENU metres of the monitor's frame)."""

    sysids: tuple[int, int]
    distance_m: float
    time_s: float
    midpoint_enu: Vec3


@dataclass(frozen=True, slots=True)
class _Fix:
    time_s: float
    enu: Vec3
    height_m: float


@dataclass(slots=True)
class _Pair:
    done_s: float = -math.inf
    warned: bool = False
    below: bool = False


def _lerp(a: Vec3, b: Vec3, f: float) -> Vec3:
    return (
        a[0] + f * (b[0] - a[0]),
        a[1] + f * (b[1] - a[1]),
        a[2] + f * (b[2] - a[2]),
    )


def _at(track: list[_Fix], i: int, t: float) -> tuple[Vec3, float]:
    """Position and height at ``t`` in ``track[i]..track[i + 1]``."""
    p, q = track[i], track[i + 1]
    f = (t - p.time_s) / (q.time_s - p.time_s)
    return _lerp(p.enu, q.enu, f), p.height_m + f * (q.height_m - p.height_m)


def _index_at(track: list[_Fix], t: float) -> int | None:
    """The last report at or before ``t`` (None: ``t`` is before the first)."""
    found = None
    for i, f in enumerate(track):
        if f.time_s > t:
            break
        found = i
    return found


def _box_gap_m(a: list[_Fix], start: float, end: float, b: list[_Fix]) -> float:
    """A lower bound on the pair's distance over [start, end]: the gap between
    the bounding boxes of the reports that span it (an interpolated position
    lies between two of them)."""
    boxes = []
    for track in (a, b):
        first = _index_at(track, start) or 0
        last = first
        while last + 1 < len(track) and track[last].time_s < end:
            last += 1
        pts = [f.enu for f in track[first : last + 1]]
        boxes.append(
            (
                tuple(min(p[k] for p in pts) for k in range(3)),
                tuple(max(p[k] for p in pts) for k in range(3)),
            )
        )
    (lo_a, hi_a), (lo_b, hi_b) = boxes
    return math.sqrt(
        sum(max(0.0, lo_b[k] - hi_a[k], lo_a[k] - hi_b[k]) ** 2 for k in range(3))
    )


def _above(
    h0: float, h1: float, t0: float, t1: float, floor: float
) -> tuple[float, float] | None:
    """The part of [t0, t1] where a height going linearly from h0 to h1 is
    above ``floor`` (its closure), or None."""
    if h0 > floor and h1 > floor:
        return t0, t1
    if h0 <= floor and h1 <= floor:
        return None
    tc = t0 + (floor - h0) / (h1 - h0) * (t1 - t0)
    return (tc, t1) if h1 > floor else (t0, tc)


@dataclass(slots=True, kw_only=True)
class ProximityMonitor:
    """The closest approach of every pair of vehicles, fed their reports.

    ``min_separation_m``: the minimum separation; a pair within
    ``warn_factor`` times it is warned about (once, until it has opened up
    again). ``min_height_m`` and ``max_gap_s``: see the module docstring.

    Raises
    ------
    ValueError
        A distance or factor that is not a finite positive number.
    """

    min_separation_m: float
    warn_factor: float = WARN_FACTOR
    min_height_m: float = MIN_HEIGHT_M
    max_gap_s: float = MAX_GAP_S
    closest: Approach | None = None
    """The closest approach so far (None: no pair both airborne yet)."""
    pair_closest: dict[tuple[int, int], Approach] = field(default_factory=dict)
    """Each pair's closest approach so far, among the stretches compared in
    full (see :meth:`update`): exact for every pair that came within the
    warning distance, and for the closest pair; for a pair always further
    apart, possibly missing or above its true minimum."""
    reports: int = 0
    _tracks: dict[int, list[_Fix]] = field(default_factory=dict)
    _pairs: dict[tuple[int, int], _Pair] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in ("min_separation_m", "warn_factor", "max_gap_s"):
            value = getattr(self, name)
            finite = math.isfinite(value) or name == "max_gap_s"
            if not finite or not value > 0:
                raise ValueError(f"{name} must be a number > 0, got {value!r}")

    @property
    def warn_m(self) -> float:
        """The distance under which a pair is warned about."""
        return self.warn_factor * self.min_separation_m

    def feed(self, sysid: int, time_s: float, enu: Vec3, height_m: float) -> None:
        """One report of vehicle ``sysid``: at ``time_s`` it is at ``enu``,
        ``height_m`` above its own home (compared on the next :meth:`update`)."""
        if not all(math.isfinite(v) for v in (time_s, *enu, height_m)):
            return
        track = self._tracks.setdefault(sysid, [])
        if track and time_s <= track[-1].time_s:
            return
        track.append(
            _Fix(time_s, (float(enu[0]), float(enu[1]), float(enu[2])), height_m)
        )
        self.reports += 1

    def update(self) -> list[Approach]:
        """Compare every pair up to the latest time both have reported.
        Returns the warnings: the closest point of each pair that came within
        :attr:`warn_m` (and again below the minimum) since its last warning.

        A pair's new stretch whose reports' bounding boxes are further apart
        than everything it could still tell (the closest approach so far,
        and the warning and minimum distances it has not crossed in this
        episode) is not compared report by report: at 12 vehicles reporting
        500 times a wall second (a simulator at 100 x) the exact comparison of
        every pair would not keep up."""
        warnings: list[Approach] = []
        ids = sorted(self._tracks)
        for i, a in enumerate(ids):
            for b in ids[i + 1 :]:
                found = self._compare((a, b))
                if found is not None:
                    warnings.append(found)
        for sysid in ids:
            self._prune(sysid)
        return warnings

    def _needed_m(self, pair: _Pair) -> float:
        """Below what distance a stretch of this pair could tell us anything."""
        needed = math.inf if self.closest is None else self.closest.distance_m
        if self.closest is None:
            return needed
        if not pair.warned:
            needed = max(needed, self.warn_m)
        if not pair.below:
            needed = max(needed, self.min_separation_m)
        return needed

    def _compare(self, key: tuple[int, int]) -> Approach | None:
        a, b = self._tracks[key[0]], self._tracks[key[1]]
        pair = self._pairs.setdefault(key, _Pair())
        start = max(pair.done_s, a[0].time_s, b[0].time_s)
        end = min(a[-1].time_s, b[-1].time_s)
        if end <= start:
            return None
        pair.done_s = end
        if _box_gap_m(a, start, end, b) > self._needed_m(pair):
            return self._warn(pair, None, self._distance_at(a, b, end))
        times = sorted(
            {start, end}
            | {f.time_s for f in a if start < f.time_s < end}
            | {f.time_s for f in b if start < f.time_s < end}
        )
        best: Approach | None = None
        last_d: float | None = None
        ia = ib = 0
        for t0, t1 in itertools.pairwise(times):
            while a[ia + 1].time_s < t1:
                ia += 1
            while b[ib + 1].time_s < t1:
                ib += 1
            if (
                a[ia + 1].time_s - a[ia].time_s > self.max_gap_s
                or b[ib + 1].time_s - b[ib].time_s > self.max_gap_s
            ):
                last_d = None
                continue
            found = self._segment(key, a, ia, b, ib, t0, t1)
            if found is None:
                last_d = None
                continue
            seg, d_end = found
            last_d = d_end
            if best is None or seg.distance_m < best.distance_m:
                best = seg
        if best is None:
            return None
        if (
            held := self.pair_closest.get(key)
        ) is None or best.distance_m < held.distance_m:
            self.pair_closest[key] = best
        if self.closest is None or best.distance_m < self.closest.distance_m:
            self.closest = best
        return self._warn(pair, best, last_d)

    def _segment(
        self,
        key: tuple[int, int],
        a: list[_Fix],
        ia: int,
        b: list[_Fix],
        ib: int,
        t0: float,
        t1: float,
    ) -> tuple[Approach, float] | None:
        """The closest point of the pair on [t0, t1] (both on straight lines
        there) while both are above the floor; and the distance at t1 (inf
        when one is not)."""
        pa0, ha0 = _at(a, ia, t0)
        pa1, ha1 = _at(a, ia, t1)
        pb0, hb0 = _at(b, ib, t0)
        pb1, hb1 = _at(b, ib, t1)
        up_a = _above(ha0, ha1, t0, t1, self.min_height_m)
        up_b = _above(hb0, hb1, t0, t1, self.min_height_m)
        if up_a is None or up_b is None:
            return None
        lo, hi = max(up_a[0], up_b[0]), min(up_a[1], up_b[1])
        if hi <= lo:
            return None
        r0 = (pa0[0] - pb0[0], pa0[1] - pb0[1], pa0[2] - pb0[2])
        r1 = (pa1[0] - pb1[0], pa1[1] - pb1[1], pa1[2] - pb1[2])
        dr = (r1[0] - r0[0], r1[1] - r0[1], r1[2] - r0[2])
        span = t1 - t0
        f_lo, f_hi = (lo - t0) / span, (hi - t0) / span
        dd = dr[0] ** 2 + dr[1] ** 2 + dr[2] ** 2
        f = f_lo if dd == 0 else -(r0[0] * dr[0] + r0[1] * dr[1] + r0[2] * dr[2]) / dd
        f = min(max(f, f_lo), f_hi)
        r = _lerp(r0, r1, f)
        pa, pb = _lerp(pa0, pa1, f), _lerp(pb0, pb1, f)
        mid = ((pa[0] + pb[0]) / 2, (pa[1] + pb[1]) / 2, (pa[2] + pb[2]) / 2)
        seg = Approach(
            sysids=key,
            distance_m=math.hypot(*r),
            time_s=t0 + f * span,
            midpoint_enu=mid,
        )
        d_end = math.hypot(*_lerp(r0, r1, f_hi)) if f_hi == 1.0 else math.inf
        return seg, d_end

    def _distance_at(self, a: list[_Fix], b: list[_Fix], t: float) -> float | None:
        """The pair's distance at ``t`` (None: one of them is not above the
        floor then, or its reports around ``t`` are further apart than the
        gap)."""
        points = []
        for track in (a, b):
            i = _index_at(track, t)
            if i is None:
                return None
            if i + 1 < len(track):
                if track[i + 1].time_s - track[i].time_s > self.max_gap_s:
                    return None
                pos, h = _at(track, i, t)
            else:
                pos, h = track[i].enu, track[i].height_m
            if h <= self.min_height_m:
                return None
            points.append(pos)
        return math.dist(points[0], points[1])

    def _warn(
        self, pair: _Pair, best: Approach | None, last_d: float | None
    ) -> Approach | None:
        out: Approach | None = None
        if best is not None and best.distance_m < self.warn_m and not pair.warned:
            pair.warned = True
            out = best
        if (
            best is not None
            and best.distance_m < self.min_separation_m
            and not pair.below
        ):
            pair.below = True
            out = best
        if pair.warned and (last_d is None or last_d > _REARM_FACTOR * self.warn_m):
            pair.warned = pair.below = False
        return out

    def _prune(self, sysid: int) -> None:
        """Forget the reports every pair with ``sysid`` is done with (keep the
        last one at or before that time: the next segment starts there), and
        those more than ``max_gap_s`` older than its last: a silent vehicle's
        next report, if it comes, is past the gap (so the track of a vehicle
        flying beside a dead one does not grow for the rest of the flight)."""
        track = self._tracks[sysid]
        done = min(
            (p.done_s for k, p in self._pairs.items() if sysid in k), default=-math.inf
        )
        done = max(done, track[-1].time_s - self.max_gap_s)
        keep = 0
        while keep + 1 < len(track) and track[keep + 1].time_s <= done:
            keep += 1
        if keep:
            del track[:keep]


class FlatFrame:
    """East, north, up metres around ``origin`` on the ellipsoid's local
    radii (WGS84): cheap enough for every report of a fleet, and within
    millimetres of the tangent plane for the separation of two vehicles a few
    kilometres from home (the scale changes by about 3e-4 per 3 km)."""

    __slots__ = ("_east_m_per_deg", "_north_m_per_deg", "origin")

    def __init__(self, origin: GeoPoint) -> None:
        self.origin = origin
        phi = math.radians(origin.lat_deg)
        a, e2 = 6_378_137.0, 6.694379990141e-3
        w = math.sqrt(1.0 - e2 * math.sin(phi) ** 2)
        self._north_m_per_deg = math.radians(a * (1.0 - e2) / w**3)
        self._east_m_per_deg = math.radians(a / w * math.cos(phi))

    def to_enu(self, lat_deg: float, lon_deg: float, alt_m: float) -> Vec3:
        o = self.origin
        return (
            (lon_deg - o.lon_deg) * self._east_m_per_deg,
            (lat_deg - o.lat_deg) * self._north_m_per_deg,
            alt_m - o.alt_m,
        )

    def to_geodetic(self, enu: Vec3) -> Vec3:
        o = self.origin
        return (
            o.lat_deg + enu[1] / self._north_m_per_deg,
            o.lon_deg + enu[0] / self._east_m_per_deg,
            o.alt_m + enu[2],
        )


def approach_text(a: Approach, frame: FlatFrame, *, t0_s: float = 0.0) -> str:
    """``sysid 1 and 2: 7.9 m apart at t+12.3 s over 47.3977450, 8.5456010,
    588.0 m AMSL`` (the time from ``t0_s``; the midpoint between them)."""
    lat, lon, alt = frame.to_geodetic(a.midpoint_enu)
    return (
        f"sysid {a.sysids[0]} and {a.sysids[1]}: {a.distance_m:.1f} m apart at "
        f"t+{a.time_s - t0_s:.1f} s over {lat:.7f}, {lon:.7f}, {alt:.1f} m AMSL"
    )


def position_feed(
    monitor: ProximityMonitor, frame: FlatFrame, sysids: Collection[int]
) -> Callable[[int, mavlink2.MAVLink_message, float], None]:
    """A message handler ``(sysid, msg, time_s)`` that feeds ``monitor`` the
    GLOBAL_POSITION_INT of the vehicles in ``sysids`` (lat, lon and ``alt``
    AMSL in ``frame``; ``relative_alt`` as the height above its home), each
    stamped by its vehicle's :class:`BootClock`; the caller asks
    :meth:`ProximityMonitor.update` for the warnings."""
    clocks: dict[int, BootClock] = {}

    def handle(sysid: int, msg: mavlink2.MAVLink_message, time_s: float) -> None:
        if sysid not in sysids or not isinstance(
            msg, mavlink2.MAVLink_global_position_int_message
        ):
            return
        clock = clocks.setdefault(sysid, BootClock())
        boot_ms = int(msg.time_boot_ms)
        clock.observe(boot_ms, time_s)
        _feed_fix(monitor, frame, sysid, msg, clock.at(boot_ms, time_s))

    return handle


def _feed_fix(
    monitor: ProximityMonitor,
    frame: FlatFrame,
    sysid: int,
    msg: mavlink2.MAVLink_global_position_int_message,
    time_s: float,
) -> None:
    g = global_position(msg)
    if not g.estimated:
        return  # no position estimate yet
    enu = frame.to_enu(g.lat_deg, g.lon_deg, g.alt_m)
    monitor.feed(sysid, time_s, enu, g.relative_alt_m)


def closest_in_tlog(
    messages: Iterable[tuple[float, mavlink2.MAVLink_message]],
    monitor: ProximityMonitor,
    frame: FlatFrame,
    sysids: Collection[int],
) -> Approach | None:
    """The closest approach of a recorded flight: ``messages`` are
    ``(received s, message)`` (a tlog's, :func:`gcs.tlog.iter_tlog_messages`
    in seconds); each vehicle's clock is fitted on the whole flight first
    (:class:`BootClock`), then its fixes are fed to ``monitor`` in time order."""
    clocks: dict[int, BootClock] = {}
    fixes: list[tuple[float, int, mavlink2.MAVLink_global_position_int_message]] = []
    for received_s, msg in messages:
        sysid = int(msg.get_srcSystem())
        if sysid in sysids and isinstance(
            msg, mavlink2.MAVLink_global_position_int_message
        ):
            clock = clocks.setdefault(sysid, BootClock())
            clock.observe(int(msg.time_boot_ms), received_s)
            fixes.append((received_s, sysid, msg))
    stamped = sorted(
        (clocks[s].at(int(m.time_boot_ms), r), s, k)
        for k, (r, s, m) in enumerate(fixes)
    )
    for i, (t, s, k) in enumerate(stamped):
        _feed_fix(monitor, frame, s, fixes[k][2], t)
        if i % 64 == 63:
            monitor.update()
    monitor.update()
    return monitor.closest

"""RSSI measurements: geotag, attribute and dedupe them into the journal.

:class:`Collector` is the one measurement pipeline of the gcs: the live
flight feeds it the messages its links decode (``gcs fly``), and a telemetry
log is replayed through it message by message with the log's timestamps as
its clock (:mod:`gcs.tlog_samples`, ``gcs locate --tlog``), so both give the
same samples, geotags and attribution.

It turns each ``NAMED_VALUE_FLOAT name="RSSI<beacon>"`` (and each
``DEBUG_VECT`` replay of one, :mod:`gcs.delivery`) into a journal record
(:class:`gcs.journal.Sample`, ``out/measurements.jsonl``): geotagged with the
vehicle's ``GLOBAL_POSITION_INT`` at the sample's ``time_boot_ms`` (relative
altitude), and attributed to (target, anchor) through the plan's waypoint
map and the vehicle's ``MISSION_CURRENT`` (or ``MISSION_ITEM_REACHED``) as it
was when the sample arrived. A sample that came before any item was heard (a
gcs that has just started, e.g. ``--resume``) waits while a replay of it is
asked for, since a replay carries its item; from a vehicle that does not
answer replays it is placed by the track alone. Samples outside a
measurement hover are kept with ``hover: false`` and no target. Duplicates
(:attr:`gcs.journal.Sample.key`) are dropped, so a link-layer duplicate, a
replay or a ``--resume`` over an existing journal never adds a sample twice.

Samples belong to this flight. A vehicle that stays powered between flights
(a simulator, a vehicle on ground power) keeps its ``time_boot_ms`` and its
payload's count, so the first flight's samples can still be replayed during
the second. The vehicle's flight begins when it arms: the collector watches
its ``HEARTBEAT`` and, once it has seen the vehicle disarmed, takes the
latest ``time_boot_ms`` it heard from it before the first armed heartbeat
or the first position in the air (positions, counts, samples; without any,
the first position after arming) as the flight's start (:class:`gcs.delivery.FlightStart`). A sample at or
before it is an earlier flight's: never journaled, and never asked for
(:meth:`gcs.delivery.DeliveryLedger.begin_flight`); so is anything a
vehicle sends while it is on the ground before its flight. A vehicle first
seen armed (``--resume``, a log that starts in the air) flies the flight
given in :attr:`Collector.starts` (``gcs fly --resume`` reads it from the
start of the flight's own tlog: :func:`gcs.tlog_samples.read_earlier_flight`),
else one that began at boot; so does a vehicle never heard in a heartbeat.

Geotagging. A sample is held until a position at or after its time has
arrived (or the vehicle went on sending for :attr:`Collector.max_wait_s`
without one, or fell silent for :data:`SILENT_WAIT_FACTOR` times that: a
simulator held up between a sample and its next position, on a loaded
machine, is waited for), then placed by linear
interpolation between the two positions that bracket it. While a vehicle
holds at a waypoint it is stationary, so a position report *inside* the hold
(at most :data:`STATIONARY_M_S` fast, within :data:`HOLD_RADIUS_M` of the
waypoint and within the hold time of the sample, with no report beyond that
radius between the two) is the position at the sample's time; it is preferred over interpolating across the hold's edges,
which at a high simulator speedup can span tens of metres of flight. With no
report inside the hold, the sample is interpolated along the path actually
flown (straight to the waypoint, the hold, straight on), not along the chord
between the two reports.
"""

from __future__ import annotations

import bisect
import enum
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace

from pymavlink.dialects.v20 import common as mavlink2

from gcs.delivery import (
    FROM_BOOT,
    REPLAY_COMMAND,
    REPLAY_REFUSED,
    DeliveryLedger,
    FlightStart,
    ReplayRequest,
    replay_request,
)
from gcs.flight import AIRBORNE_M, WaypointInfo
from gcs.journal import Sample, SampleKey, sample_key
from gcs.mavlink import Message, global_position, text_of
from gcs.rssi_names import COUNT_NAME, beacon_of, item_of

__all__ = [
    "HOLD_RADIUS_M",
    "MAX_SPEED_M_S",
    "SILENT_WAIT_FACTOR",
    "STATIONARY_M_S",
    "Collector",
    "Position",
]

# One set of geotagging constants, the live flight's: a tlog is replayed
# through this same collector (gcs.tlog_samples), and the flight tests pin
# the live behaviour. The log reader's former 5 m radius, flat-earth metres
# per degree and fixed 10 s window are gone with it: the window is the hold
# time of the waypoint (a report further from the sample than that cannot
# be in the same hold), and the radius is below.
HOLD_RADIUS_M = 3.0
"""How far from its waypoint a report still counts as inside the hold (metres,
horizontal and vertical). A multirotor holds within its acceptance radius
(2 m in sitl, and ArduCopter's WPNAV_RADIUS default) plus its position
error; much wider would let reports of the approach or departure stand for
the hold, and bound the impossible-path check (:data:`MAX_SPEED_M_S`) less
tightly."""
STATIONARY_M_S = 0.5
"""A report at most this fast inside a hold is where the vehicle stopped."""
COUNT_WAIT_S = 1.5
"""How long an unknown vehicle gets to show it counts (its count streams at 1 Hz)."""
MAX_SPEED_M_S = 40.0
"""Faster than any multirotor we plan for: a path that needs more is not the one flown."""
SILENT_WAIT_FACTOR = 5.0
"""A sample whose vehicle fell silent after it is placed after this many
times :attr:`Collector.max_wait_s` (its item wait) without a position."""
# A vehicle reported higher than gcs.flight.AIRBORNE_M above home is in the
# air (as VehicleFlight judges it): its flight has begun, even if the armed
# heartbeat is late or lost.
REBOOT_BACK_MS = 60_000
"""A position this far before the vehicle's last one (or before its flight's
start) says it rebooted: its clock and its count started again."""
_EARTH_R_M = 6_371_008.8
"""Mean Earth radius (m): distances are equirectangular on it, which is
exact enough for the few kilometres a hold check spans."""


@dataclass(frozen=True, slots=True)
class Position:
    """One GLOBAL_POSITION_INT: vehicle time, WGS84 degrees, metres above home,
    ground speed (m/s; 0 for a position we placed ourselves)."""

    time_boot_ms: int
    lat_deg: float
    lon_deg: float
    alt_m: float
    speed_m_s: float = 0.0


def _horizontal_m(lat1: float, lon1: float, lat2: float, lon2: float) -> float:
    """Equirectangular distance (metres): exact enough below a few km."""
    x = math.radians(lon2 - lon1) * math.cos(math.radians(0.5 * (lat1 + lat2)))
    y = math.radians(lat2 - lat1)
    return _EARTH_R_M * math.hypot(x, y)


@dataclass(frozen=True, slots=True)
class _Pending:
    """A sample waiting for its position; ``current_seq`` as it was on arrival."""

    time_boot_ms: int
    beacon: int
    rssi_dbm: float
    received_s: float
    arrival_s: float
    current_seq: int | None
    replay_seq: int | None = None  # the item a replay says it hovered at


class _Stage(enum.Enum):
    """Where a vehicle is in its flight, as the collector has seen it."""

    UNKNOWN = "unknown"  # no heartbeat heard: judged from boot
    GROUND = "ground"  # seen disarmed, not yet armed: before its flight
    ARMED = "armed"  # armed, but no time heard before: the next position starts it
    FLYING = "flying"  # its flight's start is known (``after_ms``)


@dataclass(slots=True)
class _Vehicle:
    positions: list[Position] = field(default_factory=list)
    current_seq: int | None = None
    pending: list[_Pending] = field(default_factory=list)
    next_item_ask_s: float = 0.0
    stage: _Stage = _Stage.UNKNOWN
    heard_ms: int = -1  # the latest time heard while before its flight
    ground_s: float = math.inf  # when it was first heard on the ground
    last_arrival_s: float = -math.inf  # when anything from it last arrived
    after_ms: int = -1  # FLYING: its samples are those after this time

    def earlier(self, t_ms: int) -> bool:
        """Whether a sample at ``t_ms`` is an earlier flight's."""
        if self.stage is _Stage.GROUND:
            return True
        return self.stage is _Stage.FLYING and t_ms <= self.after_ms


def _at(wp: WaypointInfo, t_ms: int) -> Position:
    """The planned position of a hold, as a geotag."""
    return Position(t_ms, wp.lat_deg, wp.lon_deg, wp.alt_m)


# -- collector ------------------------------------------------------------------


@dataclass(slots=True)
class Collector:
    """Geotag, attribute, dedupe and journal RSSI samples (fed by the driver).

    ``clock`` returns the flight's monotonic seconds (``received_s``);
    ``sink`` receives each finished record (the journal's append);
    ``seen`` the keys journaled already and ``starts`` where each vehicle's
    flight began (both for ``--resume``: vehicles in ``starts`` are flying
    that flight, whatever their heartbeats say); ``earlier`` counts the
    samples of earlier flights that were dropped.
    """

    waypoints: Mapping[tuple[int, int], WaypointInfo]
    sink: Callable[[Sample], object]
    seen: set[SampleKey] = field(default_factory=set)
    max_wait_s: float = 1.0
    item_wait_s: float = 3.0
    vehicles: dict[int, _Vehicle] = field(default_factory=dict)
    written: int = 0
    duplicates: int = 0
    unplaced: int = 0
    not_finite: int = 0  # RSSI values that are NaN or infinite: dropped
    counts: dict[int, int] = field(default_factory=dict)
    last: dict[int, str] = field(default_factory=dict)
    ledger: DeliveryLedger = field(default_factory=DeliveryLedger)
    replayed: int = 0
    starts: Mapping[int, FlightStart] = field(default_factory=dict)
    earlier: int = 0

    def __post_init__(self) -> None:
        # Samples already journaled (``--resume``) count as held.
        for sysid, t_ms, _beacon in sorted(self.seen):
            self.ledger.sample(sysid, t_ms)
        for sysid, start in self.starts.items():
            self._begin(sysid, self._vehicle(sysid), start)

    def _begin(self, sysid: int, v: _Vehicle, start: FlightStart) -> None:
        v.stage, v.after_ms = _Stage.FLYING, start.after_ms
        self.ledger.begin_flight(sysid, start)

    def flight_starts(self) -> dict[int, FlightStart]:
        """Where the flight of each vehicle seen flying began, with the
        count before it when known; for one still on the ground before its
        flight, everything heard from it so far."""
        out = {}
        for sysid, v in sorted(self.vehicles.items()):
            if v.stage is _Stage.FLYING:
                start = self.ledger.flight_start(sysid)
                out[sysid] = start or FlightStart(after_ms=v.after_ms)
            elif v.stage is _Stage.GROUND and v.heard_ms >= 0:
                out[sysid] = FlightStart(
                    after_ms=v.heard_ms,
                    sent_before=self.ledger.counted_by(sysid, v.heard_ms),
                )
        return out

    def _heard(self, v: _Vehicle, t_ms: int) -> None:
        """A vehicle time heard: before its flight, it moves the start on."""
        if v.stage is _Stage.GROUND:
            v.heard_ms = max(v.heard_ms, t_ms)

    def _takeoff(self, sysid: int, v: _Vehicle, after_ms: int, now_s: float) -> None:
        """The flight of a vehicle seen on the ground begins after
        ``after_ms``. A payload repeats its count while it has one, so a
        vehicle heard on the ground for :data:`COUNT_WAIT_S` without any had
        counted nothing (an ArduPilot Lua payload counts only once it has
        sampled); else the count before the flight comes from its markers."""
        quiet = (
            now_s - v.ground_s >= COUNT_WAIT_S
            and self.ledger.counted_by(sysid, after_ms) is None
        )
        start = FlightStart(after_ms=after_ms, sent_before=0 if quiet else None)
        self._begin(sysid, v, start)

    def _heartbeat(
        self, sysid: int, msg: mavlink2.MAVLink_heartbeat_message, now_s: float
    ) -> None:
        """The vehicle's armed state: its flight begins when it first arms
        after it was seen on the ground."""
        autopilot = int(msg.autopilot) != mavlink2.MAV_AUTOPILOT_INVALID
        if not autopilot or int(msg.type) == mavlink2.MAV_TYPE_GCS:
            return  # not the autopilot (a companion, a camera, a gcs)
        armed = bool(int(msg.base_mode) & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED)
        v = self._vehicle(sysid)
        if v.stage is _Stage.UNKNOWN:
            if armed:  # in the air already, and no start given: from boot
                self._begin(sysid, v, FROM_BOOT)
            else:
                v.stage, v.ground_s = _Stage.GROUND, now_s
                self.ledger.await_flight(sysid)
        elif v.stage is _Stage.GROUND and armed:
            if v.heard_ms >= 0:
                self._takeoff(sysid, v, v.heard_ms, now_s)
            else:
                v.stage = _Stage.ARMED

    def _vehicle(self, sysid: int) -> _Vehicle:
        v = self.vehicles.get(sysid)
        if v is None:
            v = self.vehicles[sysid] = _Vehicle()
        return v

    def on_message(
        self,
        sysid: int,
        msg: Message,
        received_s: float,
        arrival_s: float | None = None,
    ) -> None:
        """Feed one message; ``received_s`` goes into the record, ``arrival_s``
        (the clock :meth:`flush` is called with; default ``received_s``) times
        the wait for a position."""
        arrival = received_s if arrival_s is None else arrival_s
        known = self.vehicles.get(sysid)
        if known is not None:
            known.last_arrival_s = max(known.last_arrival_s, arrival)
        if isinstance(msg, mavlink2.MAVLink_heartbeat_message):
            self._heartbeat(sysid, msg, arrival)
        elif isinstance(msg, mavlink2.MAVLink_global_position_int_message):
            v = self._vehicle(sysid)
            g = global_position(msg)
            p = Position(
                g.time_boot_ms, g.lat_deg, g.lon_deg, g.relative_alt_m, g.speed_m_s
            )
            last_ms = v.positions[-1].time_boot_ms if v.positions else v.after_ms
            if p.time_boot_ms < last_ms - REBOOT_BACK_MS:
                # The vehicle rebooted: a new timeline, a new count, and
                # its next heartbeat says where it is in a flight.
                v.positions.clear()
                v.stage, v.heard_ms, v.ground_s = _Stage.UNKNOWN, -1, math.inf
                v.after_ms = -1
                self.ledger.reset(sysid)
            if v.stage is _Stage.GROUND and p.alt_m > AIRBORNE_M and v.heard_ms >= 0:
                # In the air, its armed heartbeat lost or late: the flight
                # began before this report, so the start stops short of it.
                self._takeoff(sysid, v, v.heard_ms, arrival)
            elif v.stage is _Stage.GROUND and p.alt_m > AIRBORNE_M:
                v.stage = _Stage.ARMED
            self._heard(v, p.time_boot_ms)
            if v.stage is _Stage.ARMED:
                # Armed before any time was heard: its flight starts now.
                self._takeoff(sysid, v, max(-1, p.time_boot_ms - 1), arrival)
            bisect.insort(v.positions, p, key=lambda q: q.time_boot_ms)
            if len(v.positions) > 4000:
                del v.positions[:1000]
        elif isinstance(msg, mavlink2.MAVLink_command_ack_message):
            if int(msg.command) == REPLAY_COMMAND and int(msg.result) in REPLAY_REFUSED:
                self.ledger.refused(sysid)
        elif isinstance(msg, mavlink2.MAVLink_mission_current_message):
            self._vehicle(sysid).current_seq = int(msg.seq)
        elif isinstance(msg, mavlink2.MAVLink_mission_item_reached_message):
            # REACHED k says item k is done (ArduPilot sends it when a hold
            # ends): k + 1 is in progress, even if its MISSION_CURRENT is lost.
            v = self._vehicle(sysid)
            v.current_seq = max(v.current_seq or 0, int(msg.seq) + 1)
        elif isinstance(msg, mavlink2.MAVLink_named_value_float_message):
            beacon = beacon_of(msg.name)
            if beacon is not None:
                t_ms = int(msg.time_boot_ms)
                self._sample(
                    sysid,
                    t_ms,
                    beacon,
                    float(msg.value),
                    seq=None,
                    received_s=received_s,
                    arrival_s=arrival,
                )
        elif isinstance(msg, mavlink2.MAVLink_debug_vect_message):
            # A replay (gcs.delivery): x the dBm, y the item it hovered at.
            beacon, seq = beacon_of(msg.name), item_of(msg.y)
            if beacon is not None and seq is not None:
                t_ms = int(msg.time_usec) // 1000
                self._sample(
                    sysid,
                    t_ms,
                    beacon,
                    float(msg.x),
                    seq=seq,
                    received_s=received_s,
                    arrival_s=arrival,
                )
        elif (
            isinstance(msg, mavlink2.MAVLink_named_value_int_message)
            and text_of(msg.name) == COUNT_NAME
        ):
            self._heard(self._vehicle(sysid), int(msg.time_boot_ms))
            self.ledger.marker(sysid, int(msg.time_boot_ms), int(msg.value), arrival)

    def _sample(
        self,
        sysid: int,
        t_ms: int,
        beacon: int,
        dbm: float,
        *,
        seq: int | None,
        received_s: float,
        arrival_s: float,
    ) -> None:
        """One RSSI sample, live (``seq`` None) or a replay carrying its item:
        drop it if an earlier flight's, dedupe it, count it as delivered,
        queue it for its position."""
        v = self._vehicle(sysid)
        self._heard(v, t_ms)
        if v.earlier(t_ms):
            self.earlier += 1
            return
        key = sample_key(sysid, t_ms, beacon)
        if key in self.seen:
            self.duplicates += 1
            if seq is not None:
                self._learn_item(sysid, t_ms, beacon, seq)
            return
        self.seen.add(key)
        self.ledger.sample(sysid, t_ms)  # delivered, whatever its value
        if seq is not None:
            self.replayed += 1
        if not math.isfinite(dbm):
            self.not_finite += 1  # no range in it; the journal stays valid JSON
            return
        v.pending.append(
            _Pending(t_ms, beacon, dbm, received_s, arrival_s, v.current_seq, seq)
        )

    def _learn_item(self, sysid: int, t_ms: int, beacon: int, seq: int) -> None:
        """A replay of a sample still waiting without its item gives it one."""
        v = self.vehicles.get(sysid)
        if v is None:
            return
        for k, p in enumerate(v.pending):
            if (p.time_boot_ms, p.beacon) == (t_ms, beacon) and p.current_seq is None:
                v.pending[k] = replace(p, replay_seq=seq)

    def _awaiting_item(self, sysid: int, v: _Vehicle, now_s: float) -> list[_Pending]:
        """Samples that came before any MISSION_CURRENT and may still learn
        their item from a replay: the vehicle counts (so answers replays), or
        it has not had :data:`COUNT_WAIT_S` yet to show that it does."""
        counts = self.ledger.supports(sysid)
        return [
            p
            for p in v.pending
            if p.current_seq is None
            and p.replay_seq is None
            and (counts or now_s - p.arrival_s < COUNT_WAIT_S)
        ]

    def replay_requests(self, now_s: float) -> list[tuple[int, ReplayRequest]]:
        """``(sysid, message)`` asking vehicles for samples we are missing
        (:mod:`gcs.delivery`), and for the items of samples that came before
        any MISSION_CURRENT (a replay carries its item); ``now_s`` on the
        clock :meth:`flush` uses."""
        out = self.ledger.requests(now_s)
        for sysid, v in sorted(self.vehicles.items()):
            if not self.ledger.supports(sysid) or now_s < v.next_item_ask_s:
                continue
            waiting = self._awaiting_item(sysid, v, now_s)
            if waiting:
                v.next_item_ask_s = now_s + self.ledger.retry_s
                first = min(p.time_boot_ms for p in waiting)
                last = max(p.time_boot_ms for p in waiting)
                out.append((sysid, replay_request(sysid, first, last)))
        return out

    def flush(self, now_s: float, *, force: bool = False) -> int:
        """Journal the samples whose position is known (all with ``force``)."""
        n = 0
        for sysid, v in self.vehicles.items():
            if not v.pending:
                continue
            latest = v.positions[-1].time_boot_ms if v.positions else None
            keep: list[_Pending] = []
            asking = set(map(id, self._awaiting_item(sysid, v, now_s)))
            for sample in v.pending:
                if v.earlier(sample.time_boot_ms):
                    # It came before the vehicle's flight was known to begin.
                    self.earlier += 1
                    continue
                ready = latest is not None and latest >= sample.time_boot_ms
                # A sample without its item waits for the replay that says it.
                wait = self.item_wait_s if id(sample) in asking else self.max_wait_s
                # How long the vehicle went on sending since: a position it
                # has not sent yet is not late (its sender may be held up).
                talked = max(v.last_arrival_s, sample.arrival_s) - sample.arrival_s
                waited = now_s - sample.arrival_s
                timed_out = talked >= wait or waited >= SILENT_WAIT_FACTOR * wait
                if force or (ready and id(sample) not in asking) or timed_out:
                    self._emit(sysid, v, sample)
                    n += 1
                else:
                    keep.append(sample)
            v.pending = keep
        return n

    def _interpolate(self, v: _Vehicle, t_ms: int) -> Position | None:
        ps = v.positions
        if not ps:
            return None
        i = bisect.bisect_left(ps, t_ms, key=lambda q: q.time_boot_ms)
        if i < len(ps) and ps[i].time_boot_ms == t_ms:
            return ps[i]
        if i == 0:
            return ps[0]
        if i == len(ps):
            return ps[-1]
        a, b = ps[i - 1], ps[i]
        f = (t_ms - a.time_boot_ms) / (b.time_boot_ms - a.time_boot_ms)
        return Position(
            t_ms,
            a.lat_deg + f * (b.lat_deg - a.lat_deg),
            a.lon_deg + f * (b.lon_deg - a.lon_deg),
            a.alt_m + f * (b.alt_m - a.alt_m),
        )

    def _hold_position(
        self, v: _Vehicle, wp: WaypointInfo, t_ms: int
    ) -> Position | None:
        """A report inside the hold at ``wp`` within the hold time of ``t_ms``
        (the one nearest the waypoint, then nearest in time).

        Only reports the vehicle made without leaving the waypoint count: a
        report beyond :data:`HOLD_RADIUS_M` between one and the sample says
        the sample was taken before the vehicle arrived or after it left.
        """
        span = int(1000 * max(wp.hold_s, 0.0))
        ps = v.positions
        i = bisect.bisect_left(ps, t_ms, key=lambda q: q.time_boot_ms)
        best: tuple[float, int, Position] | None = None
        for run in (range(i - 1, -1, -1), range(i, len(ps))):  # back, then on
            for k in run:
                p = ps[k]
                if abs(p.time_boot_ms - t_ms) > span:
                    break
                near = _horizontal_m(p.lat_deg, p.lon_deg, wp.lat_deg, wp.lon_deg)
                if near > HOLD_RADIUS_M or abs(p.alt_m - wp.alt_m) > HOLD_RADIUS_M:
                    break  # away from the waypoint, so the hold is over
                if p.speed_m_s > STATIONARY_M_S:
                    continue  # arriving or leaving, not where it sampled
                # Reports while arriving or leaving are inside the radius too;
                # the one nearest the waypoint is where the vehicle stopped.
                rank = (round(near, 2), abs(p.time_boot_ms - t_ms), p)
                if best is None or rank[:2] < best[:2]:
                    best = rank
        return None if best is None else best[2]

    def _hold_anywhere(
        self, sysid: int, v: _Vehicle, t_ms: int
    ) -> tuple[Position, int, WaypointInfo, bool] | None:
        """The measurement hold of ``sysid`` whose time and place explain a
        sample at ``t_ms``: a stationary report inside it first, else the
        flown path through it with the smallest detour."""
        best: tuple[tuple[int, float], Position, int, WaypointInfo] | None = None
        around = self._bracket(v, t_ms)
        for (s, seq), wp in self.waypoints.items():
            if s != sysid:
                continue
            rank: tuple[int, float]
            held = self._hold_position(v, wp, t_ms)
            if held is not None:
                rank = (0, 0.0)
            else:
                held = self._through_waypoint(v, wp, t_ms)
                if held is None or around is None:
                    continue
                a, b = around
                rank = (
                    1,
                    _horizontal_m(a.lat_deg, a.lon_deg, wp.lat_deg, wp.lon_deg)
                    + _horizontal_m(wp.lat_deg, wp.lon_deg, b.lat_deg, b.lon_deg),
                )
            if _horizontal_m(held.lat_deg, held.lon_deg, wp.lat_deg, wp.lon_deg) > (
                HOLD_RADIUS_M
            ):
                continue
            if best is None or rank < best[0]:
                best = (rank, held, seq, wp)
        return None if best is None else (best[1], best[2], best[3], True)

    def _bracket(self, v: _Vehicle, t_ms: int) -> tuple[Position, Position] | None:
        """The reports just before and at/after ``t_ms``, if both exist."""
        ps = v.positions
        i = bisect.bisect_left(ps, t_ms, key=lambda q: q.time_boot_ms)
        return (ps[i - 1], ps[i]) if 0 < i < len(ps) else None

    def _through_waypoint(
        self, v: _Vehicle, wp: WaypointInfo, t_ms: int
    ) -> Position | None:
        """Interpolate along the flown path a -> waypoint (hold) -> b.

        When no report falls inside the hold, the two reports that bracket
        the sample bracket the whole hold: the vehicle flew straight from a to
        the waypoint, held ``hold_s``, and flew straight on to b at one speed.
        Splitting the moving time in proportion to the two legs places the
        hold; a sample inside it is at the waypoint, one outside on its leg.
        """
        around = self._bracket(v, t_ms)
        if around is None:
            return None
        a, b = around
        d1 = math.hypot(
            _horizontal_m(a.lat_deg, a.lon_deg, wp.lat_deg, wp.lon_deg),
            a.alt_m - wp.alt_m,
        )
        d2 = math.hypot(
            _horizontal_m(wp.lat_deg, wp.lon_deg, b.lat_deg, b.lon_deg),
            b.alt_m - wp.alt_m,
        )
        moving_ms = (b.time_boot_ms - a.time_boot_ms) - 1000.0 * wp.hold_s
        if moving_ms < -1.0 or d1 + d2 <= 0:
            return None
        moving_ms = max(moving_ms, 0.0)
        if d1 + d2 > MAX_SPEED_M_S * moving_ms / 1000.0 + HOLD_RADIUS_M:
            return None  # no vehicle flies a -> waypoint -> b in that time
        arrive = a.time_boot_ms + moving_ms * d1 / (d1 + d2)
        leave = arrive + 1000.0 * wp.hold_s
        if arrive - 1.0 <= t_ms <= leave + 1.0:
            return _at(wp, t_ms)
        if t_ms < arrive:
            f = (t_ms - a.time_boot_ms) / max(arrive - a.time_boot_ms, 1e-9)
            start, end = (
                (a.lat_deg, a.lon_deg, a.alt_m),
                (wp.lat_deg, wp.lon_deg, wp.alt_m),
            )
        else:
            f = (t_ms - leave) / max(b.time_boot_ms - leave, 1e-9)
            start, end = (
                (wp.lat_deg, wp.lon_deg, wp.alt_m),
                (b.lat_deg, b.lon_deg, b.alt_m),
            )
        return Position(
            t_ms,
            start[0] + f * (end[0] - start[0]),
            start[1] + f * (end[1] - start[1]),
            start[2] + f * (end[2] - start[2]),
        )

    def _place(
        self,
        sysid: int,
        v: _Vehicle,
        t_ms: int,
        cur: int | None,
        *,
        replayed: bool = False,
    ) -> tuple[Position | None, int | None, WaypointInfo | None, bool]:
        """Position, seq, measurement waypoint and hover flag of one sample.

        Candidates are the measurement waypoints at MISSION_CURRENT and its
        neighbours (a sample may overtake, or trail, the MISSION_CURRENT that
        announces the next item). A candidate whose hold explains the
        sample's time (it is within :data:`HOLD_RADIUS_M` of the waypoint
        then) wins; otherwise the sample is kept outside any hover, placed on
        the flown path (or the straight interpolation).
        """
        pos = self._interpolate(v, t_ms)
        if cur is None:
            # The item was unknown when the sample came (a gcs that just
            # started, e.g. --resume; by the time one is heard the vehicle may
            # be items further on). Only the track can say: the hold of this
            # vehicle that a stationary report, or the flown path, puts the
            # sample in; with none, the sample stays outside any hover.
            found = self._hold_anywhere(sysid, v, t_ms)
            if found is None:
                return pos, None, None, False
            return found
        if replayed:
            # The vehicle said where it hovered; the report inside the hold
            # places it, else the planned hold position (we may have heard no
            # position at all at that time).
            wp = self.waypoints.get((sysid, cur))
            if wp is None:
                return pos, cur, None, False
            return self._hold_position(v, wp, t_ms) or _at(wp, t_ms), cur, wp, True
        cands = [
            (seq, self.waypoints[(sysid, seq)])
            for seq in (cur, cur - 1, cur + 1)
            if (sysid, seq) in self.waypoints
        ]
        path: Position | None = None
        for seq, wp in cands:
            held = self._hold_position(v, wp, t_ms) or self._through_waypoint(
                v, wp, t_ms
            )
            if held is None:
                if seq == cur and self._bracket(v, t_ms) is None:
                    # No report brackets the sample (it came before the
                    # first or after the last one we waited for): the
                    # vehicle is hovering at the item it announced.
                    return _at(wp, t_ms), seq, wp, True
                continue
            if (
                _horizontal_m(held.lat_deg, held.lon_deg, wp.lat_deg, wp.lon_deg)
                <= HOLD_RADIUS_M
            ):
                return held, seq, wp, True
            if seq == cur:
                path = held  # on a leg to or from the current waypoint
        return path or pos, cur, None, False

    def _emit(self, sysid: int, v: _Vehicle, sample: _Pending) -> None:
        t_ms, beacon, rssi = sample.time_boot_ms, sample.beacon, sample.rssi_dbm
        got_s = sample.received_s
        # A live sample keeps the item current when it arrived; one that
        # came before any item was heard is placed by the track alone.
        cur = sample.replay_seq if sample.replay_seq is not None else sample.current_seq
        pos, seq, wp, hover = self._place(
            sysid, v, t_ms, cur, replayed=sample.replay_seq is not None
        )
        if pos is None:
            self.unplaced += 1  # no position from this vehicle at all
            return
        record = Sample(
            sysid=sysid,
            time_boot_ms=t_ms,
            beacon=beacon,
            rssi_dbm=rssi,
            lat_deg=pos.lat_deg,
            lon_deg=pos.lon_deg,
            alt_m=pos.alt_m,
            seq=seq,
            target=None if wp is None else wp.target,
            target_index=None if wp is None else wp.target_index,
            anchor=None if wp is None else wp.anchor,
            hover=hover,
            received_s=round(got_s, 6),
        )
        self.sink(record)
        self.written += 1
        self.counts[sysid] = self.counts.get(sysid, 0) + 1
        self.last[sysid] = f"RSSI{beacon} {rssi:.1f} dBm"

"""One measurement pipeline: a flight's frames give the same samples live and
replayed from its tlog.

Two synthetic vehicles (trajectories from tests/flight_synth.py, flown at a
20x simulator speedup) sample two beacons in every hold through the
simulator's payload (sitl.payload.PayloadLog: RSSI_N counts, DEBUG_VECT
replays). The link loses and duplicates 10 % of the frames; vehicle 1
reports its position every second of its own time (reports inside every
hold), vehicle 2 every 5 s (none inside its 2 s holds: the flown path places
them), vehicle 3 every 30 s (1.5 s of wall time: its samples are journaled
when the collector stops waiting for a later position). Vehicle 2's
MISSION_CURRENT and MISSION_ITEM_REACHED are lost until its first hold is
over (those samples learn their item from a replay).

Live, as ``gcs fly`` does it: the link decodes each frame
(:meth:`gcs.link.Link.decode`), the collector journals through
:func:`gcs.journal.open_journal`, asks for replays every loop, and every
frame (the gcs's own requests and heartbeats too) goes to the tlog
(:class:`gcs.tlog.TlogWriter`). Replayed: :func:`gcs.tlog_samples.read_tlog_samples`
on that tlog. Same keys, same geotags, same attribution, same dedupe counts.
"""

from __future__ import annotations

import bisect
import heapq
import math
import random
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from gcs.collect import HOLD_RADIUS_M, Collector
from gcs.flight import WaypointInfo
from gcs.journal import Sample, open_journal, read_journal
from gcs.link import Link
from gcs.tlog import TlogWriter
from gcs.tlog_samples import read_tlog_samples
from sitl.payload import PayloadLog
from tests.flight_synth import Point, Truth, fly

HOME_LAT, HOME_LON = 47.397742, 8.545594
M_PER_DEG = 111_195.0
SPEEDUP = 20.0
POLL_S = 0.023
"""The driver's loop period (wall s); no multiple of it is within 5 ms of the
collector's waits (1, 1.5 and 3 s), so both clocks see each wait expire in
the same loop."""
WALL0 = 1_765_700_000.0
ALT_M = 40.0
HOLD_S = 2.0
FIRST_WP_SEQ = 2
TRUTH = Truth(climb_m_s=5.0, descent_m_s=5.0, ground_s=2.0)
LINK_S = 0.004


def lat_lon(east_m: float, north_m: float) -> tuple[float, float]:
    lat = HOME_LAT + north_m / M_PER_DEG
    lon = HOME_LON + east_m / (M_PER_DEG * math.cos(math.radians(HOME_LAT)))
    return lat, lon


@dataclass
class Vehicle:
    """One synthetic vehicle: its telemetry on its own clock, its payload."""

    sysid: int
    waypoints_xy: list[tuple[float, float]]
    position_every_s: float
    boot_wall_s: float
    blind_until_hold: int | None = None
    """Lose every MISSION_CURRENT / REACHED until this hold (index) is over."""
    payload: PayloadLog = field(default_factory=PayloadLog)
    mav: Any = None

    def __post_init__(self) -> None:
        self.mav = mavlink2.MAVLink(None, srcSystem=self.sysid, srcComponent=1)
        self.points: list[Point] = fly(
            TRUTH,
            self.waypoints_xy,
            altitude_m=ALT_M,
            hold_s=HOLD_S,
            dt_s=0.25,
            first_wp_seq=FIRST_WP_SEQ,
        )
        self.times = [p.time_s for p in self.points]

    def wall(self, t_s: float) -> float:
        return self.boot_wall_s + t_s / SPEEDUP

    def waypoints(self) -> dict[tuple[int, int], WaypointInfo]:
        out = {}
        for i, (x, y) in enumerate(self.waypoints_xy):
            lat, lon = lat_lon(x, y)
            seq = FIRST_WP_SEQ + i
            out[(self.sysid, seq)] = WaypointInfo(
                sysid=self.sysid, seq=seq, target=f"T{i + 1}", target_index=i,
                anchor=self.sysid - 1, lat_deg=lat, lon_deg=lon, alt_m=ALT_M,
                hold_s=HOLD_S,
            )  # fmt: skip
        return out

    def holds(self) -> list[tuple[float, float]]:
        """(start, end) vehicle seconds of each measurement hold."""
        out = []
        for i, (x, y) in enumerate(self.waypoints_xy):
            at = [
                p.time_s
                for p in self.points
                if p.seq == FIRST_WP_SEQ + i
                and math.isclose(p.east_m, x, abs_tol=1e-9)
                and math.isclose(p.north_m, y, abs_tol=1e-9)
                and math.isclose(p.alt_m, ALT_M, abs_tol=1e-9)
            ]
            out.append((min(at), max(at)))
        return out

    def position(self, t_s: float) -> Any:
        i = min(max(bisect.bisect_left(self.times, t_s), 1), len(self.points) - 1)
        a, b = self.points[i - 1], self.points[i]
        span = b.time_s - a.time_s
        f = min(max((t_s - a.time_s) / span, 0.0), 1.0) if span > 0 else 1.0
        east = a.east_m + f * (b.east_m - a.east_m)
        north = a.north_m + f * (b.north_m - a.north_m)
        up = a.alt_m + f * (b.alt_m - a.alt_m)
        v = [(q1 - q0) / span if span > 0 else 0.0 for q0, q1 in (
            (a.north_m, b.north_m), (a.east_m, b.east_m), (-a.alt_m, -b.alt_m),
        )]  # fmt: skip
        lat, lon = lat_lon(east, north)
        return mavlink2.MAVLink_global_position_int_message(
            time_boot_ms=round(t_s * 1000), lat=round(lat * 1e7),
            lon=round(lon * 1e7), alt=round((488.0 + up) * 1000),
            relative_alt=round(up * 1000), vx=round(100 * v[0]),
            vy=round(100 * v[1]), vz=round(100 * v[2]), hdg=0,
        )  # fmt: skip

    def seq_at(self, t_s: float) -> int:
        i = min(bisect.bisect_left(self.times, t_s), len(self.points) - 1)
        return self.points[i].seq

    def timeline(self) -> list[tuple[float, str, Any]]:
        """``(vehicle s, kind, data)`` of everything the vehicle does."""
        end = self.times[-1]
        out: list[tuple[float, str, Any]] = []
        t = 0.0
        while t <= end:
            out.append((t, "msg", self.position(t)))
            t += self.position_every_s
        holds = self.holds()
        blind_s = -1.0
        if self.blind_until_hold is not None:
            blind_s = holds[self.blind_until_hold][1] + 1.0
        changes = [
            p.time_s
            for k, p in enumerate(self.points[1:])
            if p.seq != self.points[k].seq
        ]
        stream = [SPEEDUP * k for k in range(int(end / SPEEDUP) + 1)]  # 1 Hz wall
        for t in sorted([*changes, *stream]):
            if t > blind_s:
                msg = mavlink2.MAVLink_mission_current_message(
                    seq=self.seq_at(t + 1e-6)
                )
                out.append((t, "msg", msg))
        for i, (start, stop) in enumerate(holds):
            seq = FIRST_WP_SEQ + i
            k = 0
            while start + 0.1 + 0.2 * k < stop:
                t_ms = round(1000 * (start + 0.1 + 0.2 * k))
                dbm = -60.0 - i - 0.01 * k
                first = math.nan if (self.sysid, i, k) == (1, 1, 3) else dbm
                out.append(
                    (t_ms / 1000, "instant", (t_ms, seq, ((1, first), (2, dbm - 7))))
                )
                k += 1
            if stop > blind_s:
                reached = mavlink2.MAVLink_mission_item_reached_message(seq=seq)
                out.append((stop, "msg", reached))
        for k in range(int(end / SPEEDUP) + 2):  # the RSSI_N stream, 1 Hz wall
            out.append((SPEEDUP * k + 0.5, "marker", None))
        return sorted(out, key=lambda e: e[0])


@dataclass
class Air:
    """The link: vehicle frames to the gcs with loss and duplication."""

    rng: random.Random
    queue: list[tuple[float, int, int, bytes]] = field(default_factory=list)
    n: int = 0

    def send(self, wall_s: float, sysid: int, frame: bytes) -> None:
        if self.rng.random() < 0.1:
            return
        copies = 2 if self.rng.random() < 0.1 else 1
        for c in range(copies):
            self.n += 1
            heapq.heappush(
                self.queue, (wall_s + LINK_S + 0.001 * c, self.n, sysid, frame)
            )

    def arrived(self, now_s: float) -> list[tuple[int, bytes]]:
        out = []
        while self.queue and self.queue[0][0] <= now_s:
            _, _, sysid, frame = heapq.heappop(self.queue)
            out.append((sysid, frame))
        return out


def fly_live(
    tmp_path: Path, vehicles: list[Vehicle]
) -> tuple[Collector, tuple[Sample, ...], Path]:
    """The flight, collected the way ``gcs fly`` collects it."""
    waypoints = {k: w for v in vehicles for k, w in v.waypoints().items()}
    journal = open_journal(tmp_path / "measurements.jsonl")
    tlog = TlogWriter(tmp_path / "flight.tlog")
    collector = Collector(waypoints=waypoints, sink=journal.append)
    link = Link()
    gcs_mav = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
    air = Air(random.Random(7))
    plans = {
        v.sysid: [(v.wall(t), kind, data) for t, kind, data in v.timeline()]
        for v in vehicles
    }
    cursor = dict.fromkeys(plans, 0)
    requests: list[tuple[float, int, Any]] = []
    by_sysid = {v.sysid: v for v in vehicles}
    end_s = max(p[-1][0] for p in plans.values())
    t0: float | None = None
    k = 0
    while True:
        now = k * POLL_S
        k += 1
        # the vehicles, up to now
        for sysid, plan in plans.items():
            v = by_sysid[sysid]
            while cursor[sysid] < len(plan) and plan[cursor[sysid]][0] <= now:
                wall, kind, data = plan[cursor[sysid]]
                cursor[sysid] += 1
                if kind == "msg":
                    msgs = [data]
                elif kind == "instant":
                    msgs = v.payload.record(*data)
                else:
                    msgs = [v.payload.marker()]
                for m in msgs:
                    air.send(wall, sysid, bytes(m.pack(v.mav)))
        for at, sysid, req in [r for r in requests if r[0] <= now]:
            requests.remove((at, sysid, req))
            assert by_sysid[sysid].payload.replay(int(req.x), int(req.y))
        for v in vehicles:
            for m in v.payload.drain(limit=40):
                air.send(now, v.sysid, bytes(m.pack(v.mav)))
        # the gcs's loop: decode, tap, feed; flush; ask for what is missing
        wall = WALL0 + now
        if k % 43 == 0:  # its heartbeat, about 1 Hz
            hb = mavlink2.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3)
            tlog.write(wall, bytes(hb.pack(gcs_mav)))
        for _sysid, frame in air.arrived(now):
            for rec in link.decode(frame, None, now):
                if t0 is None:
                    t0 = now
                tlog.write(wall, rec.frame)
                collector.on_message(rec.sysid, rec.msg, now - t0, now - t0)
        if t0 is None:
            continue
        collector.flush(now - t0)
        for sysid, req in collector.replay_requests(now - t0):
            tlog.write(wall, bytes(req.pack(gcs_mav)))
            if air.rng.random() >= 0.1:
                requests.append((now + LINK_S, sysid, req))
        settled = collector.ledger.missing() == dict.fromkeys(plans, 0)
        if now > end_s and (settled or now > end_s + 8.0) and not air.queue:
            break
    collector.flush(now - t0, force=True)
    collector.flush(math.inf, force=True)
    journal.close()
    tlog.close()
    return (
        collector,
        read_journal(tmp_path / "measurements.jsonl").samples,
        tmp_path / "flight.tlog",
    )


def vehicles() -> list[Vehicle]:
    return [
        Vehicle(1, [(60.0, 0.0), (60.0, 80.0), (-20.0, 80.0)], 1.0, 0.0),
        Vehicle(2, [(-50.0, -40.0), (-120.0, -40.0), (-120.0, 30.0)], 5.0, 0.37,
                blind_until_hold=0),
        Vehicle(3, [(0.0, 90.0), (-70.0, 150.0)], 30.0, 0.11),
    ]  # fmt: skip


def without_time(s: Sample) -> tuple[Any, ...]:
    return (s.sysid, s.time_boot_ms, s.beacon, s.rssi_dbm, s.lat_deg, s.lon_deg,
            s.alt_m, s.seq, s.target, s.target_index, s.anchor, s.hover)  # fmt: skip


def test_a_flight_gives_the_same_samples_live_and_replayed_from_its_tlog(
    tmp_path: Path,
) -> None:
    fleet = vehicles()
    live, journaled, tlog = fly_live(tmp_path, fleet)
    waypoints = {k: w for v in fleet for k, w in v.waypoints().items()}
    replayed = read_tlog_samples(tlog, waypoints=waypoints)

    # The flight is the case it is meant to be: losses replayed, duplicates,
    # a NaN, samples that came before their item was heard.
    sent = sum(v.payload.sent for v in fleet)
    assert live.replayed > 0
    assert live.duplicates > 0
    assert live.not_finite == 1
    assert live.ledger.missing() == {1: 0, 2: 0, 3: 0}
    assert len(journaled) == live.written == sent - 1  # all but the NaN
    early = [s for s in journaled if s.sysid == 2 and s.seq == FIRST_WP_SEQ]
    assert early
    assert all(s.hover and s.target == "T1" for s in early)
    # ... and it is geotagged where it was taken: every sample was taken in a
    # hold, and is placed within the hold radius of its waypoint (vehicle 3's
    # track is too sparse to explain every one; it is here for the timing).
    assert all(s.hover for s in journaled if s.sysid != 3)
    for s in (s for s in journaled if s.hover):
        wp = waypoints[(s.sysid, s.seq)]  # type: ignore[index]
        assert (s.target, s.anchor) == (wp.target, wp.anchor)
        north = (s.lat_deg - wp.lat_deg) * M_PER_DEG
        east = (s.lon_deg - wp.lon_deg) * M_PER_DEG * math.cos(math.radians(HOME_LAT))
        assert math.hypot(north, east) < HOLD_RADIUS_M
        assert s.alt_m == pytest.approx(ALT_M, abs=HOLD_RADIUS_M)

    # The tlog replayed through the same collector: the same samples.
    assert (replayed.duplicates, replayed.not_finite, replayed.unlocated) == (
        live.duplicates, live.not_finite, live.unplaced,
    )  # fmt: skip
    assert not replayed.truncated
    assert replayed.bad_frames == 0
    by_key = {s.key: s for s in replayed.samples}
    assert len(by_key) == len(replayed.samples)
    assert sorted(by_key) == sorted(s.key for s in journaled)
    for s in journaled:
        r = by_key[s.key]
        assert without_time(r) == without_time(s)
        assert r.received_s == pytest.approx(s.received_s, abs=1e-5)

"""RSSI delivery: the ledger's replay requests, the collector's use of replays,
and the simulator payload that answers them, wired together in memory.

The same exchange runs over real UDP with loss in
tests/integration/test_gcs_flight.py; here every step is on a fake clock.
"""

from __future__ import annotations

import random
from typing import Any

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from gcs.collect import Collector
from gcs.delivery import REPLAY_COMMAND, DeliveryLedger, replay_request
from gcs.journal import Sample
from sitl.payload import REPLAY_BACKLOG, PayloadLog
from tests.gcs.test_flight import SYSID, WP, current, from_vehicle, position, rssi


def marker(t_ms: int, count: int) -> Any:
    return from_vehicle(
        mavlink2.MAVLink_named_value_int_message(t_ms, b"RSSI_N", count)
    )


def replayed(t_ms: int, seq: int, beacon: int = 1, value: float = -70.0) -> Any:
    return from_vehicle(
        mavlink2.MAVLink_debug_vect_message(
            f"RSSI{beacon}".encode(), t_ms * 1000, value, float(seq), 0.0
        )
    )


def windows(ledger: DeliveryLedger, now_s: float) -> list[tuple[int, int, int]]:
    out = []
    for sysid, msg in ledger.requests(now_s):
        assert msg.get_type() == "COMMAND_INT"
        assert msg.command == REPLAY_COMMAND
        assert msg.target_system == sysid
        out.append((sysid, msg.x, msg.y))
    return out


def test_replay_request_is_the_documented_command_int_byte_for_byte() -> None:
    """COMMAND_INT to the autopilot component, x/y the window, the rest zero:
    the frame a payload parses (pinned, so a builder change cannot move it)."""
    msg = replay_request(7, 123_456, 987_654)
    assert (msg.target_system, msg.target_component) == (7, 1)
    assert msg.frame == mavlink2.MAV_FRAME_MISSION
    assert (msg.current, msg.autocontinue, msg.param1, msg.z) == (0, 0, 0.0, 0.0)
    mav = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
    assert msg.pack(mav).hex() == (
        "fd21000000ffbe4b00000000000000000000000000000000000040e2010006120f00"
        "000000002279070102ded0"
    )


# -- ledger --------------------------------------------------------------------


def test_complete_windows_are_verified_and_never_asked_for() -> None:
    led = DeliveryLedger()
    for t in (100, 200, 300):
        led.sample(1, t)
        led.sample(1, t)
        led.marker(1, t, t // 50, now_s=0.0)
    assert windows(led, 1.0) == []
    assert led.books[1].verified_ms == 300
    assert led.books[1].markers == []
    assert led.missing() == {1: 0}
    assert led.sent() == {1: 6}


def test_a_short_window_is_asked_for_once_per_retry_period() -> None:
    led = DeliveryLedger(settle_s=0.3, retry_s=1.0)
    led.sample(1, 100)
    led.marker(1, 100, 1, now_s=0.0)
    # instant 200 lost one of its two samples; 300 is complete
    led.sample(1, 200)
    led.marker(1, 200, 3, now_s=0.0)
    led.sample(1, 300)
    led.marker(1, 300, 4, now_s=0.0)
    assert windows(led, 0.1) == []  # markers still settling
    assert windows(led, 0.5) == [(1, 101, 200)]
    assert led.books[1].verified_ms == 100  # 300 is complete but after a gap
    assert windows(led, 1.0) == []  # asked 0.5 s ago
    assert windows(led, 1.6) == [(1, 101, 200)]
    led.sample(1, 200)  # the replay arrived
    assert windows(led, 3.0) == []
    assert led.books[1].verified_ms == 300
    assert led.missing() == {1: 0}


def test_lost_markers_widen_the_window_and_replayed_markers_narrow_it() -> None:
    led = DeliveryLedger()
    led.marker(1, 0, 0, now_s=0.0)  # the stream's count before any sample
    # Instants 100..500 (one sample each) were all lost, markers too; the
    # 1 Hz stream then says 5 samples up to 500.
    led.marker(1, 500, 5, now_s=0.0)
    assert windows(led, 1.0) == [(1, 1, 500)]
    assert led.missing() == {1: 5}
    # The replay brings 4 of them and all their markers.
    for t, n in ((100, 1), (200, 2), (300, 3), (400, 4)):
        if t != 300:
            led.sample(1, t)
        led.marker(1, t, n, now_s=1.0)
    led.sample(1, 500)
    assert windows(led, 2.5) == [(1, 201, 300)]


def test_several_gaps_are_merged_when_adjacent_and_capped_per_round() -> None:
    led = DeliveryLedger(max_windows=2)
    for i in range(1, 11):
        t = 100 * i
        if i not in (2, 3, 6, 9):  # these instants were lost
            led.sample(1, t)
        led.marker(1, t, i, now_s=0.0)
    assert windows(led, 1.0) == [(1, 101, 300), (1, 501, 600)]
    for t in (200, 300, 600):  # the replays of both windows arrived
        led.sample(1, t)
    assert windows(led, 2.5) == [(1, 801, 900)]  # the third, capped before
    assert led.books[1].verified_ms == 800


def test_delivered_waits_for_a_fresh_count_and_ignores_silent_vehicles() -> None:
    led = DeliveryLedger()
    led.sample(1, 100)
    led.marker(1, 100, 1, now_s=0.0)
    led.sample(4, 100)  # sysid 4 never counts
    assert not led.delivered(since_s=1.0, sysids={1, 4})  # no count since 1.0
    led.marker(1, 100, 2, now_s=1.2)  # it counted again: one more sent
    assert not led.delivered(since_s=1.0, sysids={1, 4})
    led.sample(1, 100)
    assert led.delivered(since_s=1.0, sysids={1, 4})
    assert led.delivered(since_s=5.0, sysids={4})  # sysid 1 not asked about


def test_a_payload_that_counts_but_refuses_replays_is_not_asked_again() -> None:
    """ArduPilot's rssi.lua sends RSSI_N but does not answer MAV_CMD_USER_1:
    the autopilot answers UNSUPPORTED, and the gcs stops asking and waiting."""
    c = Collector(waypoints={}, sink=lambda _s: None)
    c.on_message(SYSID, marker(100, 2), 0.0)  # two sent, none held
    c.ledger.sample(SYSID, 100)
    assert [s for s, _ in c.replay_requests(1.0)] == [SYSID]
    assert not c.ledger.delivered(0.0, {SYSID})
    ack = from_vehicle(
        mavlink2.MAVLink_command_ack_message(
            REPLAY_COMMAND, mavlink2.MAV_RESULT_UNSUPPORTED
        )
    )
    c.on_message(SYSID, ack, 1.1)
    assert c.replay_requests(5.0) == []
    assert c.ledger.delivered(0.0, {SYSID})  # nothing more will come
    assert c.ledger.missing() == {SYSID: 1}  # and the loss is still reported
    # A full queue is no refusal: asked again later.
    d = Collector(waypoints={}, sink=lambda _s: None)
    d.on_message(SYSID, marker(100, 2), 0.0)
    busy = from_vehicle(
        mavlink2.MAVLink_command_ack_message(
            REPLAY_COMMAND, mavlink2.MAV_RESULT_TEMPORARILY_REJECTED
        )
    )
    d.on_message(SYSID, busy, 0.5)
    assert [s for s, _ in d.replay_requests(1.0)] == [SYSID]


def test_a_vehicle_without_markers_is_never_asked() -> None:
    led = DeliveryLedger()
    for t in range(0, 1000, 100):
        led.sample(4, t)
    assert windows(led, 10.0) == []
    assert led.missing() == {}


def test_reset_forgets_a_rebooted_vehicle() -> None:
    led = DeliveryLedger()
    led.marker(1, 900_000, 50, now_s=0.0)
    assert windows(led, 1.0) == [(1, 0, 900_000)]
    led.reset(1)
    led.marker(1, 100, 0, now_s=2.0)
    assert windows(led, 3.0) == []


# -- payload -----------------------------------------------------------------


def test_payload_counts_each_instant_and_replays_a_window() -> None:
    log = PayloadLog()
    live = log.record(1000, 5, ((1, -60.0), (2, -70.0)))
    log.record(1200, 5, ((1, -61.0),))
    log.record(1400, 6, ((3, -80.0),))
    assert [m.get_type() for m in live] == [
        "NAMED_VALUE_FLOAT",
        "NAMED_VALUE_FLOAT",
        "NAMED_VALUE_INT",
    ]
    assert (live[-1].time_boot_ms, live[-1].value) == (1000, 2)
    assert (log.marker().time_boot_ms, log.marker().value, log.sent) == (1400, 4, 4)
    assert log.replay(1001, 1400)
    out = log.drain(limit=4)
    assert [m.get_type() for m in out] == [
        "NAMED_VALUE_INT",
        "DEBUG_VECT",
        "NAMED_VALUE_INT",
        "DEBUG_VECT",
    ]
    # First the count the window starts from: instant 1000's.
    assert (out[0].name, out[0].time_boot_ms, out[0].value) == ("RSSI_N", 1000, 2)
    assert (out[1].name, out[1].time_usec, out[1].x, out[1].y) == (
        "RSSI1",
        1_200_000,
        -61.0,
        5.0,
    )
    assert (out[2].time_boot_ms, out[2].value) == (1200, 3)
    assert out[3].y == 6.0
    assert [m.get_type() for m in log.drain()] == ["NAMED_VALUE_INT"]
    assert log.drain() == []
    # A window with nothing before it starts from nothing; an empty one
    # is only that count.
    assert log.replay(0, 999)
    assert [(m.get_type(), m.time_boot_ms, m.value) for m in log.drain()] == [
        ("NAMED_VALUE_INT", 0, 0)
    ]
    assert log.replay(1401, 1401)
    assert [(m.time_boot_ms, m.value) for m in log.drain()] == [(1400, 4)]


def test_payload_refuses_a_replay_beyond_its_backlog() -> None:
    log = PayloadLog()
    # A sample and a marker each, and the count before the window: a replay
    # of them all queues half the backlog, less one.
    for i in range(REPLAY_BACKLOG // 4 - 1):
        log.record(i, 1, ((1, -70.0),))
    assert log.replay(0, REPLAY_BACKLOG)
    assert log.replay(0, REPLAY_BACKLOG)
    assert not log.replay(0, REPLAY_BACKLOG)  # a third would exceed it
    assert len(log.backlog) == REPLAY_BACKLOG - 2
    assert not log.replay(0, 0)  # a sample, its marker and the count before
    empty = (REPLAY_BACKLOG, REPLAY_BACKLOG)  # no instant: only the count
    assert log.replay(*empty)
    assert log.replay(*empty)
    assert not log.replay(*empty)
    assert len(log.backlog) == REPLAY_BACKLOG
    assert len(log.drain()) == 200  # one tick's worth
    assert log.replay(0, 0)  # now a small one fits again


# -- collector, with the payload on the other side -----------------------------


def test_replayed_samples_use_their_own_item_and_the_planned_hold() -> None:
    """A gcs that heard nothing of the hold (no position, no MISSION_CURRENT)
    still attributes and places a replayed sample."""
    out: list[Sample] = []
    c = Collector(waypoints={(SYSID, 3): WP}, sink=out.append)
    c.on_message(SYSID, current(7), 0.0)
    c.on_message(SYSID, position(90_000, 500.0), 0.0)  # far away, much later
    c.on_message(SYSID, replayed(50_000, seq=3, value=-66.0), 0.1)
    c.on_message(SYSID, replayed(50_000, seq=3, value=-66.0), 0.1)  # duplicate
    c.on_message(SYSID, replayed(50_200, seq=9), 0.1)  # not a measurement item
    c.flush(0.2, force=True)
    a, b = out
    assert (a.seq, a.target, a.anchor, a.hover, a.rssi_dbm) == (3, "T1", 2, True, -66.0)
    assert (a.lat_deg, a.lon_deg, a.alt_m) == (WP.lat_deg, WP.lon_deg, WP.alt_m)
    assert (b.seq, b.target, b.hover) == (9, None, False)
    assert (c.replayed, c.duplicates) == (2, 1)


def test_an_impossible_flight_path_does_not_explain_a_sample() -> None:
    """Item 2 is current (MISSION_CURRENT 3 was lost). The two reports that
    bracket the sample are 2.1 s apart around item 3's 2 s hold: only that
    hold fits, not one at item 2, 400 m away. MISSION_ITEM_REACHED k (item
    k done) also moves the current item to k + 1, so a lost MISSION_CURRENT
    matters less."""
    wp2 = WaypointInfo_at(seq=2, north_m=-400.0)
    out: list[Sample] = []
    c = Collector(waypoints={(SYSID, 3): WP, (SYSID, 2): wp2}, sink=out.append)
    c.on_message(SYSID, current(2), 0.0)
    c.on_message(SYSID, moving(position(10_000, -2.5)), 0.0)  # arriving at 3
    c.on_message(SYSID, moving(position(12_100, 2.5)), 0.0)  # leaving it
    c.on_message(SYSID, rssi(11_000), 0.0)
    c.flush(0.1)
    (s,) = out
    # Item 2's "hold" cannot be reached from these reports (800 m in 0.1 s),
    # so the neighbour whose hold fits wins, placed at its waypoint.
    assert (s.seq, s.hover) == (3, True)
    assert (s.lat_deg, s.lon_deg) == pytest.approx((WP.lat_deg, WP.lon_deg), abs=1e-9)
    reached = mavlink2.MAVLink_mission_item_reached_message(4)
    c.on_message(SYSID, from_vehicle(reached), 0.2)
    assert c.vehicles[SYSID].current_seq == 5


def moving(msg: Any, north_cm_s: int = 500) -> Any:
    msg.vx = north_cm_s
    return msg


def WaypointInfo_at(*, seq: int, north_m: float) -> Any:
    from dataclasses import replace

    return replace(WP, seq=seq, target="T0", lat_deg=WP.lat_deg + north_m / 111_195.0)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_lossy_exchange_converges_to_exactly_what_was_sent(seed: int) -> None:
    """Payload and collector over an in-memory link losing 30 % each way:
    after the replays the journal holds every sample sent, once."""
    rng = random.Random(seed)
    log = PayloadLog()
    out: list[Sample] = []
    c = Collector(waypoints={(SYSID, 3): WP}, sink=out.append)

    def to_gcs(msgs: list[Any], now: float) -> None:
        for m in msgs:
            if rng.random() >= 0.3:
                c.on_message(SYSID, from_vehicle(m), now)

    now = 0.0
    c.on_message(SYSID, current(3), now)
    for i in range(60):  # a 12 s hold at 5 Hz, three beacons
        t = 100_000 + 200 * i
        c.on_message(SYSID, position(t, 0.0), now)
        to_gcs(log.record(t, 3, ((1, -60.0), (2, -65.0), (3, -70.0))), now)
        now += 0.05
    for _ in range(400):
        to_gcs([log.marker()], now)  # the 1 Hz stream
        for _sysid, req in c.replay_requests(now):
            if rng.random() < 0.3:
                continue
            assert log.replay(int(req.x), int(req.y))
        to_gcs(log.drain(), now)
        c.flush(now)
        now += 0.25
        if c.ledger.missing() == {SYSID: 0} and not log.backlog:
            break
    c.flush(now, force=True)
    assert c.ledger.missing() == {SYSID: 0}
    assert len(out) == len({s.key for s in out}) == log.sent == 180
    assert all(s.hover and s.target == "T1" for s in out)


def test_before_any_item_is_heard_the_track_alone_attributes() -> None:
    """After --resume the first samples can come before any MISSION_CURRENT,
    and the one heard next may be several items on: it must not claim them."""
    wp5 = WaypointInfo_at(seq=5, north_m=600.0)
    out: list[Sample] = []
    c = Collector(waypoints={(SYSID, 3): WP, (SYSID, 5): wp5}, sink=out.append)
    c.on_message(SYSID, position(10_000, 0.5), 0.0)  # stopped at item 3's hold
    c.on_message(SYSID, moving(position(10_400, 40.0)), 0.0)
    c.on_message(SYSID, rssi(10_200), 0.0)
    c.on_message(SYSID, current(5), 0.1)  # heard later, the vehicle moved on
    c.on_message(SYSID, moving(position(20_000, 300.0)), 0.1)
    c.on_message(SYSID, rssi(19_000, beacon=2), 0.0)  # in transit, item 5 known
    c.flush(1.0)
    assert len(out) == 1  # no count from this vehicle yet: might answer replays
    c.flush(1.6)  # it never counted: no replays to wait for
    a, b = sorted(out, key=lambda x: x.time_boot_ms)
    assert (a.seq, a.hover, a.target) == (3, True, "T1")
    assert (a.lat_deg - WP.lat_deg) * 111_195.0 == pytest.approx(0.5, abs=0.01)
    assert (b.seq, b.hover, b.target) == (5, False, None)


def test_before_any_item_the_flown_path_picks_the_hold_with_least_detour() -> None:
    """No report inside the hold: of the vehicle's holds, the one the path
    between the two bracketing reports passes through (2.1 s for a 2 s hold
    and 5 m of flight) explains the sample, not one 400 m away."""
    wp2 = WaypointInfo_at(seq=2, north_m=-400.0)
    out: list[Sample] = []
    c = Collector(waypoints={(SYSID, 3): WP, (SYSID, 2): wp2}, sink=out.append)
    c.on_message(SYSID, moving(position(10_000, -2.5)), 0.0)
    c.on_message(SYSID, moving(position(12_100, 2.5)), 0.0)
    c.on_message(SYSID, rssi(11_000), 0.0)
    c.flush(1.6)
    (s,) = out
    assert (s.seq, s.hover) == (3, True)
    assert (s.lat_deg, s.lon_deg) == pytest.approx((WP.lat_deg, WP.lon_deg), abs=1e-9)


def test_a_sample_before_any_item_asks_the_vehicle_for_its_item() -> None:
    """A vehicle that counts (so answers replays): the sample waits, a replay
    of its window is asked for, and the replay's item attributes it."""
    out: list[Sample] = []
    c = Collector(waypoints={(SYSID, 3): WP}, sink=out.append)
    c.on_message(SYSID, marker(9_000, 40), 0.0)
    c.on_message(SYSID, rssi(50_000, value=-61.0), 0.0)
    c.on_message(SYSID, moving(position(60_000, 800.0)), 0.0)  # long gone
    c.flush(0.5)
    assert out == []
    asks = [
        (m.x, m.y) for s, m in c.replay_requests(0.5) if m.command == REPLAY_COMMAND
    ]
    assert (50_000, 50_000) in asks
    c.on_message(SYSID, replayed(50_000, seq=3, value=-61.0), 0.6)  # a duplicate
    c.flush(0.7)
    (s,) = out
    assert (s.seq, s.target, s.hover, s.rssi_dbm) == (3, "T1", True, -61.0)
    assert (s.lat_deg, s.lon_deg) == (WP.lat_deg, WP.lon_deg)
    assert c.duplicates == 1

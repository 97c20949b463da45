"""Samples belong to this flight (issue 16, point 6).

A simulator (or a vehicle on ground power) that stays up between flights
keeps its ``time_boot_ms`` and its payload's ``RSSI_N`` count, which runs
from boot. A second flight's gcs used to read that count as samples it was
missing and asked for them: it journaled the first flight's samples too
("540 journaled, 270 of them replayed"). Here the ledger, the collector and
whole flights on one in-memory simulator (tests/memory_sim.py) pin that a
flight journals, and asks for, only what its vehicles sampled after they
armed for it, also through loss and after ``gcs fly --resume``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from gcs.collect import Collector
from gcs.delivery import FROM_BOOT, REPLAY_COMMAND, DeliveryLedger, FlightStart
from gcs.fleet_flight import (
    FlightOptions,
    FlightResult,
    fly_connected,
    open_flight,
)
from gcs.flight import FlightPlan
from gcs.journal import Sample, SampleKey, read_journal
from gcs.link import Received
from gcs.localization import locate_samples
from gcs.mavlink import GCS_SYSID
from gcs.session import Say, join, quiet, upload_missions
from gcs.tlog import TlogScan, iter_tlog_messages, read_tlog_bytes
from gcs.tlog_samples import (
    EarlierFlight,
    flight_starts_from_bytes,
    flown_from_bytes,
    read_earlier_flight,
)
from planner.geo import LocalFrame
from sitl.faults import Faults, FaultSpec
from sitl.payload import PayloadLog
from tests.gcs.test_delivery import marker, replayed, windows
from tests.gcs.test_flight import SYSID, WP, current, heartbeat, position, rssi
from tests.gcs.test_memory_link import _plan, memory_sim
from tests.memory_sim import MemorySim

pytestmark = pytest.mark.timeout(120)


# -- the ledger -------------------------------------------------------------------


def test_a_flight_after_an_earlier_one_asks_only_for_its_own_windows() -> None:
    """The count says 40 samples since boot at 9 s; the flight began at 20 s.
    Those 40 are not missing and are never asked for; this flight's are."""
    led = DeliveryLedger()
    led.await_flight(1)
    led.marker(1, 9_000, 40, now_s=0.0)  # the 1 Hz count, on the ground
    assert windows(led, 5.0) == []  # on the ground: nothing is ours yet
    led.begin_flight(1, FlightStart(after_ms=20_000))
    assert led.flight_start(1) == FlightStart(after_ms=20_000, sent_before=40)
    led.sample(1, 30_000)
    led.marker(1, 30_000, 41, now_s=6.0)
    assert windows(led, 7.0) == []
    assert (led.sent(), led.missing()) == ({1: 1}, {1: 0})
    led.marker(1, 31_000, 43, now_s=7.0)  # two lost
    assert windows(led, 8.0) == [(1, 30_001, 31_000)]
    assert (led.sent(), led.missing()) == ({1: 3}, {1: 2})


def test_without_the_count_before_the_flight_it_asks_for_that_count_alone() -> None:
    """No marker from before the flight was heard: the empty window just
    after its start is asked for, whose answer is the count before it."""
    led = DeliveryLedger()
    led.await_flight(1)
    led.begin_flight(1, FlightStart(after_ms=20_000))
    led.sample(1, 30_000)
    led.marker(1, 30_000, 41, now_s=0.0)
    assert windows(led, 1.0) == [(1, 20_001, 20_001)]
    assert led.sent() == led.missing() == {}  # unknown, not reported as lost
    assert not led.delivered(0.0, {1})
    led.marker(1, 9_000, 40, now_s=1.1)  # the replay's count before its window
    assert windows(led, 2.5) == []
    assert led.delivered(0.0, {1})
    assert (led.sent(), led.missing()) == ({1: 1}, {1: 0})


def test_markers_heard_before_the_start_are_sorted_out_when_it_is_known() -> None:
    led = DeliveryLedger()
    led.await_flight(1)
    for t, n in ((5_000, 10), (9_000, 40), (4_000, 8)):
        led.marker(1, t, n, now_s=0.0)
    assert led.counted_by(1, 8_000) == 10
    led.begin_flight(1, FlightStart(after_ms=9_000))
    assert led.books[1].markers == []
    assert led.flight_start(1) == FlightStart(after_ms=9_000, sent_before=40)


def test_a_start_with_its_count_is_judged_at_once_and_from_boot_as_before() -> None:
    led = DeliveryLedger()
    led.begin_flight(1, FlightStart(after_ms=20_000, sent_before=40))
    led.marker(1, 30_000, 42, now_s=0.0)
    assert windows(led, 1.0) == [(1, 20_001, 30_000)]
    boot = DeliveryLedger()
    boot.begin_flight(1, FROM_BOOT)
    boot.marker(1, 30_000, 2, now_s=0.0)
    assert windows(boot, 1.0) == [(1, 0, 30_000)]


def test_a_flight_start_is_a_checked_value() -> None:
    with pytest.raises(ValueError, match="after_ms"):
        FlightStart(after_ms=-2)
    with pytest.raises(ValueError, match="sent_before"):
        FlightStart(after_ms=0, sent_before=-1)


# -- the collector ------------------------------------------------------------------


def _armed(armed: bool) -> Any:
    return heartbeat(armed=armed, mode=3 if armed else 0)


def on_ground(t_ms: int) -> Any:
    return position(t_ms, 0.0, alt_m=0.0)


def test_the_flight_begins_when_the_vehicle_arms_after_it_was_on_the_ground() -> None:
    """What a vehicle sends before it arms, and any sample older than that,
    is an earlier flight's: never journaled, never asked for."""
    out: list[Sample] = []
    c = Collector(waypoints={(SYSID, 3): WP}, sink=out.append)
    c.on_message(SYSID, _armed(False), 0.0)
    c.on_message(SYSID, marker(9_000, 40), 0.0)  # the last flight's count
    c.on_message(SYSID, on_ground(20_000), 0.1)
    c.on_message(SYSID, rssi(9_000), 0.1)  # late, from the last flight
    assert c.replay_requests(2.0) == []
    c.on_message(SYSID, _armed(True), 2.0)
    assert c.flight_starts() == {SYSID: FlightStart(after_ms=20_000, sent_before=40)}
    c.on_message(SYSID, replayed(8_800, seq=3), 2.1)  # an old request's answer
    c.on_message(SYSID, current(3), 2.2)
    for t in (30_000, 30_200):
        c.on_message(SYSID, position(t, 0.0), 2.2)
    c.on_message(SYSID, rssi(30_000), 2.2)
    c.on_message(SYSID, marker(30_000, 41), 2.2)
    c.flush(3.0)
    assert [s.time_boot_ms for s in out] == [30_000]
    assert c.earlier == 2
    assert c.replay_requests(4.0) == []
    assert (c.ledger.sent(), c.ledger.missing()) == ({SYSID: 1}, {SYSID: 0})


def test_a_vehicle_quiet_on_the_ground_had_counted_nothing() -> None:
    """A payload repeats its count once it has one (ArduPilot's rssi.lua only
    after its first sample): 1.5 s on the ground without a count means it
    counted nothing before this flight; less than that says nothing."""
    for armed_at_s, before in ((1.6, 0), (1.0, None)):
        c = Collector(waypoints={}, sink=lambda _s: None)
        c.on_message(SYSID, _armed(False), 0.0)
        c.on_message(SYSID, on_ground(20_000), 0.5)
        c.on_message(SYSID, _armed(True), armed_at_s)
        assert c.flight_starts() == {
            SYSID: FlightStart(after_ms=20_000, sent_before=before)
        }


def test_in_the_air_the_flight_has_begun_even_if_the_armed_heartbeat_is_lost() -> None:
    """At a high simulator speedup a lost heartbeat is many seconds of
    flight: the first report in the air ends the time before the flight."""
    c = Collector(waypoints={}, sink=lambda _s: None)
    c.on_message(SYSID, _armed(False), 0.0)
    c.on_message(SYSID, on_ground(20_000), 0.1)
    c.on_message(SYSID, position(25_000, 0.0, alt_m=30.0), 0.2)
    c.on_message(SYSID, position(40_000, 0.0), 0.3)
    c.on_message(SYSID, _armed(True), 0.4)
    assert c.flight_starts() == {SYSID: FlightStart(after_ms=20_000)}
    c.on_message(SYSID, rssi(39_000), 0.4)
    c.flush(1.0, force=True)
    assert c.earlier == 0
    assert c.written == 1


def test_armed_before_any_time_was_heard_the_next_position_starts_it() -> None:
    c = Collector(waypoints={}, sink=lambda _s: None)
    c.on_message(SYSID, _armed(False), 0.0)
    c.on_message(SYSID, _armed(True), 0.1)
    assert c.flight_starts() == {}
    c.on_message(SYSID, on_ground(20_000), 0.2)
    assert c.flight_starts() == {SYSID: FlightStart(after_ms=19_999)}


def test_a_vehicle_first_heard_armed_flies_its_given_start_else_from_boot() -> None:
    """``--resume``: the vehicles are in the air (or landed already, when
    the heartbeat cannot say which flight): a given start holds, else boot."""
    given = FlightStart(after_ms=20_000, sent_before=40)
    c = Collector(waypoints={}, sink=lambda _s: None, starts={SYSID: given})
    c.on_message(SYSID, _armed(False), 0.0)  # landed before the gcs came back
    assert c.flight_starts() == {SYSID: given}
    c.on_message(SYSID, marker(30_000, 42), 0.0)
    assert [(m.x, m.y) for _, m in c.replay_requests(1.0)] == [(20_001, 30_000)]
    d = Collector(waypoints={}, sink=lambda _s: None)
    d.on_message(SYSID, _armed(True), 0.0)
    assert d.flight_starts() == {SYSID: FROM_BOOT}


def test_other_components_heartbeats_say_nothing_about_the_flight() -> None:
    c = Collector(waypoints={}, sink=lambda _s: None)
    camera = mavlink2.MAVLink_heartbeat_message(
        mavlink2.MAV_TYPE_CAMERA, mavlink2.MAV_AUTOPILOT_INVALID, 0, 0, 4, 3
    )
    c.on_message(SYSID, camera, 0.0)
    c.on_message(SYSID, marker(9_000, 40), 0.0)
    assert [(m.x, m.y) for _, m in c.replay_requests(1.0)] == [(0, 9_000)]


def test_a_reboot_starts_the_vehicle_over() -> None:
    c = Collector(waypoints={}, sink=lambda _s: None)
    for msg in (_armed(False), on_ground(500_000), _armed(True)):
        c.on_message(SYSID, msg, 0.0)
    assert c.flight_starts() == {SYSID: FlightStart(after_ms=500_000)}
    c.on_message(SYSID, position(3_000, 0.0), 1.0)  # a new boot
    assert c.flight_starts() == {}
    c.on_message(SYSID, _armed(True), 1.1)  # flying again, this boot
    assert c.flight_starts() == {SYSID: FROM_BOOT}


def test_flight_starts_from_a_log_that_begins_on_the_ground() -> None:
    """What ``gcs fly --resume`` reads from the flight's tlog: the start of
    each vehicle's flight and the count before it; boot for a vehicle the
    log does not show, and for a log that is not there."""
    mav = mavlink2.MAVLink(None, srcSystem=SYSID, srcComponent=1)
    gcs = mavlink2.MAVLink(None, srcSystem=GCS_SYSID, srcComponent=190)
    log = bytearray()

    def record(m: Any, sender: Any = mav) -> None:
        log.extend((1_700_000_000_000_000 + len(log)).to_bytes(8, "big"))
        log.extend(m.pack(sender))

    record(mavlink2.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3), gcs)
    record(mavlink2.MAVLink_heartbeat_message(2, 3, 1, 0, 3, 3))
    record(mavlink2.MAVLink_named_value_int_message(9_000, b"RSSI_N", 40))
    record(mavlink2.MAVLink_global_position_int_message(20_000, 0, 0, 0, 0, 0, 0, 0, 0))
    armed = mavlink2.MAV_MODE_FLAG_SAFETY_ARMED | 1
    record(mavlink2.MAVLink_heartbeat_message(2, 3, armed, 3, 4, 3))
    starts = flight_starts_from_bytes(bytes(log), [SYSID, 7])
    assert starts == {
        SYSID: FlightStart(after_ms=20_000, sent_before=40),
        7: FROM_BOOT,
    }
    assert read_earlier_flight(
        Path("/nonexistent/flight.tlog"), [SYSID]
    ) == EarlierFlight(starts={SYSID: FROM_BOOT}, flown=None)


def test_the_vehicles_a_log_shows_in_the_air(tmp_path: Path) -> None:
    """Whether a vehicle on the ground after ``gcs fly --resume`` has landed
    or never took off: its landed state, or its height when it streams none;
    the gcs's own frames and a torn last record change nothing."""
    log = bytearray()

    def record(m: Any, sysid: int) -> None:
        log.extend((1_700_000_000_000_000 + len(log)).to_bytes(8, "big"))
        log.extend(m.pack(mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=1)))

    in_air = mavlink2.MAV_LANDED_STATE_IN_AIR
    ground = mavlink2.MAV_LANDED_STATE_ON_GROUND
    for sysid in (1, 2, 3, 4):
        record(mavlink2.MAVLink_extended_sys_state_message(0, ground), sysid)
    record(mavlink2.MAVLink_extended_sys_state_message(0, in_air), 1)
    record(
        mavlink2.MAVLink_global_position_int_message(9, 0, 0, 0, 30_000, 0, 0, 0, 0), 2
    )
    record(
        mavlink2.MAVLink_global_position_int_message(9, 0, 0, 0, 1_500, 0, 0, 0, 0), 3
    )
    record(mavlink2.MAVLink_extended_sys_state_message(0, in_air), GCS_SYSID)
    whole = bytes(log)
    assert flown_from_bytes(whole, [1, 2, 3, 4]) == {1, 2}
    assert flown_from_bytes(whole[:-3], [1, 2, 3, 4]) == {1, 2}
    assert flown_from_bytes(whole, [3, 4]) == frozenset()
    path = tmp_path / "flight.tlog"
    path.write_bytes(whole)
    earlier = read_earlier_flight(path, [1, 4])
    assert earlier.flown == {1}
    assert set(earlier.starts) == {1, 4}


# -- whole flights on one simulator ---------------------------------------------------


@pytest.fixture(scope="module")
def plan(tmp_path_factory: pytest.TempPathFactory) -> FlightPlan:
    out = tmp_path_factory.mktemp("plan") / "out"
    return _plan(out)


def fly_from(
    fp: FlightPlan,
    sim: MemorySim,
    out: Path,
    *,
    resume: bool = False,
    start_late: bool = False,
    max_flight_s: float = 3600.0,
    settle_s: float = 2.0,
    watch: Callable[[Received], None] | None = None,
    say: Say = quiet,
) -> FlightResult:
    """``gcs fly OUT`` (``--resume``, ``--start-late``) on the simulator's
    vehicles in memory: the flight's files in ``out``, the missions uploaded
    for a new flight, then :func:`gcs.fleet_flight.fly_connected` as ``gcs
    fly`` runs it; ``watch`` gets every message the collector does."""
    options = FlightOptions(settle_s=settle_s, max_flight_s=max_flight_s)
    with open_flight(fp, out, resume=resume) as files:
        collect = files.feed

        def feed(rec: Received) -> None:
            collect(rec)
            if watch is not None:
                watch(rec)

        with join(
            fp,
            [sim.link()],
            clock=sim.clock,
            timeout_s=10.0,
            tap=files.tlog.write,
            on_message=feed,
        ) as fleet:
            if not resume:
                upload_missions(fleet, fp, on_message=feed)
            return fly_connected(
                fp,
                fleet,
                replace(files, feed=feed),
                options,
                resume=resume,
                start_late=start_late,
                say=say,
            )


def sampled(sim: MemorySim, fp: FlightPlan, after: dict[int, int]) -> set[SampleKey]:
    """The samples the payloads took after ``after[sysid]`` (``time_boot_ms``)."""
    return {
        (s, inst.time_boot_ms, beacon)
        for s in fp.sysids
        for inst in sim.vehicle(s).payload.instants
        if inst.time_boot_ms > after[s]
        for beacon, _ in inst.samples
    }


def last_sampled(sim: MemorySim, fp: FlightPlan) -> dict[int, int]:
    return {s: _last(sim.vehicle(s).payload) for s in fp.sysids}


def _last(log: PayloadLog) -> int:
    return log.instants[-1].time_boot_ms if log.instants else -1


def replay_windows(out: Path) -> list[tuple[int, int, int]]:
    """The replay requests the gcs sent, from its tlog: (sysid, first, last)."""
    asked = []
    for _, m in iter_tlog_messages(read_tlog_bytes(out / "flight.tlog"), TlogScan()):
        if (
            isinstance(m, mavlink2.MAVLink_command_int_message)
            and m.command == REPLAY_COMMAND
        ):
            asked.append((int(m.target_system), int(m.x), int(m.y)))
    return asked


def worst_fix_error_m(fp: FlightPlan, samples: tuple[Sample, ...]) -> float:
    """The largest distance of a fix from its target (the world is the
    scenario's: beacons where the CSV says, noise-free)."""
    frame = LocalFrame(fp.home)
    worst = 0.0
    for target, found in zip(
        fp.plan.scenario.targets,
        locate_samples(fp.plan.scenario, samples, frame=frame),
        strict=True,
    ):
        assert found.position is not None, target.name
        p = found.position
        t = target.position
        a, b = frame.to_enu(
            [
                [p.lat_deg, p.lon_deg, fp.home.alt_m + p.alt_m],
                [t.lat_deg, t.lon_deg, fp.home.alt_m + t.alt_m],
            ]
        )
        worst = max(worst, math.dist(a[:2], b[:2]))
    return worst


def test_a_second_flight_on_the_same_simulator_journals_only_its_own_samples(
    plan: FlightPlan, tmp_path: Path
) -> None:
    """``gcs fly`` twice on one simulator that stays up: the second journal
    holds exactly what the vehicles sampled in the second flight, nothing
    of the first is asked for again, and every fix is as good as the first's."""
    sim = memory_sim(plan)
    first = fly_from(plan, sim, tmp_path / "first")
    assert first.missing == {}
    assert first.samples > 0
    ended = last_sampled(sim, plan)
    second = fly_from(plan, sim, tmp_path / "second")
    assert all(f.ok for f in second.flights.values())
    journal = read_journal(tmp_path / "second" / "measurements.jsonl").samples
    assert {s.key for s in journal} == sampled(sim, plan, ended)
    assert second.samples == len(journal) == first.samples  # the same flight again
    assert (second.replayed, second.missing) == (0, {})
    assert sum(second.sent.values()) == second.samples  # "720 of the 720"
    assert all(x > ended[s] for s, x, _ in replay_windows(tmp_path / "second"))
    assert worst_fix_error_m(plan, journal) < 0.5


def test_through_loss_the_second_flight_replays_only_its_own_samples(
    plan: FlightPlan, tmp_path: Path
) -> None:
    """10 % loss and duplication each way: the second flight's lost samples
    are replayed, and only those (every window asked for is after the
    first flight's last sample)."""
    bad = FaultSpec(loss_pct=10, duplicate_pct=10)
    sim = memory_sim(plan, faults=Faults(inbound=bad, outbound=bad), seed=7)
    fly_from(plan, sim, tmp_path / "first", settle_s=5.0)
    ended = last_sampled(sim, plan)
    # Time for a replay lost twice (a window of 100 samples at 10 % loss).
    second = fly_from(plan, sim, tmp_path / "second", settle_s=5.0)
    journal = read_journal(tmp_path / "second" / "measurements.jsonl").samples
    keys = {s.key for s in journal}
    assert all(t > ended[s] for s, t, _ in keys)  # nothing of the first flight
    # At 100x a start command whose ACK is lost can be retried after the
    # vehicle landed: ArduCopter accepts it disarmed and the flight counts
    # what it saw from the first send, so such a vehicle lands ok (seed 7:
    # all six). One whose every retry is lost fails, and its lost samples
    # are not asked for. The others hold exactly their own.
    ok = {s for s, f in second.flights.items() if f.ok}
    assert len(ok) >= 4
    assert {k for k in keys if k[0] in ok} == {
        k for k in sampled(sim, plan, ended) if k[0] in ok
    }
    assert {s: n for s, n in second.missing.items() if s in ok} == {}
    assert second.replayed > 0
    asked = replay_windows(tmp_path / "second")
    assert asked
    assert all(x > ended[s] for s, x, _ in asked)


def test_resumed_after_an_earlier_flight_it_recovers_only_this_flights_samples(
    plan: FlightPlan, tmp_path: Path
) -> None:
    """The second flight's gcs stops listening mid-flight; the vehicles fly
    on unheard; ``gcs fly --resume`` reads where each flight began from the
    flight's tlog and recovers exactly this flight's samples (the old
    ledger counted from boot and fetched the first flight's too)."""
    sim = memory_sim(plan)
    fly_from(plan, sim, tmp_path / "first")
    ended = last_sampled(sim, plan)
    out = tmp_path / "second"
    cut = fly_from(plan, sim, out, max_flight_s=0.9)  # monitoring gives up
    assert all(f.cause and "still flying" in f.cause for f in cut.flights.values())
    before = read_journal(out / "measurements.jsonl").samples
    assert before
    sim.clock.advance(0.3)  # 30 s of flight with no gcs listening
    sim.advance(sim.clock())
    resumed = fly_from(plan, sim, out, resume=True)
    assert all(f.ok for f in resumed.flights.values())
    journal = read_journal(out / "measurements.jsonl").samples
    assert journal[: len(before)] == before
    assert {s.key for s in journal} == sampled(sim, plan, ended)
    assert len(journal) == len({s.key for s in journal})
    assert resumed.replayed > 0
    assert resumed.missing == {}
    assert all(x > ended[s] for s, x, _ in replay_windows(out))

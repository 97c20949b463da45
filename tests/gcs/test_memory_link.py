"""gcs.link.MemoryLink and a Fleet on a virtual clock, against the simulator's
vehicles in this process (tests/memory_sim.py): the mission protocol driver
(``run_transfers``), the stream requests (gcs.streams), heartbeat loss, and
whole flights through the library's upload, verify and fly drivers, over real
MAVLink bytes, with no socket and in virtual time (milliseconds of wall time
for seconds of the clock; a flight of six vehicles in about a second).
"""

from __future__ import annotations

import errno
import re
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from gcs import mavlink
from gcs.cli import main
from gcs.collect import Collector
from gcs.embedded_run import Phases, energy_table, run_mission
from gcs.errors import (
    FlightFailedError,
    LinkTimeoutError,
    SigningError,
    VehicleMismatchError,
)
from gcs.fleet_flight import FlightOptions, FlightResult, fly, open_flight, report
from gcs.flight import MAX_REARMS, FlightPlan, load_flight_plan
from gcs.journal import JournalWriteError, Sample, read_journal
from gcs.link import LINK_LOSS_S, Fleet, MemoryLink, Received, UdpLink, VirtualClock
from gcs.mission_client import (
    Clear,
    Download,
    Timeouts,
    Transfer,
    Upload,
    compare_missions,
    run_transfers,
)
from gcs.session import check_vehicles, join, upload_missions, verify_missions
from gcs.streams import DEFAULT_INTERVALS_S, StreamService
from gcs.tlog import (
    TlogScan,
    complete_tlog_length,
    iter_tlog_messages,
    read_tlog_bytes,
)
from planner.types import GeoPoint, MissionItem
from planner.world import world_from_scenario
from sitl.autopilot import VehicleConfig
from sitl.battery import BatteryModel
from sitl.faults import Faults, FaultSpec
from sitl.server import ServerConfig
from sitl.vehicle import FlightParams
from tests.conftest import MISSIONS
from tests.gcs.test_mission_client import survey
from tests.memory_sim import MemorySim
from tests.px4_defaults import PX4_DEFAULTS

# Every loop below is bounded on the virtual clock; this guards the stepping itself.
pytestmark = pytest.mark.timeout(60)

KEY = bytes.fromhex("42" * 32)


def upload_and_verify(
    fleet: Fleet,
    missions: dict[int, tuple[MissionItem, ...]],
    *,
    firmware: str = "ardupilot",
    max_s: float = 60.0,
) -> dict[int, Upload]:
    """What ``gcs upload`` does: upload every mission, read each back, compare."""
    ups = {s: Upload(s, items=items) for s, items in missions.items()}
    run_transfers(fleet, ups, max_s=max_s)
    assert {s: u.error for s, u in ups.items()} == dict.fromkeys(missions)
    downs = {s: Download(s) for s in missions}
    run_transfers(fleet, downs, max_s=max_s)
    for s, d in downs.items():
        assert d.error is None
        assert compare_missions(missions[s], d.items, firmware=firmware) == []
    return ups


# -- the clock and the link ---------------------------------------------------------


def test_virtual_clock_moves_only_forward() -> None:
    clock = VirtualClock(10.0)
    clock.advance_to(9.0)
    assert clock() == 10.0
    clock.advance(0.5)
    clock.advance_to(12.0)
    assert clock() == 12.0
    with pytest.raises(ValueError, match="forward"):
        clock.advance(-1.0)


def test_a_fleet_of_memory_links_runs_on_their_clock_only() -> None:
    sim = MemorySim.of(1)
    with pytest.raises(ValueError, match="VirtualClock"):
        Fleet([sim.link()])  # the default wall clock
    with pytest.raises(ValueError, match="VirtualClock"):
        Fleet([sim.link()], clock=VirtualClock())
    udp = UdpLink()
    try:
        with pytest.raises(ValueError, match="not both"):
            Fleet([sim.link(), udp], clock=sim.clock)
    finally:
        udp.close()
    link = sim.link()
    with pytest.raises(Exception, match="no reader thread"):
        link.start_reader(None)  # type: ignore[arg-type]


def test_frames_are_real_mavlink_2_both_ways() -> None:
    sim = MemorySim.of(2)
    link = sim.link()
    with Fleet([link], clock=sim.clock) as fleet:
        heard = fleet.wait_heartbeats([1, 2], timeout_s=5)
        assert set(heard) == {1, 2}
        assert int(heard[1].autopilot) == mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA
        fleet.send(mavlink.request_message(2, mavlink2.MAVLINK_MSG_ID_HOME_POSITION), 2)
        got: list[Received] = []
        deadline = fleet.clock() + 3.0
        while fleet.clock() < deadline and not any(
            r.msg.get_type() == "COMMAND_ACK" for r in got
        ):
            got += fleet.poll(0.05)
    rec = next(r for r in got if r.msg.get_type() == "COMMAND_ACK")
    assert rec.frame[0] == 0xFD  # a MAVLink 2 frame, decoded by the link's dialect
    assert (rec.sysid, rec.msg.get_srcComponent()) == (2, mavlink.AUTOPILOT_COMPID)
    assert link.sent_frames >= 2  # our heartbeat and the command, packed by the link
    assert sim.counters(2)["messages_in"] >= 2
    # The command went to sysid 2 only; our heartbeat to both.
    assert sim.counters(1)["messages_in"] == sim.counters(2)["messages_in"] - 1


def test_poll_steps_the_peers_event_by_event_up_to_its_timeout() -> None:
    sim = MemorySim.of(1)  # ArduPilot: HEARTBEAT at 1 Hz only, until asked
    with sim.fleet() as fleet:
        assert [r.msg.get_type() for r in fleet.poll(0.05)] == ["HEARTBEAT"]
        assert fleet.clock() == 0.0  # sent at boot: no time passed
        assert fleet.poll(0.5) == []
        assert fleet.clock() == pytest.approx(0.5)  # waited the whole timeout
        (rec,) = fleet.poll(5.0)  # returns with the next heartbeat, not after 5 s
        # (1 s later on the vehicle's clock, which a 20 ms tick leads)
        assert rec.time_s == fleet.clock() == pytest.approx(0.98)
        # The loop every driver is written as runs on the virtual clock.
        beats = 0
        deadline = fleet.clock() + 10.0
        while fleet.clock() < deadline:
            beats += sum(r.msg.get_type() == "HEARTBEAT" for r in fleet.poll(0.05))
        assert beats == 10
        assert deadline <= fleet.clock() <= deadline + 0.05
        # Our heartbeat went out at 1 Hz of the same clock, and got there.
        assert fleet.links[0].sent_frames == sim.counters(1)["messages_in"] == 11
        sim.kill(1)
        t0 = fleet.clock()
        assert fleet.poll(2.0) == []  # nothing comes: the whole timeout passes
        assert fleet.clock() == pytest.approx(t0 + 2.0)


# -- the mission protocol driver ----------------------------------------------------


def test_upload_and_verify_four_vehicles_concurrently() -> None:
    sim = MemorySim.of(4)
    missions = {s: survey(3 + 2 * s) for s in (1, 2, 3, 4)}
    with sim.fleet() as fleet:
        fleet.wait_heartbeats([1, 2, 3, 4], timeout_s=5)
        ups = upload_and_verify(fleet, missions)
    assert all(u.confirmed for u in ups.values())
    for s, items in missions.items():  # on board, as ArduPilot stores it
        assert compare_missions(items, sim.vehicle(s).missions.mission(0)) == []


def test_upload_and_verify_px4_vehicles() -> None:
    sim = MemorySim.of(2, autopilot="px4")
    missions = {s: survey(4, home=False) for s in (1, 2)}
    with sim.fleet() as fleet:
        fleet.wait_heartbeats([1, 2], timeout_s=5)
        upload_and_verify(fleet, missions, firmware="px4")


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_upload_and_verify_through_loss_duplication_reordering_and_latency(
    seed: int,
) -> None:
    bad = FaultSpec(loss_pct=20, duplicate_pct=10, reorder_pct=10, latency_ms=40)
    sim = MemorySim.of(3, faults=Faults(inbound=bad, outbound=bad), seed=seed)
    missions = {s: survey(8) for s in (1, 2, 3)}
    with sim.fleet() as fleet:
        fleet.wait_heartbeats([1, 2, 3], timeout_s=10)
        ups = upload_and_verify(fleet, missions)
    assert all(u.confirmed for u in ups.values())
    for line in ("inbound", "outbound"):
        faults = [getattr(node, line).counts for node in sim.nodes]
        assert all(f["lost"] and f["duplicated"] for f in faults)
    assert sum(sim.counters(s).get("duplicates_dropped", 0) for s in missions) > 0


def test_upload_waits_while_the_vehicle_boots() -> None:
    """ArduPilot's store holds 0 items for a while after boot (NO_SPACE)."""
    sim = MemorySim.of(1, boot_s=5.0)
    with sim.fleet() as fleet:
        fleet.wait_heartbeats([1], timeout_s=5)
        (up,) = upload_and_verify(fleet, {1: survey(3)}).values()
    assert 4.0 <= up.not_ready_s <= 5.0
    assert fleet.clock() >= 5.0


def test_a_vehicle_that_never_answers_times_out_after_the_retries() -> None:
    sim = MemorySim.of(2)
    with sim.fleet() as fleet:
        fleet.wait_heartbeats([1, 2], timeout_s=5)
        sim.kill(2)
        t0 = fleet.clock()
        ups = {s: Upload(s, items=survey(3)) for s in (1, 2)}
        run_transfers(fleet, ups, max_s=60)
    assert ups[1].error is None
    assert isinstance(ups[2].error, LinkTimeoutError)
    # MISSION_COUNT sent, then re-sent 5 times 1.5 s apart: given up at 9 s
    # (each timeout noticed by the driver's next 20 ms poll).
    assert fleet.clock() - t0 == pytest.approx(6 * 1.5, abs=6 * 0.02)


def test_run_transfers_is_bounded_by_max_s() -> None:
    sim = MemorySim.of(1)
    slow = Timeouts(ack_s=100.0)
    with sim.fleet() as fleet:
        fleet.wait_heartbeats([1], timeout_s=5)
        sim.kill(1)
        t0 = fleet.clock()
        transfers: dict[int, Transfer] = {1: Download(1, timeouts=slow)}
        run_transfers(fleet, transfers, max_s=20)
    assert isinstance(transfers[1].error, LinkTimeoutError)
    assert "after 20 s" in str(transfers[1].error)
    assert fleet.clock() - t0 == pytest.approx(20.0, abs=0.05)


def test_clear_then_nothing_on_board() -> None:
    sim = MemorySim.of(2)
    with sim.fleet() as fleet:
        fleet.wait_heartbeats([1, 2], timeout_s=5)
        upload_and_verify(fleet, {1: survey(3), 2: survey(3)})
        clears: dict[int, Transfer] = {1: Clear(1)}
        run_transfers(fleet, clears)
        assert clears[1].error is None
        downs = {s: Download(s) for s in (1, 2)}
        run_transfers(fleet, downs)
    assert len(downs[1].items) <= 1  # ArduPilot keeps its home slot
    assert compare_missions(survey(3), downs[2].items) == []  # not sysid 2's


def test_signed_link_uploads_and_an_unsigned_one_is_ignored() -> None:
    sim = MemorySim.of(1, signing_key=KEY)
    with sim.fleet(signing_key=KEY) as fleet:
        fleet.wait_heartbeats([1], timeout_s=5)
        upload_and_verify(fleet, {1: survey(2)})
    assert sim.counters(1).get("unsigned_rejected", 0) == 0
    quick = Timeouts(ack_s=0.2, retries=2)
    with sim.fleet() as fleet:
        fleet.wait_heartbeats([1], timeout_s=5)
        up: dict[int, Transfer] = {1: Upload(1, items=survey(2), timeouts=quick)}
        run_transfers(fleet, up, max_s=20)
    assert isinstance(up[1].error, LinkTimeoutError)
    assert sim.counters(1)["unsigned_rejected"] >= 3


# -- streams and heartbeats ----------------------------------------------------------


def test_stream_requests_round_trip_and_the_rates_follow() -> None:
    """ArduPilot streams nothing until asked: every wanted message is asked
    for once (a clean link), accepted, and then arrives at its rate."""
    sim = MemorySim.of(2)
    streams = StreamService()
    heard: dict[tuple[int, str], int] = {}
    with sim.fleet(streams=streams) as fleet:
        fleet.wait_heartbeats([1, 2], timeout_s=5)
        while not all(k.settled for k in streams.keepers.values()):
            fleet.poll(0.05)
            assert fleet.clock() < 5.0
        t0 = fleet.clock()
        assert t0 < 0.5  # answered at once, one request after the other
        while fleet.clock() < t0 + 10.0:
            for rec in fleet.poll(0.05):
                key = (rec.sysid, rec.msg.get_type())
                heard[key] = heard.get(key, 0) + 1
    for sysid, keeper in streams.keepers.items():
        assert keeper.requests_sent == len(DEFAULT_INTERVALS_S)
        assert (keeper.refused, keeper.fallback, keeper.rerequests) == ({}, set(), 0)
        for name, interval in DEFAULT_INTERVALS_S.items():
            assert heard[(sysid, name)] == pytest.approx(10.0 / interval, abs=1.5)


def test_heartbeat_loss_is_reported_once_at_three_seconds() -> None:
    sim = MemorySim.of(2, kill_at_s=((2, 2.0),))
    lost: dict[int, float] = {}
    with sim.fleet() as fleet:
        fleet.wait_heartbeats([1, 2], timeout_s=5)
        while fleet.clock() < 15.0:
            fleet.poll(0.05)
            now = fleet.clock()
            for s in fleet.lost(now):
                assert s not in lost
                lost[s] = fleet.silent_s(s, now) or 0.0
    assert list(lost) == [2]
    assert LINK_LOSS_S <= lost[2] < LINK_LOSS_S + 0.06


def test_a_dropout_is_lost_then_restored_and_the_streams_are_asked_again() -> None:
    sim = MemorySim.of(1)
    streams = StreamService()
    with sim.fleet(streams=streams) as fleet:
        fleet.wait_heartbeats([1], timeout_s=5)
        while fleet.clock() < 3.0:
            fleet.poll(0.05)
        keeper = streams.keepers[1]
        asked = keeper.requests_sent
        sim.mute(1, 5.0)  # a radio dropout: 5 s of silence
        events: list[tuple[str, float]] = []
        while fleet.clock() < 12.0:
            fleet.poll(0.05)
            events += [("lost", fleet.clock()) for _ in fleet.lost(fleet.clock())]
        assert [what for what, _ in events] == ["lost"]
        assert events[0][1] == pytest.approx(6.0, abs=0.06)  # 3 s into it
        silent = fleet.silent_s(1, fleet.clock())
        assert silent is not None
        assert silent < 1.0  # heard again
        assert keeper.rerequests == 1  # the link came back: asked again
        assert keeper.requests_sent == asked + len(DEFAULT_INTERVALS_S)
        assert keeper.settled


def test_after_a_reboot_the_streams_are_asked_for_again() -> None:
    """A rebooted ArduPilot sends only HEARTBEAT (it forgot what it was asked
    for): the streams that stopped are asked for again once stale."""
    sim = MemorySim.of(1)
    streams = StreamService()
    with sim.fleet(streams=streams) as fleet:
        fleet.wait_heartbeats([1], timeout_s=5)
        while fleet.clock() < 5.0:
            fleet.poll(0.05)
        sim.reboot(1)  # silent for 1.5 s, then boots with its streams forgotten
        keeper = streams.keepers[1]
        while fleet.clock() < 5.0 + keeper.stale_after_s + 1.0:
            fleet.poll(0.05)
            assert fleet.lost(fleet.clock()) == []  # 1.5 s is no link loss
        assert keeper.rerequests >= 1
        positions = 0
        t0 = fleet.clock()
        while fleet.clock() < t0 + 2.0:
            positions += sum(
                r.msg.get_type() == "GLOBAL_POSITION_INT" for r in fleet.poll(0.05)
            )
        assert positions == pytest.approx(10, abs=1)  # 5 Hz again


# -- a whole flight ------------------------------------------------------------------


def _plan(out: Path, *args: str) -> FlightPlan:
    """small.csv for 6 vehicles that fly, climb and descend as :data:`FAST`
    does (the gcs checks the vehicles' WPNAV_SPEED, WPNAV_SPEED_UP/DN, or
    PX4's, against the plan)."""
    small = str(MISSIONS / "small.csv")
    speeds = ["--speed", "40", "--climb-speed", "20", "--descent-speed", "20"]
    assert main(["plan", small, "--uavs", "6", "--out", str(out), *speeds, *args]) == 0
    return load_flight_plan(out)


@pytest.fixture(scope="module")
def small_plan(tmp_path_factory: pytest.TempPathFactory) -> FlightPlan:
    return _plan(tmp_path_factory.mktemp("plan") / "out")


@pytest.fixture(scope="module")
def small_px4_plan(tmp_path_factory: pytest.TempPathFactory) -> FlightPlan:
    return _plan(tmp_path_factory.mktemp("plan") / "out", "--firmware", "px4")


FAST = FlightParams(cruise_speed_m_s=40.0, climb_speed_m_s=20.0, descent_speed_m_s=20.0)
"""Flown at 40 m/s, so a flight is short in simulated time too."""


def launch_home(fp: FlightPlan, sysid: int) -> GeoPoint:
    """Where a vehicle stands: its planned launch point (AMSL), as the
    simulator places it from world.json."""
    p = fp.launch_points.get(sysid)
    if p is None:
        return fp.home
    return GeoPoint(lat_deg=p.lat_deg, lon_deg=p.lon_deg, alt_m=fp.home.alt_m + p.alt_m)


def memory_sim(
    fp: FlightPlan, *, flight: FlightParams = FAST, **server: Any
) -> MemorySim:
    """The plan's vehicles, sped up 100 times; ``server`` are
    :class:`ServerConfig` fields."""
    vehicles = tuple(
        VehicleConfig(
            sysid=s,
            autopilot=fp.firmware,
            home=launch_home(fp, s),
            boot_s=1.0,
            flight=flight,
        )
        for s in fp.sysids
    )
    world = world_from_scenario(fp.plan.scenario)
    return MemorySim(
        ServerConfig(vehicles=vehicles, speedup=100.0, world=world, **server)
    )


def fly_in_memory(
    fp: FlightPlan,
    sim: MemorySim,
    *,
    link_timeout_s: float = 10.0,
    settle_s: float = 2.0,
) -> tuple[FlightResult, list[Sample]]:
    """What ``gcs run`` does once the simulator runs, in memory: the library's
    upload, verify and fly drivers over a Fleet on the virtual clock; what
    they say goes to stderr."""
    samples: list[Sample] = []
    collector = Collector(waypoints=fp.waypoints, sink=samples.append)

    def feed(rec: Received) -> None:
        collector.on_message(rec.sysid, rec.msg, rec.time_s, rec.time_s)

    def say(text: str) -> None:
        print(text, file=sys.stderr)

    streams = StreamService(only=frozenset(fp.sysids))
    with sim.fleet(streams=streams, signing_key=sim.config.signing_key) as fleet:
        fleet.wait_heartbeats(fp.sysids, timeout_s=10)
        check_vehicles(fleet, fp, ())
        upload_missions(fleet, fp)
        assert verify_missions(fleet, fp) == {s: [] for s in fp.sysids}
        options = FlightOptions(settle_s=settle_s, link_timeout_s=link_timeout_s)
        result = fly(fp, fleet, collector, options, feed=feed, say=say)
    return result, samples


def test_upload_verify_and_fly_six_vehicles_in_virtual_time(
    small_plan: FlightPlan, capsys: pytest.CaptureFixture[str]
) -> None:
    result, samples = fly_in_memory(small_plan, memory_sim(small_plan))
    capsys.readouterr()
    assert {s: f.state_text for s, f in result.flights.items()} == dict.fromkeys(
        small_plan.sysids, "landed"
    )
    assert all(f.ok for f in result.flights.values())
    # Every sample the vehicles sent is in the journal's sink, once.
    assert result.missing == {}
    assert len(samples) == result.samples == sum(result.sent.values()) > 0
    assert all(s.hover and s.target is not None for s in samples)


# The heaviest flight here: about 17 s of CPU alone, and past the module's
# 60 s guard once when three test workers shared two cores; the guard is
# for a hang, not a time limit.
@pytest.mark.timeout(120)
def test_fly_through_loss_and_duplication_replays_what_was_lost(
    small_plan: FlightPlan, capsys: pytest.CaptureFixture[str]
) -> None:
    """10 % loss and 10 % duplication each way: every mission verified, every
    vehicle landed, and the sink holds exactly what the vehicles sent, the
    lost samples fetched again by replay (within the default 10 s settle: a
    replay lost both ways twice in a row takes more than 2 s to come)."""
    bad = FaultSpec(loss_pct=10, duplicate_pct=10)
    sim = memory_sim(small_plan, faults=Faults(inbound=bad, outbound=bad), seed=2)
    result, samples = fly_in_memory(small_plan, sim, settle_s=FlightOptions().settle_s)
    capsys.readouterr()
    assert all(f.ok for f in result.flights.values())
    assert result.duplicates > 0
    assert result.replayed > 0
    assert result.missing == {}
    keys = {(s.sysid, s.time_boot_ms, s.beacon) for s in samples}
    assert len(keys) == len(samples) == sum(result.sent.values())


@pytest.mark.parametrize("fixture", ["small_plan", "small_px4_plan"])
def test_a_vehicle_that_disarms_before_its_takeoff_is_armed_again_and_flies(
    fixture: str, request: pytest.FixtureRequest, capsys: pytest.CaptureFixture[str]
) -> None:
    """Each vehicle auto-disarms 3 s after it arms (ArduCopter DISARM_DELAY,
    PX4 COM_DISARM_PRFLT), before the 5 s arm lead ends: the gcs sees it
    disarmed on the ground, arms it again and starts it at once; every
    vehicle lands, and the events name why (preflight's warning first). (An ArduCopter's takeoff waits
    2 s after arming, and the disarm timer runs meanwhile: the restart's four
    round trips have 1 s of its time, at 100 x not always enough.)"""
    fp: FlightPlan = request.getfixturevalue(fixture)
    sim = memory_sim(fp, flight=replace(FAST, disarm_delay_s=3.0))
    result, samples = fly_in_memory(fp, sim)
    err = capsys.readouterr().err
    assert all(f.ok for f in result.flights.values()), err[-3000:]
    assert all(1 <= f.rearms <= MAX_REARMS for f in result.flights.values())
    name = "DISARM_DELAY" if fp.firmware == "ardupilot" else "COM_DISARM_PRFLT"
    for s in fp.sysids:
        assert f"sysid {s}: {name} is 3 s, too short for its 5 s arm lead" in err
        assert f"sysid {s}: disarmed on the ground before its takeoff" in err
    assert result.missing == {}
    assert len(samples) == sum(result.sent.values()) > 0


def test_a_px4_vehicle_on_px4s_own_defaults_is_refused_before_it_arms(
    small_px4_plan: FlightPlan, capsys: pytest.CaptureFixture[str]
) -> None:
    """PX4's defaults fly another timeline (5 m/s, a 1.5 m/s takeoff, a
    landing slowing from 10 m to 5 m, no loiter): the gcs refuses the
    vehicle in preflight, naming the first parameter off and how to set it
    right, and it never arms; set as the plan says, it flies."""
    fp = small_px4_plan

    def param_set(name: str, value: float) -> Any:
        mav = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
        msg = mavlink2.MAVLink_param_set_message(
            2, 1, name.encode(), value, mavlink2.MAV_PARAM_TYPE_REAL32
        )
        return mav.decode(bytearray(msg.pack(mav)))

    sim = memory_sim(fp)
    for name, value in PX4_DEFAULTS.items():
        sim.vehicle(2).handle(param_set(name, value), now_s=0.0)
    result, _ = fly_in_memory(fp, sim)
    capsys.readouterr()
    assert result.flights[2].state_text == (
        "failed: MPC_XY_CRUISE is 5 (5 m/s), the plan's timeline assumes 40 "
        "(40 m/s): re-plan with --speed 5, or set MPC_XY_CRUISE 40"
    )
    assert not result.flights[2].airborne_seen
    assert all(result.flights[s].ok for s in fp.sysids if s != 2)
    sim = memory_sim(fp)
    for name, value in PX4_DEFAULTS.items():
        sim.vehicle(2).handle(param_set(name, value), now_s=0.0)
    # what the plan's timeline needs, named one by one as the gcs names them
    plan_values = {
        "MPC_XY_CRUISE": 40.0,
        "MPC_TKO_SPEED": 20.0,
        "MPC_Z_V_AUTO_UP": 20.0,
        "MPC_Z_VEL_MAX_UP": 20.0,
        "MPC_Z_V_AUTO_DN": 20.0,
        "MPC_Z_VEL_MAX_DN": 20.0,
        "MPC_LAND_SPEED": 0.5,
        "MPC_LAND_ALT2": 10.0,
        "RTL_DESCEND_ALT": 110.0,
        "RTL_LAND_DELAY": 5.0,
    }
    for name, value in plan_values.items():
        sim.vehicle(2).handle(param_set(name, value), now_s=0.0)
    result, _ = fly_in_memory(fp, sim)
    capsys.readouterr()
    assert all(f.ok for f in result.flights.values())


def test_a_vehicle_killed_mid_flight_is_reported_by_sysid(
    small_px4_plan: FlightPlan, capsys: pytest.CaptureFixture[str]
) -> None:
    """PX4 numbering and signing both ways; sysid 2 dies in the air: lost
    after 3 s, failed after the flight's link timeout (5 s here); the others
    land."""
    fp = small_px4_plan
    sim = memory_sim(fp, signing_key=KEY, kill_at_s=((2, 1.5),))
    result, _ = fly_in_memory(fp, sim, link_timeout_s=5.0)
    err = capsys.readouterr().err
    assert "fly: sysid 2: link lost (no heartbeat for 3.0 s)" in err
    flights = result.flights
    assert flights[2].airborne_seen  # it died in the air
    assert flights[2].state_text.startswith("failed: link lost (no heartbeat for 5.")
    assert all(flights[s].ok for s in fp.sysids if s != 2)
    assert all(sim.counters(s).get("unsigned_rejected", 0) == 0 for s in flights)
    with pytest.raises(FlightFailedError) as failed:  # what `gcs fly` exits with
        report(result)
    assert failed.value.exit_code == 1
    assert list(failed.value.failures) == [2]
    assert "sysid 2: link lost" in str(failed.value)


def test_battery_failsafe_is_reported_with_vehicle_and_cause(
    small_plan: FlightPlan, capsys: pytest.CaptureFixture[str]
) -> None:
    """A smaller battery than planned, with a reserve: every vehicle turns
    home early, and each is named with the cause."""
    battery = BatteryModel(capacity_j=120_000.0, reserve_j=60_000.0)
    sim = memory_sim(small_plan, flight=replace(FAST, battery=battery))
    result, _ = fly_in_memory(small_plan, sim)
    err = capsys.readouterr().err
    for s, f in result.flights.items():
        assert f.state_text.startswith("landed: early RTL"), s
        assert re.search(
            rf"sysid {s}: early RTL at item \d+ \(Battery reserve reached: RTL\)", err
        )
    with pytest.raises(FlightFailedError) as failed:  # what `gcs fly` exits with
        report(result)
    assert failed.value.exit_code == 1
    assert sorted(failed.value.failures) == sorted(small_plan.sysids)


def test_vehicles_that_are_not_the_plans_are_refused(small_plan: FlightPlan) -> None:
    """PX4 vehicles for an ArduPilot plan, and a sysid the plan does not have."""
    sim = MemorySim.of(7, autopilot="px4")
    with sim.fleet() as fleet:
        fleet.wait_heartbeats(range(1, 8), timeout_s=5)
        with pytest.raises(VehicleMismatchError) as err:
            check_vehicles(fleet, small_plan, ())
    assert "sysid 7 is not in the plan" in str(err.value)
    assert "re-plan with --firmware" in str(err.value)
    assert all(not sim.vehicle(s).missions.mission(0) for s in range(1, 8))


def test_twenty_virtual_seconds_of_streams_arrive_at_their_rates() -> None:
    """20 s of the virtual clock for three vehicles streaming all the gcs asks
    for: each position stream at its 5 Hz (what the flight tests above rely
    on; their wall time is in pytest's --durations, not asserted here)."""
    sim = MemorySim.of(3)
    positions: dict[int, int] = {}
    with sim.fleet(streams=StreamService()) as fleet:
        fleet.wait_heartbeats([1, 2, 3], timeout_s=5)
        start_s = fleet.clock()
        while fleet.clock() < 20.0:
            for rec in fleet.poll(0.05):
                if isinstance(rec.msg, mavlink2.MAVLink_global_position_int_message):
                    positions[rec.sysid] = positions.get(rec.sysid, 0) + 1
    assert isinstance(fleet.links[0], MemoryLink)
    span_s = 20.0 - start_s
    rate_hz = 1.0 / DEFAULT_INTERVALS_S["GLOBAL_POSITION_INT"]
    for sysid in (1, 2, 3):
        # the first second goes to asking for the streams
        assert (span_s - 1.5) * rate_hz <= positions[sysid] <= span_s * rate_hz + 1


# -- gcs run's orchestration, and a flight's files ------------------------------------


class MemoryVehicles:
    """:class:`gcs.embedded_run.Vehicles` from a :class:`MemorySim`."""

    def __init__(self, sim: MemorySim) -> None:
        self.sim = sim
        self.calls: list[str] = []

    def start(self) -> str:
        self.calls.append("start")
        return f"({len(self.sim.nodes)} vehicles in memory)"

    def connect(
        self,
        fp: FlightPlan,
        *,
        tap: Any,
        on_message: Any,
        position_hz: float | None,
    ) -> Fleet:
        self.calls.append("connect")
        return join(
            fp,
            [self.sim.link(signing_key=self.sim.config.signing_key)],
            clock=self.sim.clock,
            timeout_s=10.0,
            tap=tap,
            on_message=on_message,
            position_hz=position_hz,
        )

    def stop(self) -> None:
        self.calls.append("stop")

    def energy_j(self) -> dict[int, float]:
        return {
            n.sysid: self.sim.vehicle(n.sysid).energy().energy_used_j
            for n in self.sim.nodes
        }


def test_run_mission_starts_uploads_flies_and_stops_in_memory(
    small_plan: FlightPlan, tmp_path: Path
) -> None:
    """``gcs run`` after planning, on the simulator's vehicles in memory:
    each phase said and timed, the journal and tlog written, every vehicle
    landed, the vehicles stopped and their energy reported."""
    vehicles = MemoryVehicles(memory_sim(small_plan))
    said: list[str] = []
    phases = Phases(say=said.append)
    options = FlightOptions(settle_s=2.0)
    done = run_mission(
        small_plan, tmp_path, vehicles, options, phases=phases, say=said.append
    )
    assert vehicles.calls == ["start", "connect", "stop"]
    assert [name for name, _, _ in phases.rows] == ["sitl", "upload", "fly"]
    assert said[0].startswith("run: sitl done in ")
    assert said[0].endswith("(6 vehicles in memory)")
    assert (
        f"run: fly done in {phases.rows[-1][1]:.1f} s ({done.flight.samples} samples)"
        in said
    )
    assert all(f.ok for f in done.flight.flights.values())
    assert done.flight.missing == {}
    journal = read_journal(tmp_path / "measurements.jsonl")
    assert len(journal.samples) == done.flight.samples > 0
    scan = TlogScan()
    kinds = {
        m.get_type()
        for _, m in iter_tlog_messages(read_tlog_bytes(tmp_path / "flight.tlog"), scan)
    }
    assert {"MISSION_ITEM_INT", "COMMAND_LONG", "NAMED_VALUE_FLOAT"} <= kinds
    assert set(done.vehicle_energy_j) == set(small_plan.sysids)
    assert all(j > 0 for j in done.vehicle_energy_j.values())
    table = energy_table(small_plan, done.flight, done.vehicle_energy_j)
    assert len(table.splitlines()) == 1 + len(small_plan.sysids)


def test_run_mission_stops_the_vehicles_when_a_phase_fails(
    small_plan: FlightPlan, tmp_path: Path
) -> None:
    """PX4 vehicles for an ArduPilot plan: refused at connect; stopped anyway."""
    vehicles = MemoryVehicles(MemorySim.of(6, autopilot="px4"))
    with pytest.raises(VehicleMismatchError):
        run_mission(small_plan, tmp_path, vehicles, FlightOptions(), phases=Phases())
    assert vehicles.calls == ["start", "connect", "stop"]
    assert not (tmp_path / "measurements.jsonl").read_bytes()


def test_a_journal_that_dies_mid_flight_fails_the_flight_and_every_file_is_closed(
    small_plan: FlightPlan, tmp_path: Path
) -> None:
    """The disk fills while flying: fly() stops with the journal's error
    (exit 1, naming the file), and closing the flight's files still closes
    and fsyncs the tlog, a complete log of the flight up to then."""
    fp = small_plan
    sim = memory_sim(fp)
    files = open_flight(fp, tmp_path, resume=False)

    def fills_up(samples: Any) -> int:
        raise OSError(errno.ENOSPC, "No space left on device")

    files.journal.writer.extend = fills_up  # type: ignore[method-assign]

    def flight() -> None:
        with (
            files,
            join(
                fp, [sim.link()], clock=sim.clock, timeout_s=10.0, tap=files.tlog.write
            ) as fleet,
        ):
            upload_missions(fleet, fp, on_message=files.feed)
            fly(fp, fleet, files.collector, FlightOptions(), feed=files.feed)

    with pytest.raises(JournalWriteError, match="cannot write the journal") as info:
        flight()
    assert isinstance(info.value.__cause__, OSError)
    assert not hasattr(info.value, "__notes__")  # closing raised nothing more
    assert files.tlog._f.closed
    assert files.journal.writer._file is None
    data = read_tlog_bytes(tmp_path / "flight.tlog")
    assert complete_tlog_length(data) == len(data) > 0
    assert files.collector.written > 0  # samples came; the first write failed
    assert not read_journal(tmp_path / "measurements.jsonl").samples


# -- signing errors say it is signing ---------------------------------------------


def test_no_key_against_signed_vehicles_names_signing(small_plan: FlightPlan) -> None:
    fp = small_plan
    sim = memory_sim(fp, signing_key=KEY)
    with (
        join(fp, [sim.link()], clock=sim.clock, timeout_s=10.0) as fleet,
        pytest.raises(SigningError, match="give its key with --signing-key"),
    ):
        upload_missions(fleet, fp, timeouts=Timeouts(ack_s=0.2, retries=2))


@pytest.mark.parametrize(
    ("vehicle_key", "gcs_key", "needle"),
    [
        (bytes(32), KEY, "signed with another key than --signing-key"),
        (None, KEY, "sends unsigned frames"),
    ],
)
def test_a_key_the_vehicles_do_not_sign_with_names_signing(
    small_plan: FlightPlan, vehicle_key: bytes | None, gcs_key: bytes, needle: str
) -> None:
    fp = small_plan
    sim = memory_sim(fp, signing_key=vehicle_key)
    link = sim.link(signing_key=gcs_key)
    with pytest.raises(SigningError, match=needle) as info:
        join(fp, [link], clock=sim.clock, timeout_s=5.0)
    assert "no heartbeat accepted from sysid" in str(info.value)

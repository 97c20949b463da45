"""gcs.abort: one vehicle's abort (pure), and ``gcs rtl``'s driver bringing a
simulated fleet home in memory; the measured closest approach of a memory
flight against the simulator's truth."""

from __future__ import annotations

import math
import sys
from dataclasses import replace
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from gcs.abort import (
    AbortFailedError,
    AbortState,
    VehicleAbort,
    abort_fleet,
    report_abort,
)
from gcs.collect import Collector
from gcs.fleet_flight import FlightOptions, fly, report
from gcs.flight import FlightPlan
from gcs.link import Fleet, Received
from gcs.mavlink import Message
from gcs.mavlink import heartbeat as heartbeat_of_a_gcs
from gcs.session import check_vehicles, upload_missions
from gcs.streams import StreamService
from planner.geo import LocalFrame
from planner.types import GeoPoint
from sitl.vehicle import FlightParams
from tests.gcs.test_memory_link import _plan, memory_sim
from tests.memory_sim import MemorySim

AP = int(mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA)
PX4 = int(mavlink2.MAV_AUTOPILOT_PX4)


def _from(msg: Message, sysid: int = 1) -> Message:
    """``msg`` as if decoded from vehicle ``sysid``'s autopilot."""
    msg._header = mavlink2.MAVLink_header(msg.id, srcSystem=sysid, srcComponent=1)
    return msg


def heartbeat(custom_mode: int, *, autopilot: int = AP, armed: bool = True) -> Message:
    base = int(mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED)
    if armed:
        base |= int(mavlink2.MAV_MODE_FLAG_SAFETY_ARMED)
    return _from(
        mavlink2.MAVLink_heartbeat_message(
            type=mavlink2.MAV_TYPE_QUADROTOR,
            autopilot=autopilot,
            base_mode=base,
            custom_mode=custom_mode,
            system_status=mavlink2.MAV_STATE_ACTIVE,
            mavlink_version=3,
        )
    )


def ack(command: int, result: int) -> Message:
    return _from(
        mavlink2.MAVLink_command_ack_message(
            command=command, result=result, target_system=255, target_component=190
        )
    )


def params(msg: Message) -> tuple[int, float, float, float]:
    assert isinstance(msg, mavlink2.MAVLink_command_long_message)
    return int(msg.command), msg.param1, msg.param2, msg.param3


ACCEPTED = int(mavlink2.MAV_RESULT_ACCEPTED)
DENIED = int(mavlink2.MAV_RESULT_DENIED)
SET_MODE = int(mavlink2.MAV_CMD_DO_SET_MODE)
CUSTOM = float(mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED)


def test_ardupilot_rtl_is_set_then_confirmed_by_the_heartbeat() -> None:
    a = VehicleAbort(sysid=1)
    a.start(0.0)
    [cmd] = a.handle(heartbeat(3), 0.1)  # flying AUTO
    assert params(cmd) == (SET_MODE, CUSTOM, 6.0, 0.0)
    assert a.handle(ack(SET_MODE, ACCEPTED), 0.2) == []
    assert a.state is AbortState.COMMANDING  # the ACK is not the mode
    a.handle(heartbeat(6), 1.1)
    assert a.confirmed
    assert a.events == [
        "sysid 1: in RTL (in the air), confirmed by its HEARTBEAT after 1 command(s)"
    ]


def test_px4_land_numbering() -> None:
    a = VehicleAbort(sysid=1, land=True)
    [cmd] = a.handle(heartbeat(4 << 16 | 4 << 24, autopilot=PX4), 0.0)
    assert params(cmd) == (SET_MODE, CUSTOM, 4.0, 6.0)
    a.handle(heartbeat(4 << 16 | 5 << 24, autopilot=PX4), 1.0)  # RTL is not LAND
    assert not a.done
    a.handle(heartbeat(4 << 16 | 6 << 24, autopilot=PX4), 2.0)
    assert a.confirmed


def test_a_lost_command_is_sent_again_and_a_refused_one_replaced() -> None:
    a = VehicleAbort(sysid=1)
    a.handle(heartbeat(3), 0.0)
    assert a.poll(1.0) == []
    [again] = a.poll(1.6)  # no ACK within 1.5 s
    assert params(again)[0] == SET_MODE
    assert again.confirmation == 1
    [rtl] = a.handle(ack(SET_MODE, DENIED), 1.7)
    assert params(rtl)[0] == mavlink2.MAV_CMD_NAV_RETURN_TO_LAUNCH
    a.handle(ack(int(mavlink2.MAV_CMD_NAV_RETURN_TO_LAUNCH), ACCEPTED), 1.8)
    a.handle(heartbeat(6), 2.0)
    assert a.confirmed
    assert a.tries == 3


def test_refused_both_ways_fails_naming_the_results_and_the_vehicle_text() -> None:
    a = VehicleAbort(sysid=4)
    a.handle(_from(heartbeat(3), 4), 0.0)
    text = mavlink2.MAVLink_statustext_message(
        severity=mavlink2.MAV_SEVERITY_WARNING, text=b"Mode change failed"
    )
    a.handle(_from(text, 4), 0.1)
    a.handle(_from(ack(SET_MODE, DENIED), 4), 0.2)
    a.handle(_from(ack(int(mavlink2.MAV_CMD_NAV_RETURN_TO_LAUNCH), DENIED), 4), 0.3)
    assert a.state is AbortState.FAILED
    assert a.cause == (
        "refused: DO_SET_MODE MAV_RESULT_DENIED, NAV_RETURN_TO_LAUNCH "
        "MAV_RESULT_DENIED (Mode change failed)"
    )


def test_accepted_but_never_in_the_mode_fails_after_the_retries() -> None:
    a = VehicleAbort(sysid=1, retries=2)
    sent = a.handle(heartbeat(3), 0.0)
    t = 0.0
    while not a.done and t < 60:
        t += 0.5
        for msg in sent:
            a.handle(ack(params(msg)[0], ACCEPTED), t)
        a.handle(heartbeat(3), t)
        sent = a.poll(t)
    assert a.state is AbortState.FAILED
    assert a.cause == (
        "accepted, but its HEARTBEAT still shows custom mode 3 after 3 commands"
    )


def test_no_heartbeat_fails_after_its_timeout_and_other_senders_are_ignored() -> None:
    a = VehicleAbort(sysid=2, heartbeat_timeout_s=5.0)
    a.start(0.0)
    assert a.handle(heartbeat(3), 1.0) == []  # sysid 1's
    gcs = _from(heartbeat_of_a_gcs(), 2)
    assert a.handle(gcs, 2.0) == []  # a ground station with sysid 2
    assert a.poll(4.9) == []
    a.poll(5.0)
    assert a.cause == "no heartbeat in 5 s; is it on and --vehicles right?"


# -- in memory: a fleet in the air brought home --------------------------------------


@pytest.fixture(scope="module")
def plan6(tmp_path_factory: pytest.TempPathFactory) -> FlightPlan:
    return _plan(tmp_path_factory.mktemp("plan") / "out")


CRUISE = FlightParams(climb_speed_m_s=20.0, descent_speed_m_s=20.0)
"""10 m/s (climbs as the plan: 20 m/s): at the simulator's 100 x, about 7 s of the clock for a tour."""


def say(text: str) -> None:
    print(text, file=sys.stderr)


def fly_for(fp: FlightPlan, sim: MemorySim, fleet: Fleet, seconds: float) -> None:
    """Upload, then fly for ``seconds`` of the clock and stop watching (the
    vehicles fly on)."""
    fleet.wait_heartbeats(fp.sysids, timeout_s=10)
    check_vehicles(fleet, fp, ())
    upload_missions(fleet, fp)
    collector = Collector(waypoints=fp.waypoints, sink=lambda s: None)

    def feed(rec: Received) -> None:
        collector.on_message(rec.sysid, rec.msg, rec.time_s, rec.time_s)

    options = FlightOptions(settle_s=0.0, max_flight_s=seconds)
    fly(fp, fleet, collector, options, feed=feed, say=say)


def horizontal_from_home(sim: MemorySim, sysid: int) -> float:
    e, n, _ = sim.vehicle(sysid).state.pos_enu
    return math.hypot(e, n)


def run_until_landed(
    sim: MemorySim, fleet: Fleet, sysids: list[int], max_s: float
) -> None:
    end = fleet.clock() + max_s
    while fleet.clock() < end and not all(sim.vehicle(s).state.landed for s in sysids):
        fleet.poll(0.1)


def test_rtl_brings_every_vehicle_home(
    plan6: FlightPlan, capsys: pytest.CaptureFixture[str]
) -> None:
    sim = memory_sim(plan6, flight=CRUISE)
    streams = StreamService(only=frozenset(plan6.sysids))
    with sim.fleet(streams=streams) as fleet:
        fly_for(plan6, sim, fleet, 3.0)
        away = {s: horizontal_from_home(sim, s) for s in plan6.sysids}
        assert all(sim.vehicle(s).state.armed for s in plan6.sysids)
        assert min(away.values()) > 50, away  # out on their tours
        result = abort_fleet(fleet, plan6.sysids, say=say)
        assert report_abort(result, say=say) == 0
        assert all(a.confirmed for a in result.aborts.values())
        run_until_landed(sim, fleet, list(plan6.sysids), 120)
    err = capsys.readouterr().err
    for s in plan6.sysids:
        v = sim.vehicle(s)
        assert v.state.landed, s
        assert not v.state.armed, s
        assert horizontal_from_home(sim, s) < 1.0, s
        assert f"rtl: sysid {s}: in RTL (in the air), confirmed" in err
    assert "rtl: 6 of 6 vehicle(s) confirmed RTL" in err


def test_land_lands_in_place_and_a_silent_vehicle_is_named(
    plan6: FlightPlan, capsys: pytest.CaptureFixture[str]
) -> None:
    sim = memory_sim(plan6, flight=CRUISE)
    streams = StreamService(only=frozenset(plan6.sysids))
    with sim.fleet(streams=streams) as fleet:
        fly_for(plan6, sim, fleet, 3.0)
        sim.kill(3)
        where = {s: sim.vehicle(s).state.pos_enu for s in plan6.sysids}
        result = abort_fleet(fleet, plan6.sysids, land=True, say=say)
        with pytest.raises(AbortFailedError) as failed:
            report_abort(result, say=say)
        others = [s for s in plan6.sysids if s != 3]
        run_until_landed(sim, fleet, others, 120)
    assert failed.value.exit_code == 1
    assert list(failed.value.failures) == [3]
    assert str(failed.value).startswith(
        "LAND not confirmed by 1 vehicle(s): sysid 3: no COMMAND_ACK and no "
        "HEARTBEAT in the mode after 6 commands"
    )
    for s in others:
        v = sim.vehicle(s)
        assert v.state.landed, s
        e, n, _ = v.state.pos_enu
        assert math.dist((e, n), where[s][:2]) < 50, s  # down where it was
        assert horizontal_from_home(sim, s) > 50, s
    assert "rtl: 5 of 6 vehicle(s) confirmed LAND" in capsys.readouterr().err


def test_measured_closest_approach_matches_the_simulators_truth(
    plan6: FlightPlan, capsys: pytest.CaptureFixture[str]
) -> None:
    """The whole flight in memory, each vehicle launched from its own point
    (20 m apart): the gcs's closest approach (from the reports it received)
    within half a metre of the simulator's (from its flight model); warnings
    said, the summary line given."""
    base = memory_sim(plan6)
    frame = LocalFrame(plan6.home)
    vehicles = []
    for v in base.config.vehicles:
        lat, lon, _ = frame.to_geodetic([20.0 * v.sysid, 0.0, 0.0])
        home = GeoPoint(lat_deg=float(lat), lon_deg=float(lon), alt_m=plan6.home.alt_m)
        vehicles.append(replace(v, home=home))
    sim = MemorySim(replace(base.config, vehicles=tuple(vehicles)))
    streams = StreamService(only=frozenset(plan6.sysids))
    with sim.fleet(streams=streams) as fleet:
        fleet.wait_heartbeats(plan6.sysids, timeout_s=10)
        upload_missions(fleet, plan6)
        collector = Collector(waypoints=plan6.waypoints, sink=lambda s: None)
        result = fly(
            plan6,
            fleet,
            collector,
            # Not where the plan launches them: the home check let through.
            FlightOptions(settle_s=0.5, min_separation_m=10.0, home_tolerance_m=1e4),
            feed=lambda r: collector.on_message(r.sysid, r.msg, r.time_s, r.time_s),
            say=say,
        )
    truth = sim.separation.closest
    assert truth is not None
    assert result.closest is not None
    # At 100 x a report every 0.2 s of flight: the lines between reports are
    # the flight model's own between ticks, so they agree to centimetres.
    assert result.closest.sysids == truth.sysids
    assert result.closest.distance_m == pytest.approx(truth.distance_m, abs=0.5)
    assert truth.distance_m > 1.0  # launched apart: not trivially 0 = 0
    gcs_mid = result.closest.midpoint_enu
    sim_mid = frame.to_enu([truth.lat_deg, truth.lon_deg, truth.alt_m])
    assert math.dist(gcs_mid, sim_mid) < 20
    report(result, say=say)
    err = capsys.readouterr().err
    assert "fly: closest measured approach: sysid " in err
    if result.closest.distance_m < 15.0:
        assert "fly: warning: sysid " in err
    if result.closest.distance_m < 10.0:
        assert "BELOW the minimum separation of 10 m" in err


def test_min_separation_comes_from_the_options_then_the_plan(plan6: FlightPlan) -> None:
    from gcs.fleet_flight import min_separation_of

    assert min_separation_of(plan6, FlightOptions(min_separation_m=25.0)) == 25.0
    planned = getattr(plan6.record, "min_separation_m", None)
    assert min_separation_of(plan6, FlightOptions()) == (planned or 10.0)


def test_rtl_cli_names_a_sysid_not_in_the_plan(
    plan6: FlightPlan, capsys: pytest.CaptureFixture[str]
) -> None:
    from gcs.cli import main

    out = Path(plan6.path).parent
    assert main(["rtl", str(out), "--sysids", "1,9"]) == 2
    assert "--sysids: sysid 9 is not in the plan" in capsys.readouterr().err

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
    SETTLE_S,
    AbortFailedError,
    AbortResult,
    AbortState,
    HeldReturn,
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
from sitl.proximity import TruthSeparation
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
    return _plan(tmp_path_factory.mktemp("plan") / "out", "--speed", "10")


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
    """Until every vehicle of ``sysids`` is on the ground and disarmed (PX4
    disarms COM_DISARM_LAND after its touchdown)."""

    def down(s: int) -> bool:
        state = sim.vehicle(s).state
        return state.landed and not state.armed

    end = fleet.clock() + max_s
    while fleet.clock() < end and not all(down(s) for s in sysids):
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
    base = memory_sim(plan6, flight=CRUISE)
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


# -- a separated plan: held, then sent home one by one ---------------------------


@pytest.fixture(scope="module")
def plan6_px4(tmp_path_factory: pytest.TempPathFactory) -> FlightPlan:
    return _plan(
        tmp_path_factory.mktemp("plan") / "out", "--speed", "10", "--firmware", "px4"
    )


def _closest_during_abort(
    fp: FlightPlan, *, held: bool
) -> tuple[float, AbortResult, MemorySim]:
    """Fly 3 s, abort (held or all at once), run until every vehicle is down:
    the simulator's own closest approach over the abort, in metres."""
    sim = memory_sim(fp, flight=CRUISE)
    streams = StreamService(only=frozenset(fp.sysids))
    with sim.fleet(streams=streams) as fleet:
        fly_for(fp, sim, fleet, 3.0)
        sim.separation = TruthSeparation({v.sysid: v.home for v in sim.config.vehicles})
        result = abort_fleet(fleet, fp.sysids, plan=fp if held else None, say=say)
        run_until_landed(sim, fleet, list(fp.sysids), 600)
    closest = sim.separation.closest
    assert closest is not None
    return closest.distance_m, result, sim


@pytest.mark.parametrize("firmware", ["ardupilot", "px4"])
def test_a_held_return_keeps_the_minimum_that_all_at_once_breaks(
    firmware: str,
    plan6: FlightPlan,
    plan6_px4: FlightPlan,
    capsys: pytest.CaptureFixture[str],
) -> None:
    """Six vehicles out on their tours: sent home at once, two come within
    a few metres over the launch grid (the simulator's truth); held (BRAKE /
    AUTO.LOITER, confirmed by the HEARTBEAT) and sent at their times, every
    pair keeps the plan's 10 m, and all land on their launch points."""
    fp = plan6 if firmware == "ardupilot" else plan6_px4
    at_once, _, _ = _closest_during_abort(fp, held=False)
    assert at_once < 10.0
    capsys.readouterr()
    apart, result, sim = _closest_during_abort(fp, held=True)
    assert report_abort(result, say=say) == 0
    assert apart >= 10.0 - 0.5  # the stagger's margin is 0.5 m; the schedule's too
    err = capsys.readouterr().err
    assert "rtl: holding 6 vehicle(s) where they are" in err
    assert "rtl: schedule of the RTLs, kept apart: sysid " in err
    assert "outside the schedule" not in err
    for s in fp.sysids:
        assert f"rtl: sysid {s}: in HOLD (in the air), confirmed" in err
        assert f"rtl: sysid {s}: in RTL (in the air), confirmed" in err
        v = sim.vehicle(s)
        assert v.state.landed, s
        assert not v.state.armed, s
        assert horizontal_from_home(sim, s) < 1.0, s
    assert "rtl: 6 of 6 vehicle(s) confirmed RTL" in err


GPI = mavlink2.MAVLink_global_position_int_message


def _position(sysid: int, boot_ms: int, enu: tuple[float, float, float]) -> Message:
    fp_home = GeoPoint(lat_deg=47.397742, lon_deg=8.545594, alt_m=488.0)
    lat, lon, _ = LocalFrame(fp_home).to_geodetic([enu[0], enu[1], 0.0])
    return _from(
        GPI(
            time_boot_ms=boot_ms,
            lat=round(float(lat) * 1e7),
            lon=round(float(lon) * 1e7),
            alt=0,
            relative_alt=round(enu[2] * 1000),
            vx=0,
            vy=0,
            vz=0,
            hdg=0,
        ),
        sysid,
    )


def test_a_refused_hold_is_sent_at_once_and_a_silent_vehicle_fails(
    plan6: FlightPlan,
) -> None:
    """Pure: sysid 2 refuses BRAKE, so it is sent to RTL at once, outside the
    schedule; sysids 3-6 are never heard and fail; sysid 1 holds, stops, and
    is sent at its time on its own clock."""
    assert plan6.home == GeoPoint(lat_deg=47.397742, lon_deg=8.545594, alt_m=488.0)
    held = HeldReturn(fp=plan6, sysids=plan6.sysids, heartbeat_timeout_s=5.0)
    held.start(0.0)
    sent = held.handle(1, heartbeat(3), 0.1)
    assert [(s, params(m)) for s, m in sent] == [(1, (SET_MODE, CUSTOM, 17.0, 0.0))]
    sent = held.handle(2, _from(heartbeat(3), 2), 0.1)
    assert [params(m)[2] for _, m in sent] == [17.0]
    sent = held.handle(2, _from(ack(SET_MODE, DENIED), 2), 0.2)
    assert [(s, params(m)) for s, m in sent] == [(2, (SET_MODE, CUSTOM, 6.0, 0.0))]
    assert "sysid 2: not held (refused: DO_SET_MODE MAV_RESULT_DENIED)" in (
        " ".join(held.events)
    )
    held.handle(1, ack(SET_MODE, ACCEPTED), 0.2)
    held.handle(1, heartbeat(17), 0.5)
    assert held.holds[1].confirmed
    for k in range(20):  # 5 Hz, 4 s: still, 300 m out on the first layer
        at = 0.6 + 0.2 * k
        held.handle(1, _position(1, 1000 + 200 * k, (300.0, 0.0, 100.0)), at)
        held.poll(at)
    assert held.returns is None  # sysids 3-6 still within their heartbeat timeout
    sent = held.poll(5.0)
    assert held.returns is not None
    assert sorted(held.finals) == [1, 2, 3, 4, 5, 6]
    for s in (3, 4, 5, 6):
        why = "no heartbeat in 5 s; is it on and --vehicles right?"
        assert held.finals[s].cause == why
    assert held.returns.delays_s == {1: 0.0}  # alone in the air: at once
    # sysid 1 at its time; sysid 2's RTL again, unanswered for 1.5 s
    assert sorted((s, params(m)) for s, m in sent) == [
        (1, (SET_MODE, CUSTOM, 6.0, 0.0)),
        (2, (SET_MODE, CUSTOM, 6.0, 0.0)),
    ]
    assert not held.done
    held.handle(1, heartbeat(6), 5.5)
    held.handle(2, _from(heartbeat(6), 2), 5.5)
    assert held.done
    assert sorted(held.result().failures) == [3, 4, 5, 6]


def _home_position(sysid: int, enu: tuple[float, float, float]) -> Message:
    home = GeoPoint(lat_deg=47.397742, lon_deg=8.545594, alt_m=488.0)
    lat, lon, _ = LocalFrame(home).to_geodetic([enu[0], enu[1], 0.0])
    return _from(
        mavlink2.MAVLink_home_position_message(
            latitude=round(float(lat) * 1e7),
            longitude=round(float(lon) * 1e7),
            altitude=round((home.alt_m + enu[2]) * 1000),
            x=0,
            y=0,
            z=0,
            q=[1, 0, 0, 0],
            approach_x=0,
            approach_y=0,
            approach_z=0,
        ),
        sysid,
    )


def _held_and_still(
    fp: FlightPlan,
    positions: dict[int, Message | tuple[float, float, float]],
    first: tuple[Message, ...] = (),
    *,
    timed: bool = True,
) -> HeldReturn:
    """Every vehicle of ``fp`` held (BRAKE confirmed) and reporting
    ``positions`` (ENU, or a message as it came) for 2 s, after ``first``:
    the schedule made (unless not ``timed``)."""
    held = HeldReturn(fp=fp, sysids=tuple(positions), heartbeat_timeout_s=5.0)
    held.start(0.0)
    for msg in first:
        held.handle(int(msg.get_srcSystem()), msg, 0.0)
    for s in positions:
        held.handle(s, _from(heartbeat(3), s), 0.1)
        held.handle(s, _from(ack(SET_MODE, ACCEPTED), s), 0.2)
        held.handle(s, _from(heartbeat(17), s), 0.3)
    for k in range(10):
        at = 0.4 + 0.2 * k
        for s, p in positions.items():
            msg = p if not isinstance(p, tuple) else _position(s, 1000 + 200 * k, p)
            held.handle(s, msg, at)
        held.poll(at)
    assert (held.returns is not None) == timed
    return held


def test_each_vehicle_returns_to_the_home_it_reports(plan6: FlightPlan) -> None:
    """A vehicle's RTL goes to its own home (HOME_POSITION), which need not be
    its planned launch point, and its height is above that home; one whose
    home is not heard returns to its planned launch point."""
    held = _held_and_still(
        plan6,
        {1: (300.0, 0.0, 100.0), 2: (-300.0, 0.0, 110.0)},
        first=(_home_position(1, (50.0, -20.0, 3.0)),),
    )
    assert held.returns is not None
    way = held.returns.trajectories[1]
    assert way.points_enu[-1].tolist() == pytest.approx([50.0, -20.0, 5.0], abs=0.01)
    assert way.points_enu[0][2] == pytest.approx(103.0, abs=0.01)
    safety = plan6.record.safety
    assert safety is not None
    assert safety.launch_enu[1][:2] != pytest.approx((50.0, -20.0), abs=1.0)
    end = held.returns.trajectories[2].points_enu[-1]
    assert end[:2].tolist() == pytest.approx(list(safety.launch_enu[2][:2]), abs=0.01)


def test_a_position_off_the_map_is_sent_at_once_and_named(plan6: FlightPlan) -> None:
    """Hostile traffic: a latitude of 214 degrees cannot be scheduled, and
    does not stop the others' schedule."""
    bad = _from(
        GPI(
            time_boot_ms=1000,
            lat=2**31 - 1,
            lon=0,
            alt=0,
            relative_alt=100_000,
            vx=0,
            vy=0,
            vz=0,
            hdg=0,
        ),
        2,
    )
    held = _held_and_still(plan6, {1: (300.0, 0.0, 100.0), 2: bad})
    assert held.returns is not None
    assert list(held.returns.delays_s) == [1]
    assert any("sysid 2: position 214.7483647" in e for e in held.events)
    assert "outside the schedule" in " ".join(held.events)


def test_a_vehicle_without_a_position_estimate_is_sent_at_once(
    plan6: FlightPlan,
) -> None:
    """ArduPilot's zeros (no estimate) are no position to time a return from:
    after the settle wait the vehicle is sent at once, outside the schedule."""
    zeros = _from(GPI(1000, 0, 0, 0, 0, 0, 0, 0, 0), 2)
    held = _held_and_still(plan6, {1: (300.0, 0.0, 100.0), 2: zeros}, timed=False)
    sent = held.poll(0.3 + SETTLE_S)
    assert held.returns is not None
    assert list(held.returns.delays_s) == [1]
    assert (
        "sysid 2: no position estimate reported: sent now, outside the schedule"
        in held.events
    )
    assert sorted(s for s, _ in sent) == [1, 2]  # both sent RTL now


def test_pairs_the_schedule_cannot_keep_apart_are_named(plan6: FlightPlan) -> None:
    """sysids 1 and 2 each have their way home through the other (their
    homes moved across each other): no order keeps them apart. sysids 3 and
    4 were stopped 8 m apart: not the schedule's doing, and said so."""
    held = _held_and_still(
        plan6,
        {
            1: (0.0, 0.0, 100.0),
            2: (200.0, 0.0, 100.0),
            3: (0.0, 800.0, 100.0),
            4: (0.0, 808.0, 100.0),
        },
        first=(_home_position(1, (300.0, 0.0, 0.0)), _home_position(2, (-100.0, 0, 0))),
    )
    assert held.returns is not None
    pairs = {(c.sysid_a, c.sysid_b) for c in held.returns.conflicts}
    assert pairs == {(1, 2), (3, 4)}
    said = "\n".join(held.events)
    assert "schedule of the RTLs, kept apart where it can be: sysid " in said
    assert "warning: sysid 3 and 4 hold only 8.0 m apart (10 m minimum)" in said
    assert "warning: sysid 1 and 2 come within " in said
    assert "into the return: no order of returns keeps them apart" in said


def test_a_vehicle_leaving_its_hold_by_itself_is_warned_about_once(
    plan6: FlightPlan,
) -> None:
    """Two vehicles as far out on one layer: their landings are timed one
    after the other. The one waiting switches to RTL by itself (a battery
    failsafe): said once, and not commanded (a pilot's switch is the
    pilot's)."""
    held = _held_and_still(plan6, {1: (300.0, 0.0, 100.0), 2: (0.0, 300.0, 100.0)})
    assert held.returns is not None
    waiting = [s for s, d in held.returns.delays_s.items() if d > 0]
    assert len(waiting) == 1
    s = waiting[0]
    sent = held.handle(s, _from(heartbeat(6), s), 2.5)
    sent += held.handle(s, _from(heartbeat(6), s), 3.5)
    assert sent == []
    warnings = [e for e in held.events if "left its hold" in e]
    assert warnings == [
        f"warning: sysid {s} left its hold before its time (custom mode 6): the "
        "others' returns were timed with it holding"
    ]


def _battery(sysid: int, pct: int) -> Message:
    return _from(
        mavlink2.MAVLink_battery_status_message(
            id=0,
            battery_function=0,
            type=0,
            temperature=0,
            voltages=[0] * 10,
            current_battery=-1,
            current_consumed=-1,
            energy_consumed=-1,
            battery_remaining=pct,
        ),
        sysid,
    )


def test_a_vehicle_whose_battery_may_not_last_its_wait_is_warned_about(
    plan6: FlightPlan,
) -> None:
    """Its hold and way home priced as the plan prices flight (e_mo per
    metre, the hover power per second held): 1 % of a 300 kJ battery does
    not cover 300 m home and the landing; 90 % does."""
    held = _held_and_still(
        plan6,
        {1: (300.0, 0.0, 100.0), 2: (0.0, 300.0, 100.0)},
        first=(_battery(1, 1), _battery(2, 90)),
    )
    said = [e for e in held.events if "battery failsafe" in e]
    assert len(said) == 1
    assert said[0].startswith("warning: sysid 1: holding ")
    assert "and 1 % of the 300 kJ battery is 3.0 kJ" in said[0]


def test_ctrl_c_while_vehicles_hold_names_them_and_what_to_run(
    plan6: FlightPlan, capsys: pytest.CaptureFixture[str]
) -> None:
    """Ctrl-C once the returns are timed (here: as the schedule is said):
    the interrupt goes on, and the vehicles not yet sent are named with the
    commands that bring them home."""
    sim = memory_sim(plan6, flight=CRUISE)
    streams = StreamService(only=frozenset(plan6.sysids))
    timed: list[str] = []

    def listen(text: str) -> None:
        say(text)
        if "schedule of the RTLs" in text and not timed:
            timed.append(text)
            raise KeyboardInterrupt

    with sim.fleet(streams=streams) as fleet:
        fly_for(plan6, sim, fleet, 3.0)
        with pytest.raises(KeyboardInterrupt):
            abort_fleet(fleet, plan6.sysids, plan=plan6, say=listen)
    assert timed
    waiting = [s for s in plan6.sysids if f"sysid {s} in " in timed[0]]
    assert waiting  # some vehicle waits its turn
    err = capsys.readouterr().err
    line = next(x for x in err.splitlines() if x.startswith("rtl: interrupted: "))
    assert line.startswith("rtl: interrupted: sysid " + ", ".join(map(str, waiting)))
    assert "'gcs rtl' again times their returns from where they are now" in line
    assert "'gcs rtl --now' sends them at once" in line

"""One vehicle's MAVLink behaviour without sockets (injected wall and sim time)."""

from __future__ import annotations

import itertools
import math
from dataclasses import replace
from typing import Any

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from planner.geo import LocalFrame
from planner.types import Beacon, GeoPoint, MissionItem, PathLossModel, World
from sitl.autopilot import DEFAULT_HOME, SimVehicle, VehicleConfig
from sitl.modes import Mode
from sitl.radio import path_loss_dbm

NAN = math.nan


def msg_from(msg: Any, sysid: int = 255, compid: int = 190) -> Any:
    """Give a constructed message a header, as if decoded from the wire."""
    mav = mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    return mav.decode(bytearray(msg.pack(mav)))


def cmd(command: int, *p: float, target: int = 1) -> Any:
    q = [*p, *([NAN] * (7 - len(p)))]
    return msg_from(
        mavlink2.MAVLink_command_long_message(
            target_system=target,
            target_component=1,
            command=command,
            confirmation=0,
            param1=q[0],
            param2=q[1],
            param3=q[2],
            param4=q[3],
            param5=q[4],
            param6=q[5],
            param7=q[6],
        )
    )


def texts(out: list[Any]) -> list[str]:
    return [str(m.text) for m in out if m.get_type() == "STATUSTEXT"]


def ack_of(out: list[Any], command: int) -> int:
    (ack,) = [m for m in out if m.get_type() == "COMMAND_ACK" and m.command == command]
    return int(ack.result)


def upload(v: SimVehicle, items: list[MissionItem]) -> None:
    out = v.handle(
        msg_from(
            mavlink2.MAVLink_mission_count_message(
                target_system=1, target_component=1, count=len(items), mission_type=0
            )
        ),
        now_s=0.0,
    )
    for it in items:
        assert out[0].get_type() == "MISSION_REQUEST_INT"
        out = v.handle(
            msg_from(
                mavlink2.MAVLink_mission_item_int_message(
                    target_system=1,
                    target_component=1,
                    seq=it.seq,
                    frame=it.frame,
                    command=it.command,
                    current=0,
                    autocontinue=1,
                    param1=it.param1,
                    param2=0,
                    param3=0,
                    param4=0,
                    x=it.x_e7,
                    y=it.y_e7,
                    z=it.z_m,
                    mission_type=0,
                )
            ),
            now_s=0.0,
        )
    assert out[0].get_type() == "MISSION_ACK"
    assert out[0].type == 0


FRAME = LocalFrame(DEFAULT_HOME)


def item_at(
    seq: int, e: float, n: float, *, hold: float = 0.0, cmd_id: int = 16
) -> MissionItem:
    lat, lon, _ = FRAME.to_geodetic([e, n, 0.0])
    return MissionItem(
        seq=seq,
        frame=3,
        command=cmd_id,
        param1=hold,
        x_e7=round(lat * 1e7),
        y_e7=round(lon * 1e7),
        z_m=50.0,
    )


def mission(hold_en_m: tuple[float, float] = (0.0, 120.0)) -> list[MissionItem]:
    """Home, take off to 50 m, hover 2 s at ``hold_en_m`` (east, north), RTL."""
    return [
        MissionItem(seq=0, frame=0, command=16),
        MissionItem(seq=1, frame=3, command=22, z_m=50.0),
        item_at(2, *hold_en_m, hold=2.0),
        MissionItem(seq=3, frame=3, command=20),
    ]


def run(v: SimVehicle, sim_s: float, *, dt: float = 0.5, now: float = 0.0) -> list[Any]:
    out: list[Any] = []
    t = 0.0
    while t < sim_s:
        now += 0.025
        out.extend(v.tick(now_s=now, dt_sim_s=dt))
        t += dt
    return out


def test_ignores_messages_for_other_vehicles() -> None:
    v = SimVehicle(VehicleConfig(boot_s=0.0, sysid=1))
    assert v.handle(cmd(400, 1.0, target=2), now_s=0) == []
    count = mavlink2.MAVLink_mission_count_message(
        target_system=2, target_component=1, count=3, mission_type=0
    )
    assert v.handle(msg_from(count), now_s=0) == []
    assert ack_of(v.handle(cmd(512, 148.0, target=0), now_s=0), 512) == 0


@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
def test_arming_needs_no_mission_but_auto_does(autopilot: str) -> None:
    """Neither autopilot checks for a mission before arming; AUTO needs one
    (ArduCopter only while armed: disarmed, as the real SITL, it accepts
    MISSION_START with no mission, switches to AUTO and stays put)."""
    v = SimVehicle(VehicleConfig(boot_s=0.0, sysid=1, autopilot=autopilot))  # type: ignore[arg-type]
    assert ack_of(v.handle(cmd(400, 1.0), now_s=0), 400) == 0
    out = v.handle(cmd(300, 0.0, 0.0), now_s=0)
    if autopilot == "ardupilot":
        assert ack_of(out, 300) == mavlink2.MAV_RESULT_FAILED
        assert texts(out) == ["Mode change to AUTO failed: init failed"]
    else:  # PX4's commander
        assert ack_of(out, 300) == mavlink2.MAV_RESULT_DENIED
        assert texts(out) == ["Mission start denied! No valid mission"]
    assert ack_of(v.handle(cmd(400, 0.0), now_s=0), 400) == 0
    out = v.handle(cmd(300, 0.0, 0.0), now_s=0)
    if autopilot == "ardupilot":
        assert ack_of(out, 300) == 0
        assert texts(out) == []
        assert v.state.mode is Mode.AUTO
        assert not v.state.armed
        out = v.handle(cmd(400, 1.0), now_s=0)  # no arming in AUTO without one
        assert ack_of(out, 400) == mavlink2.MAV_RESULT_FAILED
        assert texts(out) == ["Arm: Mode requires mission"]
        assert ack_of(v.handle(cmd(176, 1.0, 4.0), now_s=0), 176) == 0  # GUIDED
    else:
        assert ack_of(out, 300) == mavlink2.MAV_RESULT_DENIED
        assert texts(out) == ["Mission start denied! No valid mission"]
    items = mission() if autopilot == "ardupilot" else mission()[1:]
    if autopilot == "px4":
        items = [MissionItem(**{**_fields(it), "seq": i}) for i, it in enumerate(items)]
    upload(v, items)
    assert ack_of(v.handle(cmd(400, 1.0), now_s=0), 400) == 0
    assert v.state.armed


def _fields(it: MissionItem) -> dict[str, Any]:
    return {k: getattr(it, k) for k in it.__dataclass_fields__}


def test_arm_refused_without_fix_and_with_empty_battery() -> None:
    v = SimVehicle(VehicleConfig(boot_s=0.0, sysid=1, gps_fix_delay_s=5.0), now_s=0.0)
    upload(v, mission())
    out = v.handle(cmd(400, 1.0), now_s=1.0)
    assert ack_of(out, 400) == mavlink2.MAV_RESULT_FAILED
    gps = v._build(mavlink2.MAVLINK_MSG_ID_GPS_RAW_INT, 1.0)
    assert gps.fix_type == 1
    assert ack_of(v.handle(cmd(400, 1.0, 21196.0), now_s=1.0), 400) == 0  # forced
    v2 = SimVehicle(VehicleConfig(boot_s=0.0, sysid=1))
    upload(v2, mission())
    from dataclasses import replace

    v2.state = replace(v2.state, consumed_j=1e9)
    assert ack_of(v2.handle(cmd(400, 1.0), now_s=0), 400) == mavlink2.MAV_RESULT_FAILED


def test_nan_params_and_unknown_command() -> None:
    v = SimVehicle(VehicleConfig(boot_s=0.0, sysid=1))
    assert (
        ack_of(v.handle(cmd(176, NAN, NAN, NAN), now_s=0), 176)
        == mavlink2.MAV_RESULT_FAILED
    )
    assert (
        ack_of(v.handle(cmd(31337), now_s=0), 31337) == mavlink2.MAV_RESULT_UNSUPPORTED
    )
    # disarmed, ArduCopter accepts MISSION_START even with no mission (as the real SITL)
    assert ack_of(v.handle(cmd(300), now_s=0), 300) == mavlink2.MAV_RESULT_ACCEPTED


def test_request_message_and_intervals() -> None:
    v = SimVehicle(VehicleConfig(boot_s=0.0, sysid=1))
    out = v.handle(cmd(512, 148.0), now_s=0)
    (ver,) = [m for m in out if m.get_type() == "AUTOPILOT_VERSION"]
    assert ver.capabilities & mavlink2.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    assert ver.capabilities & mavlink2.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    out = v.handle(cmd(512, 242.0), now_s=0)
    assert any(m.get_type() == "HOME_POSITION" for m in out)
    assert ack_of(v.handle(cmd(511, 33.0, 50_000.0), now_s=0), 511) == 0
    assert v.intervals_s[33] == pytest.approx(0.05)
    assert {m.get_type() for m in run(v, 2.0)} == {"HEARTBEAT", "GLOBAL_POSITION_INT"}
    assert ack_of(v.handle(cmd(511, 33.0, -1.0), now_s=0), 511) == 0
    assert {m.get_type() for m in run(v, 2.0, now=10.0)} == {"HEARTBEAT"}
    # 0 = the default, which for ArduPilot on this link is off
    assert ack_of(v.handle(cmd(511, 33.0, 200_000.0), now_s=0), 511) == 0
    assert ack_of(v.handle(cmd(511, 33.0, 0.0), now_s=0), 511) == 0
    assert {m.get_type() for m in run(v, 2.0, now=20.0)} == {"HEARTBEAT"}


def test_streams_keep_their_rate_on_the_vehicle_clock_however_long_the_tick() -> None:
    """As a real SITL: intervals are the vehicle's seconds (at speedup 10 a
    1 Hz stream arrives at 10 Hz wall), and a tick longer than an interval is
    run as scheduler steps, so a 5 Hz stream stays 5 Hz of vehicle time."""
    v = SimVehicle(VehicleConfig(boot_s=0.0, sysid=1))
    assert ack_of(v.handle(cmd(511, 33.0, 200_000.0), now_s=0), 511) == 0
    out = run(v, 40 * 0.25, dt=0.25)  # 40 ticks of 25 ms wall = 10 s simulated
    by = [m.get_type() for m in out]
    assert by.count("HEARTBEAT") in (10, 11)  # 1 Hz of vehicle time, 10 Hz wall
    times = [m.time_boot_ms for m in out if m.get_type() == "GLOBAL_POSITION_INT"]
    assert len(times) in (50, 51)  # 5 Hz of vehicle time, 2 per 250 ms tick
    assert times == sorted(times)
    gaps = [b - a for a, b in itertools.pairwise(times)]
    assert all(abs(g - 200) <= 2 for g in gaps), gaps  # whole ms of boot time


def test_no_stream_runs_faster_than_the_scheduler_loop() -> None:
    """A 1 kHz request is sent at most once per 400 Hz loop."""
    v = SimVehicle(VehicleConfig(boot_s=0.0, sysid=1))
    assert ack_of(v.handle(cmd(511, 33.0, 1000.0), now_s=0), 511) == 0
    out = run(v, 1.0, dt=0.25)  # 1 s simulated
    n = sum(1 for m in out if m.get_type() == "GLOBAL_POSITION_INT")
    assert 395 <= n <= 401


def test_a_late_tick_still_reports_a_position_inside_a_short_hover() -> None:
    """A 20 s tick (a loaded machine at 100 x) spans the 2 s hover and its
    legs; reports still come every 0.5 s of vehicle time, so one falls in the
    hover, where the gcs's geotagger needs it. With one report per tick the
    hover had none, and its samples were kept as not measured."""
    v = SimVehicle(VehicleConfig(boot_s=0.0, sysid=1))
    upload(v, mission())
    assert ack_of(v.handle(cmd(511, 33.0, 500_000.0), now_s=0), 511) == 0
    assert ack_of(v.handle(cmd(400, 1.0), now_s=0), 400) == 0
    assert ack_of(v.handle(cmd(176, 129.0, 3.0), now_s=0), 176) == 0
    assert ack_of(v.handle(cmd(300, 0.0, 0.0), now_s=0), 300) == 0
    out = run(v, 200.0, dt=20.0)
    # the hover at item 2 (2 s at 0 m east, 120 m north, 50 m up)
    stationary = [
        m
        for m in out
        if m.get_type() == "GLOBAL_POSITION_INT"
        and abs(m.relative_alt - 50_000) < 500
        and math.hypot(m.vx, m.vy) < 10  # cm/s
        and abs((m.lat / 1e7 - DEFAULT_HOME.lat_deg) * 111_195.0 - 120.0) < 2.0
    ]
    assert stationary, "no position report inside the hover"


def test_fly_ardupilot_mission_with_mavsdk_style_commands() -> None:
    v = SimVehicle(VehicleConfig(boot_s=0.0, sysid=1))
    upload(v, mission())
    said: list[str] = []
    for command in (cmd(400, 1.0), cmd(176, 129.0, 3.0), cmd(300, 0.0, 0.0)):
        out = v.handle(command, now_s=0)
        assert ack_of(out, int(command.command)) == 0
        said += texts(out)
    hb = v._build(0, 0.0)
    assert hb.custom_mode == 3
    assert hb.base_mode & 128
    out = run(v, 200.0)
    reached = [m.seq for m in out if m.get_type() == "MISSION_ITEM_REACHED"]
    assert reached == [1, 2, 3]
    # What the real ArduCopter SITL says over the same flight (its tlog): no
    # text for a mode change or MISSION_START, "Mission: N NAME" as each item
    # starts, "Reached command #N" for waypoints only, and its arm and
    # disarm texts (on touchdown too).
    assert [*said, *texts(out)] == [
        "Arming motors",
        "Mission: 1 Takeoff",
        "Mission: 2 WP",
        "Reached command #2",
        "Mission: 3 RTL",
        "Disarming motors",
    ]
    assert v.state.landed
    assert not v.state.armed
    # ArduCopter resets the mission on disarm and stays in the mode it was in
    assert v._build(42, 0.0).seq == 0
    assert v._build(0, 0.0).custom_mode == 3
    rec = v.energy()
    assert rec.horizontal_m == pytest.approx(240.0, abs=0.1)
    # take off to 50 m; RTL: loiter 5 s, land 40 m at 3 m/s, 10 m at 0.5 m/s
    vertical_s = 50.0 / 5.0 + 5.0 + 40.0 / 3.0 + 10.0 / 0.5
    assert rec.energy_used_j == pytest.approx(
        13.19 * rec.horizontal_m + 308.71 + 308.71 / 2 * vertical_s, rel=1e-6
    )


def test_px4_modes_and_takeoff_rtl() -> None:
    v = SimVehicle(VehicleConfig(boot_s=0.0, sysid=1, autopilot="px4"))
    upload(
        v,
        [
            MissionItem(**{**_fields(it), "seq": i})
            for i, it in enumerate(mission()[1:])
        ],
    )
    v.handle(cmd(400, 1.0), now_s=0)
    assert ack_of(v.handle(cmd(22), now_s=0), 22) == 0
    run(v, 10.0)
    assert v.state.pos_enu[2] == pytest.approx(10.0)
    assert v._build(0, 0.0).custom_mode == (4 << 16) | (3 << 24)  # AUTO.LOITER after
    assert ack_of(v.handle(cmd(176, 1.0, 4.0, 5.0), now_s=0), 176) == 0  # AUTO.RTL
    run(v, 30.0)
    assert v.state.landed


@pytest.mark.parametrize(
    ("autopilot", "custom", "sub", "shown"),
    [
        ("ardupilot", 17.0, 0.0, 17),  # BRAKE, as QGroundControl pauses
        ("ardupilot", 16.0, 0.0, 16),  # POSHOLD
        ("ardupilot", 2.0, 0.0, 2),  # ALT_HOLD
        ("ardupilot", 5.0, 0.0, 5),  # LOITER
        ("px4", 3.0, 0.0, 3 << 16),  # POSCTL
        ("px4", 4.0, 3.0, (4 << 16) | (3 << 24)),  # AUTO.LOITER
    ],
)
def test_heartbeat_shows_the_hold_mode_it_was_set_to(
    autopilot: str, custom: float, sub: float, shown: int
) -> None:
    """Several real modes fly as one hold here; the HEARTBEAT still shows
    the one asked for (a GCS confirms a mode by it), until the vehicle
    changes mode."""
    v = SimVehicle(VehicleConfig(boot_s=0.0, sysid=1, autopilot=autopilot))  # type: ignore[arg-type]
    run(v, 1.0)
    assert ack_of(v.handle(cmd(176, 1.0, custom, sub), now_s=0), 176) == 0
    assert v.state.mode is Mode.HOLD
    assert v._build(0, 0.0).custom_mode == shown
    rtl = (6.0, 0.0) if autopilot == "ardupilot" else (4.0, 5.0)
    assert ack_of(v.handle(cmd(176, 1.0, *rtl), now_s=0), 176) == 0
    assert v.state.mode is Mode.RTL
    want = 6 if autopilot == "ardupilot" else (4 << 16) | (5 << 24)
    assert v._build(0, 0.0).custom_mode == want


WORLD = World(
    home=DEFAULT_HOME,
    beacons=(
        Beacon(
            number=17,
            name="T17",
            position=GeoPoint(lat_deg=47.3983, lon_deg=8.5456, alt_m=0.0),
        ),
        Beacon(
            number=3,
            name="FAR",
            position=GeoPoint(lat_deg=47.5, lon_deg=8.6, alt_m=0.0),
        ),
    ),
    radio=PathLossModel(p0_dbm=-40.0, d0_m=1.0, exponent=2.0),
    range_m=1000.0,
)


def test_rssi_while_hovering_matches_eq1() -> None:
    v = SimVehicle(VehicleConfig(boot_s=0.0, sysid=1), world=WORLD)
    upload(v, mission())
    v.handle(cmd(400, 1.0), now_s=0)
    v.handle(cmd(176, 1.0, 3.0), now_s=0)
    v.handle(cmd(300), now_s=0)  # ArduCopter takes off on MISSION_START
    out = run(v, 200.0, dt=0.25)
    rssi = [m for m in out if m.get_type() == "NAMED_VALUE_FLOAT"]
    assert len(rssi) == 10  # 2 s hover at 5 Hz, only the beacon in range
    assert {m.name for m in rssi} == {"RSSI17"}
    beacon = FRAME.to_enu([47.3983, 8.5456, DEFAULT_HOME.alt_m])
    hover = (0.0, 120.0, 50.0)
    lat, lon, _ = FRAME.to_geodetic([0.0, 120.0, 0.0])
    hover_enu = FRAME.to_enu(
        [round(lat * 1e7) / 1e7, round(lon * 1e7) / 1e7, DEFAULT_HOME.alt_m]
    )
    d = math.dist((hover_enu[0], hover_enu[1], hover[2]), beacon)
    expected = path_loss_dbm(d, WORLD.radio)
    for m in rssi:
        assert m.value == pytest.approx(expected, abs=1e-4)
    times = [m.time_boot_ms for m in rssi]
    assert times == sorted(times)
    assert times[1] - times[0] == 200


def test_rssi_geometry_is_the_reported_position_far_from_home() -> None:
    """3.5 km out the tangent plane's up is 1 m above the vehicle's height
    above home; the sample must be taken where the vehicle says it is
    (GLOBAL_POSITION_INT lat/lon/alt), or every range is about 1 m off."""
    lat_b, lon_b, _ = FRAME.to_geodetic([2500.0, 2500.0, 0.0])
    beacon_at = GeoPoint(lat_deg=lat_b, lon_deg=lon_b, alt_m=0.0)
    world = replace(WORLD, beacons=(Beacon(number=5, name="T05", position=beacon_at),))
    v = SimVehicle(VehicleConfig(boot_s=0.0, sysid=1), world=world)
    assert ack_of(v.handle(cmd(511, 33.0, 100_000.0), now_s=0), 511) == 0
    upload(v, mission((2540.0, 2500.0)))
    v.handle(cmd(400, 1.0), now_s=0)
    v.handle(cmd(176, 1.0, 3.0), now_s=0)
    v.handle(cmd(300), now_s=0)  # ArduCopter takes off on MISSION_START
    out: list[Any] = []
    now = 0.0
    for _ in range(4000):
        now += 0.025
        out.extend(v.tick(now_s=now, dt_sim_s=0.25))
        if any(m.get_type() == "NAMED_VALUE_FLOAT" for m in out) and v.state.landed:
            break
    rssi = [m for m in out if m.get_type() == "NAMED_VALUE_FLOAT"]
    assert rssi
    hovering = [
        m
        for m in out
        if m.get_type() == "GLOBAL_POSITION_INT"
        and abs(m.vx) + abs(m.vy) == 0
        and m.relative_alt > 49_000
    ]
    assert hovering
    # reports from inside the hold (RTL also stops once over home, at 50 m)
    first, last = rssi[0].time_boot_ms, rssi[-1].time_boot_ms
    inside = [m for m in hovering if first <= m.time_boot_ms <= last]
    assert inside
    pos = inside[-1]
    hold = item_at(2, 2540.0, 2500.0)
    # Over the waypoint, not along the plane's tilted up (5 cm, ~5e-7 deg).
    assert abs(pos.lat - hold.x_e7) <= 1
    assert abs(pos.lon - hold.y_e7) <= 1
    reported = FRAME.to_enu([pos.lat / 1e7, pos.lon / 1e7, pos.alt / 1e3])
    beacon = FRAME.to_enu([lat_b, lon_b, DEFAULT_HOME.alt_m])
    assert beacon[2] < -0.9  # the curvature this test is about
    d = math.dist(reported, beacon)
    # dBm -> metres (eq. 1 inverted: p0 - 20 log10(d), WORLD's radio)
    for m in rssi:
        implied = 10.0 ** ((WORLD.radio.p0_dbm - m.value) / 20.0)
        assert implied == pytest.approx(d, abs=0.02)


def test_no_world_no_payload() -> None:
    v = SimVehicle(VehicleConfig(boot_s=0.0, sysid=1))
    upload(v, mission())
    v.handle(cmd(400, 1.0), now_s=0)
    v.handle(cmd(176, 1.0, 3.0), now_s=0)
    v.handle(cmd(300), now_s=0)  # ArduCopter takes off on MISSION_START
    out = run(v, 200.0)
    assert not [m for m in out if m.get_type() == "NAMED_VALUE_FLOAT"]
    assert not [m for m in out if m.get_type() == "NAMED_VALUE_INT"]
    assert ack_of(v.handle(cmd(31010, 0, 0, 0, 0, 0, 1e6), now_s=0), 31010) == (
        mavlink2.MAV_RESULT_UNSUPPORTED
    )


def test_payload_counts_samples_and_replays_a_window_on_request() -> None:
    """RSSI_N after each instant, the 1 Hz count stream, MAV_CMD_USER_1 as
    COMMAND_INT (x, y = the window) answered with DEBUG_VECT + markers."""
    v = SimVehicle(VehicleConfig(boot_s=0.0, sysid=1), world=WORLD)
    upload(v, mission())
    v.handle(cmd(400, 1.0), now_s=0)
    v.handle(cmd(176, 1.0, 3.0), now_s=0)
    v.handle(cmd(300), now_s=0)  # ArduCopter takes off on MISSION_START
    out = run(v, 200.0, dt=0.25)
    live = [m for m in out if m.get_type() == "NAMED_VALUE_FLOAT"]
    counts = [m for m in out if m.get_type() == "NAMED_VALUE_INT"]
    assert {m.name for m in counts} == {"RSSI_N"}
    per_instant = sorted({(m.time_boot_ms, m.value) for m in counts if m.value})
    assert per_instant == [(m.time_boot_ms, i + 1) for i, m in enumerate(live)]
    times = [m.time_boot_ms for m in live]
    window = msg_from(
        mavlink2.MAVLink_command_int_message(
            1, 1, 2, 31010, 0, 0, 0, 0, 0, 0, times[3], times[5], 0
        )
    )
    assert ack_of(v.handle(window, now_s=300.0), 31010) == mavlink2.MAV_RESULT_ACCEPTED
    again = [
        m
        for m in v.tick(now_s=300.0, dt_sim_s=0.0)
        if m.get_type() in ("DEBUG_VECT", "NAMED_VALUE_INT")
    ]
    vec = [m for m in again if m.get_type() == "DEBUG_VECT"]
    assert [(m.time_usec // 1000, m.x, m.y) for m in vec] == [
        (m.time_boot_ms, pytest.approx(m.value), 2.0) for m in live[3:6]
    ]
    # The count before the window (instant 3's), then each instant's.
    assert [m.value for m in again if m.get_type() == "NAMED_VALUE_INT"][:4] == [
        3,
        4,
        5,
        6,
    ]
    backwards = cmd(31010, 0, 0, 0, 0, 5000.0, 1000.0)
    assert ack_of(v.handle(backwards, now_s=301.0), 31010) == mavlink2.MAV_RESULT_DENIED


def test_reboot_keeps_mission_resets_state() -> None:
    v = SimVehicle(VehicleConfig(boot_s=0.0, sysid=1))
    upload(v, mission())
    v.handle(cmd(400, 1.0), now_s=0)
    v.handle(cmd(176, 1.0, 3.0), now_s=0)
    v.handle(cmd(300), now_s=0)  # ArduCopter takes off on MISSION_START
    run(v, 10.0)
    assert ack_of(v.handle(cmd(246, 1.0), now_s=0), 246) == mavlink2.MAV_RESULT_DENIED
    v.reboot(5.0)
    assert v.state.time_s == 0.0
    assert not v.state.armed
    assert v.state.landed
    assert len(v.missions.mission(0)) == 4


def test_set_current_and_mission_current() -> None:
    v = SimVehicle(VehicleConfig(boot_s=0.0, sysid=1))
    upload(v, mission())
    out = v.handle(cmd(224, 2.0), now_s=0)
    assert ack_of(out, 224) == 0
    assert not [m for m in out if m.get_type() == "MISSION_CURRENT"]  # not unasked
    mc = v._build(42, 0.0)
    assert mc.seq == 2
    assert mc.total == 3
    assert ack_of(v.handle(cmd(224, 9.0), now_s=0), 224) == mavlink2.MAV_RESULT_DENIED
    legacy = msg_from(
        mavlink2.MAVLink_mission_set_current_message(
            target_system=1, target_component=1, seq=3
        )
    )
    (mc,) = [m for m in v.handle(legacy, now_s=0) if m.get_type() == "MISSION_CURRENT"]
    assert mc.seq == 3


def test_command_int_is_handled_like_command_long() -> None:
    v = SimVehicle(VehicleConfig(boot_s=0.0, sysid=1))
    upload(v, mission())
    v.handle(cmd(400, 1.0), now_s=0)
    takeoff = msg_from(
        mavlink2.MAVLink_command_int_message(
            target_system=1,
            target_component=1,
            frame=6,
            command=22,
            current=0,
            autocontinue=0,
            param1=NAN,
            param2=NAN,
            param3=NAN,
            param4=NAN,
            x=0,
            y=0,
            z=25.0,
        )
    )
    assert ack_of(v.handle(takeoff, now_s=0), 22) == 0
    run(v, 10.0)
    assert v.state.pos_enu[2] == pytest.approx(25.0)
    assert v._build(0, 0.0).custom_mode == 4  # ArduPilot GUIDED


def _px4_with_mission() -> SimVehicle:
    v = SimVehicle(VehicleConfig(boot_s=0.0, sysid=1, autopilot="px4"))
    items = [
        MissionItem(**{**_fields(it), "seq": i}) for i, it in enumerate(mission()[1:])
    ]
    upload(v, items)
    return v


def test_px4_answers_as_its_commander() -> None:
    """PX4's COMMAND_ACK results and texts (Commander.cpp): an arm or disarm
    it refuses is TEMPORARILY_REJECTED, and it says who armed it."""
    v = SimVehicle(
        VehicleConfig(boot_s=0.0, sysid=1, autopilot="px4", gps_fix_delay_s=30.0)
    )
    out = v.handle(cmd(400, 1.0), now_s=0)  # no position estimate yet
    assert ack_of(out, 400) == mavlink2.MAV_RESULT_TEMPORARILY_REJECTED
    # 51 bytes: two chunks of one id, the last ended by its NUL
    assert texts(out) == ["Arming denied: Resolve system health failures firs", "t"]
    chunks = [m for m in out if m.get_type() == "STATUSTEXT"]
    assert [m.chunk_seq for m in chunks] == [0, 1]
    assert chunks[0].id == chunks[1].id != 0
    v = _px4_with_mission()
    out = v.handle(cmd(400, 1.0), now_s=0)
    assert (ack_of(out, 400), texts(out)) == (0, ["Armed by external command"])
    out = v.handle(cmd(400, 0.0), now_s=0)
    assert (ack_of(out, 400), texts(out)) == (0, ["Disarmed by external command"])
    out = v.handle(cmd(176, 1.0, 4.0, 99.0), now_s=0)  # AUTO, no such sub mode
    assert ack_of(out, 176) == mavlink2.MAV_RESULT_TEMPORARILY_REJECTED
    assert texts(out) == ["Unsupported auto mode"]
    before = v.state.mode
    out = v.handle(cmd(176, 1.0, 42.0), now_s=0)  # no such main mode: nothing matches
    assert (ack_of(out, 176), texts(out), v.state.mode) == (0, [], before)
    out = v.handle(cmd(224, 99.0), now_s=0)  # DO_SET_MISSION_CURRENT outside it
    assert (ack_of(out, 224), texts(out)) == (mavlink2.MAV_RESULT_FAILED, [])
    out = v.handle(cmd(300, 99.0), now_s=0)  # MISSION_START from outside it
    assert (ack_of(out, 300), texts(out)) == (mavlink2.MAV_RESULT_DENIED, [])


def test_px4_mission_start_arms_and_flies() -> None:
    """PX4's MISSION_START on a disarmed vehicle switches to the mission and
    arms it (arm_disarm_reason mission_start); NAV_TAKEOFF while disarmed is
    accepted, selects the takeoff mode and arming then takes off."""
    v = _px4_with_mission()
    out = v.handle(cmd(300, 0.0), now_s=0)
    assert ack_of(out, 300) == 0
    assert texts(out)[:1] == ["Armed by mission start"]
    assert v.state.armed
    assert v.state.mode is Mode.AUTO
    run(v, 10.0)
    assert not v.state.landed
    out = v.handle(cmd(400, 0.0), now_s=0)  # in the air
    assert ack_of(out, 400) == mavlink2.MAV_RESULT_TEMPORARILY_REJECTED
    assert texts(out) == ["Disarming denied: not landed"]
    assert v.state.armed
    v = _px4_with_mission()
    out = v.handle(cmd(22, *([math.nan] * 6), 20.0), now_s=0)
    assert (ack_of(out, 22), texts(out), v.state.armed) == (0, [], False)
    assert v.state.mode is Mode.TAKEOFF
    assert ack_of(v.handle(cmd(400, 1.0), now_s=0), 400) == 0
    run(v, 30.0)
    assert v.state.pos_enu[2] == pytest.approx(20.0)  # NAV_TAKEOFF's altitude


def test_px4_explains_a_refused_mission_mode_only_to_component_190() -> None:
    v = SimVehicle(VehicleConfig(boot_s=0.0, sysid=1, autopilot="px4"))
    out = v.handle(cmd(176, 1.0, 4.0, 4.0), now_s=0)  # disarmed: any mode goes
    assert (ack_of(out, 176), texts(out)) == (0, [])
    out = v.handle(cmd(400, 1.0), now_s=0)  # but not arming in it
    assert ack_of(out, 400) == mavlink2.MAV_RESULT_TEMPORARILY_REJECTED
    v.handle(cmd(176, 1.0, 4.0, 3.0), now_s=0)  # back to hold, then arm
    assert ack_of(v.handle(cmd(400, 1.0), now_s=0), 400) == 0
    out = v.handle(cmd(176, 1.0, 4.0, 4.0), now_s=0)
    assert ack_of(out, 176) == mavlink2.MAV_RESULT_TEMPORARILY_REJECTED
    assert texts(out) == ["Switching to Mission is currently not available"]
    other = msg_from(cmd(176, 1.0, 4.0, 4.0), compid=1)
    out = v.handle(other, now_s=0)
    assert (ack_of(out, 176), texts(out)) == (
        mavlink2.MAV_RESULT_TEMPORARILY_REJECTED,
        [],
    )


def test_ardupilot_names_a_mode_it_does_not_have() -> None:
    v = SimVehicle(VehicleConfig(boot_s=0.0, sysid=1))
    out = v.handle(cmd(176, 1.0, 8.0), now_s=0)  # no ArduCopter mode 8
    assert (ack_of(out, 176), texts(out)) == (
        mavlink2.MAV_RESULT_FAILED,
        ["No such mode 8"],
    )
    out = v.handle(cmd(176, 1.0, 1.0), now_s=0)  # ACRO: real, not flown here
    assert (ack_of(out, 176), texts(out)) == (
        mavlink2.MAV_RESULT_FAILED,
        ["Mode change refused: unknown mode"],
    )


def test_a_text_that_fills_its_last_chunk_is_ended_by_an_empty_one() -> None:
    """As ArduPilot's GCS::send_textv: 100 bytes are two full chunks and an
    empty one (the NUL a receiver waits for); ids count up from 1."""
    v = SimVehicle(VehicleConfig(boot_s=0.0, sysid=1))
    chunks = v._text("x" * 100)
    assert [(m.id, m.chunk_seq, len(m.text)) for m in chunks] == [
        (1, 0, 50),
        (1, 1, 50),
        (1, 2, 0),
    ]
    assert [m.id for m in v._text("y" * 51)] == [2, 2]
    assert [(m.id, len(m.text)) for m in v._text("z" * 50)] == [(0, 50)]


def test_px4_flies_a_mission_with_its_own_texts_and_acks() -> None:
    """What PX4's commander, navigator and receiver send along a flight:
    SET_MODE acked as DO_SET_MODE, no HEARTBEAT rate, "Returning to launch",
    "Landing at current position", "Landing detected" and "Disarmed by
    landing", "Mission finished, loitering", and MISSION_SET_CURRENT outside
    the mission named by its mission manager."""
    v = _px4_with_mission()
    hold = mavlink2.MAVLink_set_mode_message(1, 1, (4 << 16) | (3 << 24))
    out = v.handle(msg_from(hold), now_s=0)
    acks = [m.command for m in out if m.get_type() == "COMMAND_ACK"]
    assert acks == [mavlink2.MAV_CMD_DO_SET_MODE]  # not SET_MODE's id, 11
    assert ack_of(out, mavlink2.MAV_CMD_DO_SET_MODE) == 0
    out = v.handle(cmd(511, 0.0, 1e6), now_s=0)  # HEARTBEAT's interval
    assert ack_of(out, 511) == mavlink2.MAV_RESULT_FAILED
    outside = mavlink2.MAVLink_mission_set_current_message(1, 1, 99)
    assert texts(v.handle(msg_from(outside), now_s=0)) == [
        "WPM: WP CURR CMD: Not in list"
    ]
    assert ack_of(v.handle(cmd(300, 0.0), now_s=0), 300) == 0
    said = texts(run(v, 900.0))  # its RTL item lands it
    assert said[-2:] == ["Landing detected", "Disarmed by landing"], said
    v = SimVehicle(VehicleConfig(boot_s=0.0, sysid=1, autopilot="px4"))
    items = mission()[1:3]  # takeoff and a waypoint: it ends in the air
    upload(v, [MissionItem(**{**_fields(it), "seq": i}) for i, it in enumerate(items)])
    assert ack_of(v.handle(cmd(300, 0.0), now_s=0), 300) == 0
    assert texts(run(v, 120.0))[-1:] == ["Mission finished, loitering"]
    v = _px4_with_mission()
    assert ack_of(v.handle(cmd(300, 0.0), now_s=0), 300) == 0
    run(v, 20.0)
    out = v.handle(cmd(20), now_s=0)
    assert (ack_of(out, 20), texts(out)) == (0, ["Returning to launch"])
    out = v.handle(cmd(21), now_s=0)
    assert (ack_of(out, 21), texts(out)) == (0, ["Landing at current position"])


@pytest.mark.parametrize("disarm_land_s", [2.0, 5.0, 0.0])
def test_px4_disarms_com_disarm_land_after_its_touchdown(disarm_land_s: float) -> None:
    """PX4's commander says "Landing detected" at touchdown and disarms
    COM_DISARM_LAND later (2 s by default; 0 or less: never), on the ground
    and armed meanwhile; ArduCopter disarms at touchdown."""
    v = _px4_with_mission()
    if disarm_land_s != 2.0:
        set_it = mavlink2.MAVLink_param_set_message(
            1, 1, b"COM_DISARM_LAND", disarm_land_s, mavlink2.MAV_PARAM_TYPE_REAL32
        )
        v.handle(msg_from(set_it), now_s=0)
    assert ack_of(v.handle(cmd(300, 0.0), now_s=0), 300) == 0
    said: list[str] = []
    for _ in range(20_000):  # 0.05 s steps until the touchdown
        said += texts(v.tick(now_s=0.0, dt_sim_s=0.05))
        if v.state.landed and v.energy_records:
            break
    assert said[-1:] == ["Landing detected"], said
    assert v.state.armed
    landed = v._build(mavlink2.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, 0.0)
    assert landed.landed_state == mavlink2.MAV_LANDED_STATE_ON_GROUND
    wait_s = disarm_land_s if disarm_land_s > 0 else 60.0
    after = texts(run(v, wait_s - 0.2, dt=0.05))
    assert v.state.armed
    assert "Disarmed by landing" not in after
    after = texts(run(v, 0.4, dt=0.05))
    if disarm_land_s > 0:
        assert after == ["Disarmed by landing"]
        assert not v.state.armed
    else:
        assert v.state.armed


def test_ardupilot_disarms_at_touchdown() -> None:
    v = SimVehicle(VehicleConfig(boot_s=0.0, sysid=1))
    upload(v, mission())
    v.handle(cmd(176, 1.0, 4.0), now_s=0)
    assert ack_of(v.handle(cmd(400, 1.0), now_s=0), 400) == 0
    assert ack_of(v.handle(cmd(176, 1.0, 3.0), now_s=0), 176) == 0
    v.handle(cmd(300, 0.0), now_s=0)
    for _ in range(40_000):
        v.tick(now_s=0.0, dt_sim_s=0.05)
        if v.state.landed and v.energy_records:
            break
    assert v.state.landed
    assert not v.state.armed

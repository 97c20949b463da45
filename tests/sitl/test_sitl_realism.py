"""The vehicle behaves like ArduCopter 4.7 (and, as px4, like PX4), not like a
GCS would wish: streams only when asked, a boot window, read-back rewriting,
landed state, its own battery and parameters."""

from __future__ import annotations

import struct
from dataclasses import replace
from typing import Any

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from planner.types import MissionItem
from sitl.autopilot import AP_STREAM_GROUPS, SimVehicle, VehicleConfig
from sitl.battery import BatteryModel
from sitl.mission_server import item_message
from sitl.modes import Mode
from sitl.storage import ardupilot_stored, px4_stored
from sitl.vehicle import FlightParams
from tests.sitl.test_sitl_autopilot import (
    WORLD,
    ack_of,
    cmd,
    mission,
    msg_from,
    texts,
    upload,
)

GPI = mavlink2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT


def vehicle(**kw: Any) -> SimVehicle:
    kw.setdefault("boot_s", 0.0)
    return SimVehicle(VehicleConfig(sysid=1, **kw), world=kw.pop("world", None))


def types(
    v: SimVehicle, wall_s: float, *, start: float = 0.0, speedup: float = 1.0
) -> list[str]:
    """Message types over ``wall_s`` of 20 ms ticks (at speedup 1 the counts
    are per second of vehicle time, the clock streams run on)."""
    out: list[str] = []
    now = start
    while now < start + wall_s - 1e-9:
        now += 0.02
        out.extend(m.get_type() for m in v.tick(now_s=now, dt_sim_s=0.02 * speedup))
    return out


def count_msg(n: int) -> Any:
    return msg_from(
        mavlink2.MAVLink_mission_count_message(
            target_system=1, target_component=1, count=n, mission_type=0
        )
    )


# -- streams ------------------------------------------------------------------


def test_ardupilot_sends_only_heartbeat_until_asked() -> None:
    v = vehicle()
    assert set(types(v, 3.0)) == {"HEARTBEAT"}
    assert 9 <= types(v, 10.0, start=3.0).count("HEARTBEAT") <= 11  # 1 Hz


def test_stream_rates_are_vehicle_time_however_fast_the_speedup() -> None:
    """ArduPilot SITL at --speedup 10 sends a 1 Hz MISSION_CURRENT at 10 Hz
    wall: its scheduler runs on the simulated clock. A stream faster than
    the tick rate keeps its rate in vehicle time (several per tick)."""
    v = vehicle()
    v.handle(cmd(511, 42.0, 1e6), now_s=0)  # MISSION_CURRENT 1 Hz
    v.handle(cmd(511, float(GPI), 100_000.0), now_s=0)  # 10 Hz
    got = types(v, 1.0, speedup=10.0)  # 50 ticks, 10 s simulated
    assert got.count("MISSION_CURRENT") in (10, 11)
    assert got.count("HEARTBEAT") in (10, 11)
    assert got.count("GLOBAL_POSITION_INT") in (100, 101)  # 10 Hz of 10 s


def test_payload_count_streams_unasked_like_a_lua_script() -> None:
    v = SimVehicle(VehicleConfig(sysid=1, boot_s=0.0), world=WORLD)
    got = types(v, 2.0)
    assert got.count("NAMED_VALUE_INT") in (2, 3)  # 1 Hz over 2 s
    # ... and is no ap_message: ArduPilot cannot schedule it
    out = v.handle(cmd(511, 252.0, 100_000.0), now_s=0)
    assert ack_of(out, 511) == mavlink2.MAV_RESULT_DENIED


def test_unknown_message_interval_is_denied_with_ardupilots_text() -> None:
    v = vehicle()
    out = v.handle(cmd(511, 12345.0, 100_000.0), now_s=0)
    assert ack_of(out, 511) == mavlink2.MAV_RESULT_DENIED
    assert texts(out) == ["No ap_message for mavlink id (12345)"]
    # mapped but not simulated (VFR_HUD): accepted, as the real one does
    assert ack_of(v.handle(cmd(511, 74.0, 100_000.0), now_s=0), 511) == 0


def request_data_stream(stream: int, hz: int, start: int = 1) -> Any:
    return msg_from(
        mavlink2.MAVLink_request_data_stream_message(
            target_system=1,
            target_component=1,
            req_stream_id=stream,
            req_message_rate=hz,
            start_stop=start,
        )
    )


def test_request_data_stream_sets_arducopters_groups() -> None:
    v = vehicle()
    assert v.handle(request_data_stream(2, 2), now_s=0) == []  # no ack
    got = types(v, 2.0)
    assert got.count("SYS_STATUS") >= 3
    assert got.count("GPS_RAW_INT") >= 3
    assert got.count("MISSION_CURRENT") >= 3
    assert "GLOBAL_POSITION_INT" not in got
    v.handle(request_data_stream(6, 4), now_s=2.0)
    v.handle(request_data_stream(12, 1), now_s=2.0)
    got = types(v, 2.0, start=2.0)
    assert got.count("GLOBAL_POSITION_INT") >= 7
    assert got.count("BATTERY_STATUS") >= 1
    assert "EXTENDED_SYS_STATE" not in got  # in no group
    v.handle(request_data_stream(0, 0, start=0), now_s=4.0)
    assert set(types(v, 2.0, start=4.0)) == {"HEARTBEAT"}
    assert set(AP_STREAM_GROUPS[2]) == {
        mavlink2.MAVLINK_MSG_ID_SYS_STATUS,
        mavlink2.MAVLINK_MSG_ID_GPS_RAW_INT,
        mavlink2.MAVLINK_MSG_ID_MISSION_CURRENT,
    }


def test_reboot_forgets_stream_settings() -> None:
    v = vehicle()
    v.handle(cmd(511, float(GPI), 200_000.0), now_s=0)
    assert "GLOBAL_POSITION_INT" in types(v, 1.0)
    v.reboot(1.0)
    assert set(types(v, 2.0, start=1.0)) == {"HEARTBEAT"}


def test_px4_streams_its_normal_set_unasked() -> None:
    v = vehicle(autopilot="px4")
    got = types(v, 4.0)
    assert got.count("GLOBAL_POSITION_INT") >= 19
    for name in ("SYS_STATUS", "GPS_RAW_INT", "EXTENDED_SYS_STATE", "MISSION_CURRENT"):
        assert got.count(name) >= 4, name
    assert got.count("BATTERY_STATUS") in (2, 3)  # 0.5 Hz over 4 s
    assert ack_of(v.handle(cmd(511, float(GPI), 1e6), now_s=0), 511) == 0
    assert ack_of(v.handle(cmd(511, 12345.0, 1e6), now_s=0), 511) != 0


# -- boot window ----------------------------------------------------------------


def test_boot_window_no_space_no_fix_no_home_no_arming() -> None:
    v = vehicle(boot_s=3.0)
    out = v.handle(count_msg(4), now_s=1.0)
    assert [m.get_type() for m in out] == ["STATUSTEXT", "MISSION_ACK"]
    assert out[0].text == "Only 0 items are supported"
    assert out[1].type == mavlink2.MAV_MISSION_NO_SPACE
    assert v._build(mavlink2.MAVLINK_MSG_ID_GPS_RAW_INT, 1.0).fix_type < 3
    out = v.handle(cmd(512, 242.0), now_s=1.0)
    assert ack_of(out, 512) == 0
    assert "HOME_POSITION" not in [m.get_type() for m in out]
    assert ack_of(v.handle(cmd(410), now_s=1.0), 410) == mavlink2.MAV_RESULT_FAILED
    out = v.handle(cmd(400, 1.0), now_s=1.0)
    assert ack_of(out, 400) == mavlink2.MAV_RESULT_FAILED
    assert texts(out)[0].startswith("PreArm: ")
    # after the window: all there
    assert v.handle(count_msg(4), now_s=3.0)[0].get_type() == "MISSION_REQUEST_INT"
    assert v._build(mavlink2.MAVLINK_MSG_ID_GPS_RAW_INT, 3.0).fix_type == 3
    assert "HOME_POSITION" in [m.get_type() for m in v.handle(cmd(512, 242.0), now_s=3)]
    # a reboot opens the window again
    v.reboot(10.0)
    assert v.handle(count_msg(4), now_s=11.0)[1].type == mavlink2.MAV_MISSION_NO_SPACE


# -- read-back -------------------------------------------------------------------


def item(command: int, frame: int, **kw: Any) -> MissionItem:
    return MissionItem(seq=1, frame=frame, command=command, **kw)


def test_ardupilot_read_back_rules() -> None:
    rtl = ardupilot_stored(item(20, 3, param1=5.0, x_e7=1, y_e7=2, z_m=30.0))
    assert isinstance(rtl, MissionItem)
    assert (rtl.frame, rtl.param1, rtl.x_e7, rtl.y_e7, rtl.z_m) == (0, 0.0, 0, 0, 0.0)
    wp = ardupilot_stored(
        item(16, 6, param1=2.7, param2=3.0, param3=1.0, param4=float("nan"), z_m=30.0)
    )
    assert isinstance(wp, MissionItem)
    assert (wp.frame, wp.param1, wp.param2, wp.param3, wp.param4) == (3, 2.0, 0, 0, 0)
    takeoff = ardupilot_stored(item(22, 3, param4=float("nan"), z_m=12.345))
    assert isinstance(takeoff, MissionItem)
    assert takeoff.param4 == 0.0
    assert takeoff.z_m == pytest.approx(12.34, abs=1e-5)  # whole centimetres
    for up, back in ((0, 0), (2, 0), (5, 0), (3, 3), (6, 3), (10, 10), (11, 10)):
        got = ardupilot_stored(item(16, up, z_m=10.0))
        assert isinstance(got, MissionItem)
        assert got.frame == back
    assert ardupilot_stored(item(16, 1)) == mavlink2.MAV_MISSION_UNSUPPORTED_FRAME
    # frames of items without a position are not checked
    assert isinstance(ardupilot_stored(item(20, 1)), MissionItem)


def test_px4_read_back_rules() -> None:
    rtl = px4_stored(item(20, 3))
    assert isinstance(rtl, MissionItem)
    assert rtl.frame == 2
    wp = px4_stored(item(16, 3, param1=2.5, param4=float("nan"), z_m=30.0))
    assert isinstance(wp, MissionItem)
    assert wp.frame == 6
    assert wp.param1 == 2.5
    absolute = px4_stored(item(16, 0, z_m=500.0))
    assert isinstance(absolute, MissionItem)
    assert absolute.frame == 5


def test_download_returns_what_ardupilot_stored() -> None:
    v = vehicle()
    upload(v, mission())
    req = msg_from(
        mavlink2.MAVLink_mission_request_int_message(
            target_system=1, target_component=1, seq=3, mission_type=0
        )
    )
    (back,) = v.handle(req, now_s=0)
    assert (back.command, back.frame) == (20, 0)  # uploaded in frame 3
    assert item_message(v.missions.mission(0)[3], target=(255, 190)).frame == 0


# -- landed state and progress ---------------------------------------------------


@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
def test_auto_on_the_ground_takes_off_on_mission_start_for_ardupilot(
    autopilot: str,
) -> None:
    # ArduCopter's takeoff waits for auto_armed, which MISSION_START sets; PX4
    # takes off when its mission mode is set while armed.
    v = vehicle(autopilot=autopilot)
    items = mission()
    if autopilot == "px4":  # no home item at seq 0
        items = [replace(m, seq=m.seq - 1) for m in items[1:]]
    upload(v, items)
    if autopilot == "ardupilot":
        assert ack_of(v.handle(cmd(176, 1.0, 4.0), now_s=0), 176) == 0  # GUIDED
    assert ack_of(v.handle(cmd(400, 1.0), now_s=0), 400) == 0
    auto = cmd(176, 1.0, 3.0) if autopilot == "ardupilot" else cmd(176, 1.0, 4.0, 4.0)
    assert ack_of(v.handle(auto, now_s=0), 176) == 0
    for k in range(80):
        v.tick(now_s=0.02 * (k + 1), dt_sim_s=0.1)
    waited = v._build(GPI, 2.0).relative_alt
    if autopilot == "px4":
        assert waited > 1000
        return
    assert waited == 0  # 8 s armed in AUTO, still on the ground (10 s: disarmed)
    assert v.state.armed
    assert ack_of(v.handle(cmd(300), now_s=2.0), 300) == 0
    for k in range(50):
        v.tick(now_s=2.0 + 0.02 * (k + 1), dt_sim_s=0.1)
    assert v._build(GPI, 3.0).relative_alt > 1000


def test_landed_state_sequence_and_modes() -> None:
    v = vehicle()
    upload(v, mission())
    assert ack_of(v.handle(cmd(400, 1.0), now_s=0), 400) == 0
    assert ack_of(v.handle(cmd(300, 1.0, 0.0), now_s=0), 300) == 2  # first item: no
    assert ack_of(v.handle(cmd(176, 129.0, 3.0), now_s=0), 176) == 0
    assert ack_of(v.handle(cmd(300), now_s=0), 300) == 0
    seen: list[int] = []
    now = 0.0
    for _ in range(2000):
        now += 0.02
        v.tick(now_s=now, dt_sim_s=0.1)
        state = v._build(245, now).landed_state
        if not seen or seen[-1] != state:
            seen.append(state)
        if v.state.landed and not v.state.armed:
            break
    assert seen == [
        mavlink2.MAV_LANDED_STATE_ON_GROUND,  # spooling up after MISSION_START
        mavlink2.MAV_LANDED_STATE_TAKEOFF,
        mavlink2.MAV_LANDED_STATE_IN_AIR,
        mavlink2.MAV_LANDED_STATE_LANDING,
        mavlink2.MAV_LANDED_STATE_ON_GROUND,
    ]


def test_arming_in_auto_is_refused_by_ardupilot() -> None:
    v = vehicle()
    upload(v, mission())
    v.handle(cmd(176, 129.0, 3.0), now_s=0)
    v.handle(cmd(300), now_s=0)  # ArduCopter takes off on MISSION_START
    out = v.handle(cmd(400, 1.0), now_s=0)
    assert ack_of(out, 400) == mavlink2.MAV_RESULT_FAILED
    assert texts(out) == ["Arm: Mode not armable"]


def test_rtl_mode_is_kept_after_landing() -> None:
    v = vehicle()
    upload(v, mission())
    v.handle(cmd(400, 1.0), now_s=0)
    v.handle(cmd(22, 0, 0, 0, 0, 0, 0, 20.0), now_s=0)
    for k in range(100):
        v.tick(now_s=k * 0.02, dt_sim_s=0.2)
    v.handle(cmd(20), now_s=2.0)
    for k in range(400):
        v.tick(now_s=2.0 + k * 0.02, dt_sim_s=0.2)
    assert v.state.landed
    assert not v.state.armed
    assert v._build(0, 10.0).custom_mode == 6  # still RTL


# -- battery and parameters -------------------------------------------------------


def param_read(name: str = "", index: int = -1) -> Any:
    return msg_from(
        mavlink2.MAVLink_param_request_read_message(
            target_system=1,
            target_component=1,
            param_id=name.encode(),
            param_index=index,
        )
    )


def test_battery_reports_like_a_real_one() -> None:
    v = vehicle()
    full = v._build(147, 0.0)
    assert full.voltages[0] == 16_800
    assert full.battery_remaining == 100
    assert full.current_battery == 0  # on the ground, disarmed
    upload(v, mission())
    v.handle(cmd(400, 1.0), now_s=0)
    v.handle(cmd(176, 129.0, 3.0), now_s=0)
    v.handle(cmd(300), now_s=0)  # ArduCopter takes off on MISSION_START
    for k in range(40):
        v.tick(now_s=k * 0.02, dt_sim_s=0.5)
    st = v._build(147, 1.0)
    consumed = v.state.consumed_j
    assert st.energy_consumed == round(consumed / 100.0)
    assert st.current_consumed == round(consumed / (14.8 * 3.6))
    assert st.current_battery > 0
    sys_status = v._build(1, 1.0)
    assert sys_status.voltage_battery == st.voltages[0]
    assert sys_status.current_battery == st.current_battery
    assert sys_status.battery_remaining == st.battery_remaining


def test_capacity_parameter_by_name_index_and_list() -> None:
    battery = BatteryModel(capacity_j=14.8 * 3.6 * 5000.0)
    v = vehicle(flight=FlightParams(battery=battery))
    (pv,) = v.handle(param_read("BATT_CAPACITY"), now_s=0)
    assert pv.param_id == "BATT_CAPACITY"
    assert pv.param_value == 5000.0
    (again,) = v.handle(param_read(index=pv.param_index), now_s=0)
    assert again.param_id == "BATT_CAPACITY"
    listed = v.handle(
        msg_from(
            mavlink2.MAVLink_param_request_list_message(
                target_system=1, target_component=1
            )
        ),
        now_s=0,
    )
    assert "BATT_CAPACITY" in {m.param_id for m in listed}
    assert all(m.param_count == len(listed) for m in listed)
    assert v.handle(param_read("NO_SUCH_PARAM"), now_s=0) == []
    px4 = vehicle(autopilot="px4", flight=FlightParams(battery=battery))
    (bat,) = px4.handle(param_read("BAT1_CAPACITY"), now_s=0)
    assert bat.param_value == 5000.0
    (sysid,) = px4.handle(param_read("MAV_SYS_ID"), now_s=0)
    assert struct.unpack("<i", struct.pack("<f", sysid.param_value))[0] == 1


def test_batt_arm_volt_makes_prearm_fail() -> None:
    v = vehicle()
    upload(v, mission())
    set_volt = msg_from(
        mavlink2.MAVLink_param_set_message(
            target_system=1,
            target_component=1,
            param_id=b"BATT_ARM_VOLT",
            param_value=17.0,
            param_type=mavlink2.MAV_PARAM_TYPE_REAL32,
        )
    )
    (echo,) = v.handle(set_volt, now_s=0)
    assert echo.param_value == 17.0
    out = v.handle(cmd(400, 1.0), now_s=0)
    assert ack_of(out, 400) == mavlink2.MAV_RESULT_FAILED
    assert texts(out) == ["PreArm: Battery 1 below minimum arming voltage"]
    v.reboot(1.0)  # parameters survive a reboot
    assert ack_of(v.handle(cmd(400, 1.0), now_s=1.0), 400) == mavlink2.MAV_RESULT_FAILED


# -- modes that need a position ---------------------------------------------------


def test_position_modes_refused_while_armed_without_a_position() -> None:
    """ArduCopter's ``Copter::set_mode``: armed and without a position estimate
    (the boot window) GUIDED, AUTO, LOITER and RTL are refused with its text;
    disarmed every mode is accepted (``ignore_checks = !motors->armed()``),
    arming checks for the position instead."""
    v = SimVehicle(VehicleConfig(sysid=1, boot_s=3.0), now_s=-10.0)
    upload(v, mission())  # after that first window
    v.reboot(0.0)  # the mission survives, the boot window opens again
    out = v.handle(cmd(176, 1.0, 4.0), now_s=1.0)
    assert ack_of(out, 176) == mavlink2.MAV_RESULT_ACCEPTED  # disarmed: accepted
    assert ack_of(v.handle(cmd(400, 1.0), now_s=1.0), 400) != 0  # no position
    assert ack_of(v.handle(cmd(176, 1.0, 0.0), now_s=1.0), 176) == 0  # STABILIZE
    assert ack_of(v.handle(cmd(400, 1.0, 21196.0), now_s=1.0), 400) == 0  # forced
    for number, name in ((4, "GUIDED"), (3, "AUTO"), (5, "LOITER"), (6, "RTL")):
        out = v.handle(cmd(176, 1.0, float(number)), now_s=1.5)
        assert ack_of(out, 176) == mavlink2.MAV_RESULT_FAILED, name
        assert texts(out) == [f"Mode change to {name} failed: requires position"]
        assert v.state.mode is Mode.MANUAL
    for command in (20, 300):  # RTL, MISSION_START (a switch to AUTO)
        out = v.handle(cmd(command, 0.0, 0.0), now_s=1.5)
        assert ack_of(out, command) == mavlink2.MAV_RESULT_FAILED
        assert texts(out)[0].endswith("failed: requires position")
    assert ack_of(v.handle(cmd(176, 1.0, 2.0), now_s=1.5), 176) == 0  # ALT_HOLD
    assert ack_of(v.handle(cmd(176, 1.0, 0.0), now_s=1.5), 176) == 0
    # once the window is over the vehicle has its position
    assert ack_of(v.handle(cmd(176, 1.0, 4.0), now_s=3.5), 176) == 0
    assert v.state.mode is Mode.GUIDED


def test_the_flight_parameters_are_arducopters_and_the_copter_flies_them() -> None:
    """WPNAV_SPEED_UP/DN, LAND_SPEED (cm/s), LAND_ALT_LOW (cm), RTL_LOIT_TIME
    (ms) read the flight model's values, and a PARAM_SET changes how it
    flies: at WPNAV_SPEED_UP 250 it is 25 m up 10 s into its climb."""
    v = vehicle()
    got = {}
    for name in ("WPNAV_SPEED_UP", "WPNAV_SPEED_DN", "LAND_SPEED", "LAND_ALT_LOW"):
        (answer,) = v.handle(param_read(name), now_s=0)
        got[name] = answer.param_value
    (loiter,) = v.handle(param_read("RTL_LOIT_TIME"), now_s=0)
    assert got == {
        "WPNAV_SPEED_UP": 500.0,
        "WPNAV_SPEED_DN": 300.0,
        "LAND_SPEED": 50.0,
        "LAND_ALT_LOW": 1000.0,
    }
    assert loiter.param_value == 5000.0
    assert loiter.param_type == mavlink2.MAV_PARAM_TYPE_INT32
    set_up = msg_from(
        mavlink2.MAVLink_param_set_message(
            1, 1, b"WPNAV_SPEED_UP", 250.0, mavlink2.MAV_PARAM_TYPE_REAL32
        )
    )
    (echo,) = v.handle(set_up, now_s=0)
    assert echo.param_value == 250.0
    assert v.flight.climb_speed_m_s == 2.5
    upload(v, mission())
    assert ack_of(v.handle(cmd(176, 1.0, 4.0), now_s=0), 176) == 0
    assert ack_of(v.handle(cmd(400, 1.0), now_s=0), 400) == 0
    assert ack_of(v.handle(cmd(176, 1.0, 3.0), now_s=0), 176) == 0
    assert ack_of(v.handle(cmd(300), now_s=0), 300) == 0
    now = 0.0
    # ArduCopter's 2 s arming delay, 1 s spool-up + 10 s of the climb, 0.2 s steps
    for _ in range(65):
        now += 0.02
        v.tick(now_s=now, dt_sim_s=0.2)
    assert v.state.pos_enu[2] == pytest.approx(25.0, abs=0.6)  # 5 m/s: 50 m
    # A value the flight model refuses is kept as a parameter, not flown.
    bad = msg_from(
        mavlink2.MAVLink_param_set_message(
            1, 1, b"WPNAV_SPEED_DN", -5.0, mavlink2.MAV_PARAM_TYPE_REAL32
        )
    )
    v.handle(bad, now_s=0)
    assert v.flight.descent_speed_m_s == 3.0


def test_px4_flies_by_its_own_parameters() -> None:
    """PX4's names, in its units (REAL32; RTL_CONE_ANG INT32), read the
    flight model's values; the defaults fly the plan's timeline (both
    landing heights at its slow height, RTL_DESCEND_ALT above any layer);
    a PARAM_SET changes the flight as PX4 flies it."""
    v = vehicle(autopilot="px4")

    def read(name: str) -> Any:
        (answer,) = v.handle(param_read(name), now_s=0)
        return answer

    values = {
        name: read(name).param_value
        for name in (
            "MPC_XY_CRUISE",
            "MPC_TKO_SPEED",
            "MPC_Z_V_AUTO_UP",
            "MPC_Z_V_AUTO_DN",
            "MPC_LAND_SPEED",
            "MPC_LAND_ALT1",
            "MPC_LAND_ALT2",
            "RTL_RETURN_ALT",
            "RTL_DESCEND_ALT",
            "RTL_LAND_DELAY",
        )
    }
    assert values == {
        "MPC_XY_CRUISE": 10.0,
        "MPC_TKO_SPEED": 5.0,
        "MPC_Z_V_AUTO_UP": 5.0,
        "MPC_Z_V_AUTO_DN": 3.0,
        "MPC_LAND_SPEED": 0.5,
        "MPC_LAND_ALT1": 10.0,
        "MPC_LAND_ALT2": 10.0,
        "RTL_RETURN_ALT": 15.0,
        "RTL_DESCEND_ALT": 500.0,
        "RTL_LAND_DELAY": 5.0,
    }
    assert read("MPC_XY_CRUISE").param_type == mavlink2.MAV_PARAM_TYPE_REAL32
    assert read("RTL_CONE_ANG").param_type == mavlink2.MAV_PARAM_TYPE_INT32
    assert v.flight.rtl_item_is_mode
    for name, value in (("MPC_LAND_ALT2", 5.0), ("MPC_XY_CRUISE", 6.0)):
        v.handle(
            msg_from(
                mavlink2.MAVLink_param_set_message(
                    1, 1, name.encode(), value, mavlink2.MAV_PARAM_TYPE_REAL32
                )
            ),
            now_s=0,
        )
    assert v.flight.cruise_speed_m_s == 6.0
    assert (v.flight.land_alt_low_m, v.flight.land_alt_high_m) == (5.0, 10.0)


def test_sys_status_says_whether_the_pre_arm_checks_pass_as_ardupilot_does() -> None:
    bit = mavlink2.MAV_SYS_STATUS_PREARM_CHECK
    booting = vehicle(boot_s=3.0)  # no position estimate yet
    msg = booting._build(mavlink2.MAVLINK_MSG_ID_SYS_STATUS, 1.0)
    assert msg.onboard_control_sensors_present & bit
    assert not msg.onboard_control_sensors_health & bit
    ready = booting._build(mavlink2.MAVLINK_MSG_ID_SYS_STATUS, 10.0)
    assert ready.onboard_control_sensors_health & bit
    px4 = vehicle(autopilot="px4")._build(mavlink2.MAVLINK_MSG_ID_SYS_STATUS, 10.0)
    assert not px4.onboard_control_sensors_present & bit


# -- auto-disarm and what the real ArduCopter SITL answers ---------------------


def param_set(name: str, value: float, ptype: int) -> Any:
    return msg_from(
        mavlink2.MAVLink_param_set_message(1, 1, name.encode(), value, ptype)
    )


def run_texts(v: SimVehicle, seconds: float, *, start: float = 0.0) -> list[str]:
    """STATUSTEXTs over ``seconds`` of 0.1 s vehicle-time ticks."""
    out: list[Any] = []
    for k in range(round(seconds * 10)):
        out.extend(v.tick(now_s=start + 0.1 * (k + 1), dt_sim_s=0.1))
    return texts(out)


def test_armed_and_idle_on_the_ground_ardupilot_disarms_after_disarm_delay() -> None:
    """As the real ArduCopter SITL: armed in GUIDED, or armed in AUTO with no
    MISSION_START, it says "Disarming motors" DISARM_DELAY (10 s) later and
    reports itself disarmed (in AUTO then "Mission: 1 Takeoff": its mission
    starts again); DISARM_DELAY 0 turns it off, 3 makes it 3 s."""
    v = vehicle()
    upload(v, mission())
    (delay,) = v.handle(param_read("DISARM_DELAY"), now_s=0)
    assert (delay.param_value, delay.param_type) == (10.0, 6)  # INT32
    for auto in (False, True):
        assert ack_of(v.handle(cmd(176, 1.0, 4.0), now_s=0), 176) == 0  # GUIDED
        assert ack_of(v.handle(cmd(400, 1.0), now_s=0), 400) == 0
        if auto:  # AUTO starts the mission: its first item is announced
            out = v.handle(cmd(176, 1.0, 3.0), now_s=0)
            assert ack_of(out, 176) == 0
            assert texts(out) == ["Mission: 1 Takeoff"]
        assert run_texts(v, 9.8) == []
        assert v._build(0, 0.0).base_mode & 128
        # in AUTO the real one starts its mission again after the disarm
        again = ["Mission: 1 Takeoff"] if auto else []
        assert run_texts(v, 0.4) == ["Disarming motors", *again]
        assert not v._build(0, 0.0).base_mode & 128
    int32 = mavlink2.MAV_PARAM_TYPE_INT32
    v.handle(param_set("DISARM_DELAY", 0.0, int32), now_s=0)
    v.handle(cmd(176, 1.0, 4.0), now_s=0)
    assert ack_of(v.handle(cmd(400, 1.0), now_s=0), 400) == 0
    assert run_texts(v, 60.0) == []
    assert v.state.armed
    assert ack_of(v.handle(cmd(400, 0.0), now_s=0), 400) == 0
    v.handle(param_set("DISARM_DELAY", 3.0, int32), now_s=0)
    assert ack_of(v.handle(cmd(400, 1.0), now_s=0), 400) == 0
    assert run_texts(v, 2.9) == []
    assert run_texts(v, 0.2) == ["Disarming motors"]


def test_px4_disarms_by_com_disarm_prflt() -> None:
    v = vehicle(autopilot="px4")
    (delay,) = v.handle(param_read("COM_DISARM_PRFLT"), now_s=0)
    assert delay.param_value == 10.0
    assert ack_of(v.handle(cmd(400, 1.0), now_s=0), 400) == 0
    assert run_texts(v, 10.2)[-1:] == ["Disarmed by auto preflight disarming"]
    v.handle(param_set("COM_DISARM_PRFLT", -1.0, 9), now_s=0)  # REAL32; < 0: off
    assert ack_of(v.handle(cmd(400, 1.0), now_s=0), 400) == 0
    run_texts(v, 60.0)
    assert v.state.armed


def test_mission_start_while_disarmed_is_accepted_and_it_stays_on_the_ground() -> None:
    """The real ArduCopter SITL accepts MISSION_START disarmed: it switches to
    AUTO, says its first item twice ("Mission: 1 Takeoff": the mode's start,
    then the command's) and does not fly; already in AUTO, it says nothing."""
    v = vehicle()
    upload(v, mission())
    out = v.handle(cmd(300), now_s=0)
    assert ack_of(out, 300) == mavlink2.MAV_RESULT_ACCEPTED
    assert texts(out) == ["Mission: 1 Takeoff", "Mission: 1 Takeoff"]
    again = v.handle(cmd(300), now_s=0)
    assert ack_of(again, 300) == mavlink2.MAV_RESULT_ACCEPTED
    assert texts(again) == []
    assert v._build(0, 0.0).custom_mode == 3
    run_texts(v, 20.0)
    assert v.state.landed
    assert not v.state.armed
    assert v._build(GPI, 0.0).relative_alt == 0


def test_ardupilot_refusals_are_the_real_sitls_results_and_texts() -> None:
    """Measured on ArduCopter 4.7 SITL: a takeoff while disarmed FAILED and a
    set-current past the mission DENIED, both silent; an accepted takeoff
    says nothing; a disarm in the air FAILED, silent; AUTO armed with no
    mission FAILED with "Mode change to AUTO failed: init failed" (disarmed
    it is accepted), as MISSION_START then."""
    v = vehicle()
    assert ack_of(v.handle(cmd(176, 1.0, 4.0), now_s=0), 176) == 0
    out = v.handle(cmd(22, 0, 0, 0, 0, 0, 0, 10.0), now_s=0)
    assert (ack_of(out, 22), texts(out)) == (mavlink2.MAV_RESULT_FAILED, [])
    assert ack_of(v.handle(cmd(400, 1.0), now_s=0), 400) == 0
    out = v.handle(cmd(176, 1.0, 3.0), now_s=0)
    assert ack_of(out, 176) == mavlink2.MAV_RESULT_FAILED
    assert texts(out) == ["Mode change to AUTO failed: init failed"]
    out = v.handle(cmd(300), now_s=0)
    assert ack_of(out, 300) == mavlink2.MAV_RESULT_FAILED
    assert texts(out) == ["Mode change to AUTO failed: init failed"]
    out = v.handle(cmd(22, 0, 0, 0, 0, 0, 0, 10.0), now_s=0)
    assert (ack_of(out, 22), texts(out)) == (mavlink2.MAV_RESULT_ACCEPTED, [])
    run_texts(v, 5.0)
    assert not v.state.landed
    out = v.handle(cmd(400, 0.0), now_s=0)
    assert (ack_of(out, 400), texts(out)) == (mavlink2.MAV_RESULT_FAILED, [])
    assert v.state.armed
    upload(v, mission())
    out = v.handle(cmd(224, 99.0), now_s=0)
    assert (ack_of(out, 224), texts(out)) == (mavlink2.MAV_RESULT_DENIED, [])


def test_with_disarm_delay_2_s_an_ardupilot_never_takes_off_as_the_real_one() -> None:
    """The real ArduCopter SITL with DISARM_DELAY 2: armed, AUTO, MISSION_START
    accepted 1.4 s later, "Disarming motors" at 2 s (its motors wait 2 s after
    arming, ARM_DELAY_MS, and the disarm timer runs meanwhile); at 4 s it
    spools up at 2 s and climbs."""
    for delay, flies in ((2.0, False), (4.0, True)):
        v = vehicle()
        v.handle(
            param_set("DISARM_DELAY", delay, mavlink2.MAV_PARAM_TYPE_INT32), now_s=0
        )
        upload(v, mission())
        assert ack_of(v.handle(cmd(176, 1.0, 4.0), now_s=0), 176) == 0
        assert ack_of(v.handle(cmd(400, 1.0), now_s=0), 400) == 0
        assert ack_of(v.handle(cmd(176, 1.0, 3.0), now_s=0), 176) == 0
        said = run_texts(v, 1.4)
        assert ack_of(v.handle(cmd(300), now_s=1.4), 300) == 0
        said += run_texts(v, 1.5, start=1.4)
        assert v.state.pos_enu[2] == 0.0  # 2.9 s: spooling up, or disarmed
        said += run_texts(v, 3.0, start=2.9)
        assert ("Disarming motors" in said) is not flies
        assert (v.state.pos_enu[2] > 5.0) is flies


def test_a_rearm_after_an_auto_disarm_says_what_the_real_sitl_says() -> None:
    """The gcs's start sequence, an auto-disarm and its re-arm, as the real
    ArduCopter 4.7 SITL's tlog has them: AUTO (armed, on the ground) says
    "Mission: 1 Takeoff", the auto-disarm "Disarming motors" and
    "Mission: 1 Takeoff" again, a MISSION_START disarmed in AUTO nothing;
    armed again, AUTO says it once more and the MISSION_START that takes off
    nothing, and the flight goes on to "Mission: 2 WP"."""
    v = vehicle()
    upload(v, mission())

    def said(*commands: Any) -> list[str]:
        out: list[str] = []
        for c in commands:
            got = v.handle(c, now_s=0)
            assert ack_of(got, int(c.command)) == mavlink2.MAV_RESULT_ACCEPTED
            out += texts(got)
        return out

    guided, arm, auto = cmd(176, 1.0, 4.0), cmd(400, 1.0), cmd(176, 1.0, 3.0)
    assert said(guided, arm, auto) == ["Arming motors", "Mission: 1 Takeoff"]
    assert run_texts(v, 10.2) == ["Disarming motors", "Mission: 1 Takeoff"]
    assert said(cmd(300)) == []
    assert v.state.landed
    assert said(cmd(176, 1.0, 4.0), cmd(400, 1.0), cmd(176, 1.0, 3.0)) == [
        "Arming motors",
        "Mission: 1 Takeoff",
    ]
    assert said(cmd(300)) == []
    assert "Mission: 2 WP" in run_texts(v, 60.0)  # it took off

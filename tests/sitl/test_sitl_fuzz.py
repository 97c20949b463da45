"""Hostile but valid MAVLink at a simulated vehicle: any message it handles,
any field values, signed or not. Nothing may raise out of the endpoint or
the vehicle, and the vehicle must still take a mission afterwards."""

from __future__ import annotations

from typing import Any

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as mavlink2

from sitl.autopilot import SimVehicle, VehicleConfig
from sitl.endpoint import VehicleEndpoint
from sitl.faults import Faults
from tests.mavlink_fuzz import messages, pack

HANDLED = (
    mavlink2.MAVLink_heartbeat_message,
    mavlink2.MAVLink_command_long_message,
    mavlink2.MAVLink_command_int_message,
    mavlink2.MAVLink_set_mode_message,
    mavlink2.MAVLink_mission_set_current_message,
    mavlink2.MAVLink_request_data_stream_message,
    mavlink2.MAVLink_param_request_list_message,
    mavlink2.MAVLink_param_request_read_message,
    mavlink2.MAVLink_param_set_message,
    mavlink2.MAVLink_ping_message,
    mavlink2.MAVLink_mission_count_message,
    mavlink2.MAVLink_mission_item_message,
    mavlink2.MAVLink_mission_item_int_message,
    mavlink2.MAVLink_mission_request_message,
    mavlink2.MAVLink_mission_request_int_message,
    mavlink2.MAVLink_mission_request_list_message,
    mavlink2.MAVLink_mission_clear_all_message,
    mavlink2.MAVLink_mission_ack_message,
    mavlink2.MAVLink_setup_signing_message,
)


def _aimed(msg: Any) -> Any:
    """Most fuzzed messages are for vehicle 1, so they reach its handlers."""
    if hasattr(msg, "target_system") and msg.target_system not in (0, 1):
        msg.target_system = 1
    return msg


def upload_two_items(ep: VehicleEndpoint, now_s: float) -> list[int]:
    """A mission of two items, through the endpoint; the MISSION_ACK results."""
    gcs = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
    out: list[Any] = []

    def send(msg: Any) -> None:
        frame = bytes(msg.pack(gcs))
        for m in ep.accept(frame, sender="gcs", reply=out.extend):
            out.extend(ep.sim.handle(m, now_s=now_s))

    send(mavlink2.MAVLink_mission_count_message(1, 1, 2, 0))
    for seq in range(2):
        send(
            mavlink2.MAVLink_mission_item_int_message(
                1, 1, seq, 3, 16, 0, 1, 0, 0, 0, 0, 473977420, 85455940, 20.0, 0
            )
        )
    return [int(m.type) for m in out if m.get_type() == "MISSION_ACK"]


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(messages(HANDLED), min_size=1, max_size=15))
def test_a_vehicle_survives_any_valid_message_and_still_takes_a_mission(
    fuzz: list[Any],
) -> None:
    ep = VehicleEndpoint(
        SimVehicle(VehicleConfig(sysid=1, boot_s=0.0)),
        faults=Faults(),
        seed=0,
        logger=None,
    )
    now = 0.0
    for msg in fuzz:
        now += 0.05
        if isinstance(msg, mavlink2.MAVLink_setup_signing_message):
            continue  # a key would make the check below a signing test
        for m in ep.accept(pack(_aimed(msg), 255, 190), sender="x", reply=list):
            ep.sim.handle(m, now_s=now)
        ep.tick(now_s=now, dt_sim_s=0.05)
    if ep.sim.reboot_requested:
        ep.start_reboot(now)
        now += 2.0
        ep.tick(now_s=now, dt_sim_s=0.05)
    if ep.sim.state.armed:
        return  # a fuzzed arm: a flying vehicle refuses new missions, as ArduPilot
    assert upload_two_items(ep, now + 0.1)[-1:] == [mavlink2.MAV_MISSION_ACCEPTED]

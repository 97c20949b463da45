"""Hostile traffic at the gcs's own end: random datagrams and random valid
MAVLink (any field values) through the link's decoder and every state
machine that reads messages. None may raise, and none may leave the decoder
in a state that loses the next genuine frame."""

from __future__ import annotations

import math
import socket
import time
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as mavlink2

from gcs.collect import Collector
from gcs.flight import VehicleFlight
from gcs.link import Fleet, UdpLink
from gcs.mission_client import Download, Upload
from gcs.streams import StreamService
from planner.types import MeasurementWaypoint
from tests.gcs.test_mission_client import survey
from tests.mavlink_fuzz import messages, pack

pytestmark = pytest.mark.timeout(120)

# What the gcs reads from a vehicle (and a few it never asked for).
READ = (
    mavlink2.MAVLink_heartbeat_message,
    mavlink2.MAVLink_global_position_int_message,
    mavlink2.MAVLink_named_value_float_message,
    mavlink2.MAVLink_named_value_int_message,
    mavlink2.MAVLink_debug_vect_message,
    mavlink2.MAVLink_mission_current_message,
    mavlink2.MAVLink_mission_item_reached_message,
    mavlink2.MAVLink_mission_request_int_message,
    mavlink2.MAVLink_mission_request_message,
    mavlink2.MAVLink_mission_ack_message,
    mavlink2.MAVLink_mission_count_message,
    mavlink2.MAVLink_mission_item_int_message,
    mavlink2.MAVLink_command_ack_message,
    mavlink2.MAVLink_command_long_message,
    mavlink2.MAVLink_statustext_message,
    mavlink2.MAVLink_sys_status_message,
    mavlink2.MAVLink_extended_sys_state_message,
    mavlink2.MAVLink_home_position_message,
    mavlink2.MAVLink_gps_raw_int_message,
    mavlink2.MAVLink_param_value_message,
    mavlink2.MAVLink_battery_status_message,
    mavlink2.MAVLink_radio_status_message,
)
WP = MeasurementWaypoint(
    sysid=1,
    seq=3,
    target="T1",
    target_index=0,
    anchor=0,
    lat_deg=47.3977,
    lon_deg=8.5456,
    alt_m=30.0,
    hold_s=2.0,
)
HB = pack(mavlink2.MAVLink_heartbeat_message(2, 3, 0, 0, 4, 3))


@settings(
    max_examples=150,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
)
@given(
    st.lists(
        st.one_of(messages(READ), st.binary(max_size=300)), min_size=1, max_size=12
    )
)
def test_random_traffic_raises_nothing_and_loses_no_later_frame(
    traffic: list[Any],
) -> None:
    link = UdpLink()
    try:
        samples: list[Any] = []
        collector = Collector(waypoints={(1, 3): WP}, sink=samples.append)
        flight = VehicleFlight(
            sysid=1, firmware="ardupilot", planned_j=1e5, budget_j=3e5, n_items=6
        )
        flight.start(0.0, resume=False)
        streams = StreamService(only=frozenset({1}))
        upload, download = Upload(1, items=survey(3)), Download(1)
        upload.start(0.0)
        download.start(0.0)
        now = 0.0
        for item in traffic:
            now += 0.1
            data = item if isinstance(item, bytes) else pack(item)
            for rec in link.decode(data, ("127.0.0.1", 9), now):
                collector.on_message(rec.sysid, rec.msg, now)
                flight.handle(rec.msg, now)
                streams.on_message(rec.sysid, rec.msg, now)
                upload.handle(rec.msg, now)
                download.handle(rec.msg, now)
            flight.poll(now)
            collector.flush(now)
            upload.poll(now)
            download.poll(now)
        collector.flush(math.inf, force=True)
        for s in samples:
            assert math.isfinite(s.rssi_dbm)
        # the decoder holds nothing over: the next genuine frame comes through
        got = link.decode(HB, ("127.0.0.1", 9), now)
        assert [r.msg.get_type() for r in got] == ["HEARTBEAT"]
    finally:
        link.close()


def test_a_partial_header_at_a_datagrams_end_does_not_eat_the_next_datagram() -> None:
    link = UdpLink()
    try:
        before = link.bad_frames
        assert link.decode(b"\x00\xfd\x20", ("127.0.0.1", 9), 0.0) == []
        assert link.bad_frames > before
        got = link.decode(HB, ("127.0.0.1", 9), 0.0)
        assert [r.msg.get_type() for r in got] == ["HEARTBEAT"]
    finally:
        link.close()


def test_a_flood_at_the_gcs_port_does_not_silence_a_vehicle() -> None:
    """Over a real socket: random datagrams and frames claiming sysid 1 from
    a stranger's address, at the gcs's port, while the vehicle talks."""
    import random

    rng = random.Random(20261217)
    junk = [rng.randbytes(rng.randrange(1, 280)) for _ in range(200)]
    junk += [bytes([0xFD, rng.randrange(256)]) for _ in range(50)]
    junk += [pack(mavlink2.MAVLink_named_value_float_message(0, b"RSSI1", -1.0))] * 50
    with (
        socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as vehicle,
        socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as stranger,
    ):
        vehicle.bind(("127.0.0.1", 0))
        stranger.bind(("127.0.0.1", 0))
        where = vehicle.getsockname()
        link = UdpLink(remotes=[where])
        me = ("127.0.0.1", link.port)
        with Fleet([link]) as fleet:
            heard = 0
            t_end = time.monotonic() + 3.0
            sent = 0
            while time.monotonic() < t_end and sent < 20:
                for d in junk[sent * 15 : sent * 15 + 15]:
                    stranger.sendto(d, me)
                vehicle.sendto(HB, me)
                sent += 1
                for rec in fleet.poll(0.02):
                    heard += rec.msg.get_type() == "HEARTBEAT" and rec.sysid == 1
            for _ in range(20):
                for rec in fleet.poll(0.02):
                    heard += rec.msg.get_type() == "HEARTBEAT" and rec.sysid == 1
            strangers = fleet.strangers
    assert heard == sent
    assert link.peers[1] == where
    assert strangers > 0

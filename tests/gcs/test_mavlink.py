"""gcs.mavlink: the ids by name, and the builders of what the gcs sends."""

from __future__ import annotations

from typing import Any

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from gcs import mavlink
from planner.types import MissionItem


def test_ids_are_the_dialects() -> None:
    assert mavlink.GCS_COMPID == mavlink2.MAV_COMP_ID_MISSIONPLANNER
    assert mavlink.AUTOPILOT_COMPID == mavlink2.MAV_COMP_ID_AUTOPILOT1
    assert mavlink.GCS_SYSID == 255
    assert mavlink.BROADCAST_SYSID == 0


def _params(m: mavlink2.MAVLink_command_long_message) -> tuple[float, ...]:
    return (m.param1, m.param2, m.param3, m.param4, m.param5, m.param6, m.param7)


def test_command_long_pads_its_params_and_addresses_the_autopilot() -> None:
    m = mavlink.command_long(3, 400, 1.0)
    assert (m.target_system, m.target_component) == (3, mavlink.AUTOPILOT_COMPID)
    assert (m.command, m.confirmation) == (400, 0)
    assert _params(m) == (1.0, 0, 0, 0, 0, 0, 0)
    with pytest.raises(ValueError, match="7 params"):
        mavlink.command_long(3, 400, *range(8))
    with pytest.raises(ValueError, match="4 float params"):
        mavlink.command_int(3, 31010, *range(5))


def test_the_commands_the_gcs_sends() -> None:
    cases = {
        "guided": (mavlink.do_set_mode(2, 4), 176, (1.0, 4.0)),
        "px4 mission": (mavlink.do_set_mode(2, 4, 4), 176, (1.0, 4.0, 4.0)),
        "arm": (mavlink.arm(2), 400, (1.0,)),
        "start": (mavlink.mission_start(2), 300, ()),
        "interval": (mavlink.set_message_interval(2, 33, 0.2), 511, (33.0, 200_000)),
        "once": (mavlink.request_message(2, 242), 512, (242.0,)),
    }
    for name, (msg, command, head) in cases.items():
        assert msg.target_system == 2, name
        assert msg.command == command, name
        params = _params(msg)
        assert params[: len(head)] == pytest.approx(head), name
        assert not any(params[len(head) :]), name


def test_messages_pack_and_decode_on_the_wire() -> None:
    """Every builder's message is complete: it packs, and decodes to itself."""

    class Sink:
        data = b""

        def write(self, b: bytes) -> None:
            Sink.data += bytes(b)

    tx = mavlink2.MAVLink(Sink(), srcSystem=mavlink.GCS_SYSID, srcComponent=190)
    rx = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    item = MissionItem(seq=1, frame=3, command=16, x_e7=1, y_e7=2, z_m=3.0)
    sent = [
        mavlink.heartbeat(),
        mavlink.command_long(1, 400, 1.0),
        mavlink.command_int(1, 31010, x=5, y=6),
        mavlink.request_data_stream(1, 6, 4),
        mavlink.param_request_read(1, "BATT_CAPACITY"),
        mavlink.mission_count(1, 4),
        mavlink.mission_item_int(1, item),
        mavlink.mission_request_list(1),
        mavlink.mission_request_int(1, 2),
        mavlink.mission_ack(1),
        mavlink.mission_clear_all(1),
    ]
    for msg in sent:
        Sink.data = b""
        tx.send(msg)
        (back,) = rx.parse_buffer(Sink.data) or []
        assert back.get_type() == msg.get_type()
        assert (back.get_srcSystem(), back.get_srcComponent()) == (255, 190)
        assert getattr(back, "target_system", 1) == 1
    assert mavlink.heartbeat().type == mavlink2.MAV_TYPE_GCS


def test_text_and_enum_names() -> None:
    assert mavlink.text_of(b"BATT_CAPACITY\x00\x00") == "BATT_CAPACITY"
    assert mavlink.text_of("RSSI4") == "RSSI4"
    text = mavlink2.MAVLink_statustext_message(4, b" PreArm: Need 3D Fix \x00")
    assert mavlink.statustext(text) == "PreArm: Need 3D Fix"
    assert mavlink.enum_name("MAV_RESULT", 4) == "MAV_RESULT_FAILED"
    assert mavlink.enum_name("MAV_RESULT", 99) == "MAV_RESULT 99"


def _chunk(text: bytes, chunk_id: int, seq: int, compid: int = 1) -> Any:
    """A STATUSTEXT as decoded from the wire (chunk fields, source component)."""
    mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=compid)
    msg = mavlink2.MAVLink_statustext_message(4, text, id=chunk_id, chunk_seq=seq)
    return mav.decode(bytearray(msg.pack(mav)))


def test_status_texts_join_the_chunks_of_a_long_text() -> None:
    """ArduPilot's GCS::send_textv (and PX4) send a text over 50 bytes in
    chunks of one id, the last shorter (an empty one after a full chunk)."""
    texts = mavlink.StatusTexts()
    assert texts.feed(_chunk(b" PreArm: Need 3D Fix", 0, 0)) == ["PreArm: Need 3D Fix"]
    first = b"Arming denied: Resolve system health failures firs"
    assert texts.feed(_chunk(first, 7, 0)) == []
    assert texts.feed(_chunk(b"t", 7, 1)) == [first.decode() + "t"]
    hundred = bytes(range(65, 65 + 50)) + b"x" * 50
    assert texts.feed(_chunk(hundred[:50], 8, 0)) == []
    assert texts.feed(_chunk(hundred[50:], 8, 1)) == []
    assert texts.feed(_chunk(b"", 8, 2)) == [hundred.decode()]


def test_status_texts_keep_components_apart_and_give_a_cut_text() -> None:
    texts = mavlink.StatusTexts()
    a, b = b"a" * 50, b"b" * 50
    assert texts.feed(_chunk(a, 1, 0, compid=1)) == []
    assert texts.feed(_chunk(b, 1, 0, compid=100)) == []  # a camera's own text
    assert texts.feed(_chunk(b"!", 1, 1, compid=100)) == ["b" * 50 + "!"]
    # the autopilot's next chunked text begins: the first lost its end
    assert texts.feed(_chunk(b, 2, 0, compid=1)) == ["a" * 50]
    assert texts.feed(_chunk(b"", 2, 1, compid=1)) == ["b" * 50]


def test_status_texts_cut_a_text_that_never_ends() -> None:
    texts = mavlink.StatusTexts()
    out: list[str] = []
    for seq in range(3 * mavlink.MAX_TEXT_CHUNKS):
        out += texts.feed(_chunk(b"z" * 50, 9, seq % 256))
    assert out == ["z" * 50 * mavlink.MAX_TEXT_CHUNKS] * 3


def test_a_global_position_in_units_and_ardupilots_zeros_are_no_estimate() -> None:
    msg = mavlink2.MAVLink_global_position_int_message(
        time_boot_ms=1234,
        lat=473977420,
        lon=85455940,
        alt=588_123,
        relative_alt=100_250,
        vx=300,
        vy=-400,
        vz=0,
        hdg=0,
    )
    g = mavlink.global_position(msg)
    assert (g.time_boot_ms, g.lat_deg, g.lon_deg) == (1234, 47.397742, 8.545594)
    assert (g.alt_m, g.relative_alt_m, g.speed_m_s) == (588.123, 100.25, 5.0)
    assert g.estimated
    zeros = mavlink2.MAVLink_global_position_int_message(0, 0, 0, 0, 0, 0, 0, 0, 0)
    assert not mavlink.global_position(zeros).estimated

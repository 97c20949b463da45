"""gcs.streams.StreamKeeper: asking for telemetry like a real GCS (pure, fake clock)."""

from __future__ import annotations

from typing import Any

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from gcs.streams import StreamKeeper, StreamService, wanted_intervals

SYSID = 4


def from_vehicle(msg: Any, sysid: int = SYSID) -> Any:
    msg._header = mavlink2.MAVLink_header(msg.id, srcSystem=sysid, srcComponent=1)
    return msg


def ack(result: int = 0, command: int = 511) -> Any:
    return from_vehicle(mavlink2.MAVLink_command_ack_message(command, result))


def position(t_ms: int) -> Any:
    return from_vehicle(
        mavlink2.MAVLink_global_position_int_message(t_ms, 0, 0, 0, 0, 0, 0, 0, 0)
    )


def asked(out: list[Any]) -> list[tuple[str, Any, Any]]:
    rows = []
    for m in out:
        if m.get_type() == "COMMAND_LONG":
            rows.append(("interval", int(m.param1), m.param2))
        else:
            rows.append(("stream", m.req_stream_id, m.req_message_rate))
    return rows


def keeper(**kw: Any) -> StreamKeeper:
    return StreamKeeper(
        SYSID, {"GLOBAL_POSITION_INT": 0.2, "BATTERY_STATUS": 1.0}, **kw
    )


def test_one_request_at_a_time_each_after_the_previous_ack() -> None:
    k = keeper()
    out = k.request_all(0.0)
    assert asked(out) == [("interval", 33, 200_000.0)]
    assert all(m.target_system == SYSID for m in out)
    assert k.poll(0.5) == []  # waiting for the ACK
    assert asked(k.handle(ack(), 0.6)) == [("interval", 147, 1_000_000.0)]
    assert k.handle(ack(), 0.7) == []
    assert k.settled


def test_refused_message_falls_back_to_its_data_stream() -> None:
    k = keeper()
    k.request_all(0.0)
    out = k.handle(ack(mavlink2.MAV_RESULT_DENIED), 0.1)
    assert asked(out) == [
        ("stream", mavlink2.MAV_DATA_STREAM_POSITION, 5),
        ("interval", 147, 1_000_000.0),
    ]
    assert k.fallback == {"GLOBAL_POSITION_INT"}
    assert k.refused == {"GLOBAL_POSITION_INT": mavlink2.MAV_RESULT_DENIED}


def test_silence_is_retried_then_falls_back() -> None:
    k = keeper(ack_timeout_s=1.0, retries=2)
    k.request_all(0.0)
    assert asked(k.poll(1.0)) == [("interval", 33, 200_000.0)]
    assert asked(k.poll(2.0)) == [("interval", 33, 200_000.0)]
    out = k.poll(3.0)
    assert asked(out) == [
        ("stream", mavlink2.MAV_DATA_STREAM_POSITION, 5),
        ("interval", 147, 1_000_000.0),
    ]


def test_a_reboot_asks_for_everything_again() -> None:
    """ArduPilot forgets SET_MESSAGE_INTERVAL when it reboots; its
    time_boot_ms running backwards is how a GCS notices."""
    k = keeper()
    k.request_all(0.0)
    k.handle(ack(), 0.1)
    k.handle(ack(), 0.2)
    assert k.handle(position(50_000), 1.0) == []
    assert k.handle(position(50_200), 1.2) == []
    out = k.handle(position(300), 2.0)
    assert asked(out) == [("interval", 33, 200_000.0)]
    assert k.rerequests == 1


def test_a_payload_count_of_an_old_instant_is_no_reboot() -> None:
    """RSSI_N (NAMED_VALUE_INT) and RSSI samples carry the time of the instant
    they count, long past while the vehicle flies a leg: asking every stream
    again for that, once a second per vehicle, flooded the links."""
    k = keeper()
    k.request_all(0.0)
    k.handle(ack(), 0.1)
    k.handle(ack(), 0.2)
    assert k.handle(position(50_000), 1.0) == []
    count = from_vehicle(
        mavlink2.MAVLink_named_value_int_message(
            time_boot_ms=0, name=b"RSSI_N", value=0
        )
    )
    sample = from_vehicle(
        mavlink2.MAVLink_named_value_float_message(
            time_boot_ms=1_000, name=b"RSSI3", value=-70.0
        )
    )
    assert k.handle(count, 1.1) == []
    assert k.handle(sample, 1.2) == []
    assert k.handle(position(50_200), 1.3) == []
    assert k.rerequests == 0


def test_a_stream_that_stops_is_asked_again_and_not_before() -> None:
    k = keeper(stale_after_s=5.0)
    k.request_all(0.0)
    k.handle(ack(), 0.1)
    k.handle(ack(), 0.2)
    for t in range(1, 20):
        k.handle(position(1000 * t), float(t))
        k.handle(
            from_vehicle(
                mavlink2.MAVLink_battery_status_message(
                    0, 0, 0, 0, [0] * 10, -1, -1, -1, 90
                )
            ),
            float(t),
        )
        assert k.poll(float(t)) == []
    # Positions stop at t = 19 (a request lost, a second GCS turned it off...).
    assert k.poll(23.0) == []
    assert asked(k.poll(24.5)) == [("interval", 33, 200_000.0)]


def test_link_restored_asks_again() -> None:
    k = keeper()
    k.request_all(0.0)
    k.handle(ack(), 0.1)
    k.handle(ack(), 0.2)
    assert asked(k.link_restored(30.0)) == [("interval", 33, 200_000.0)]


def test_service_starts_a_keeper_on_the_first_heartbeat_of_planned_vehicles() -> None:
    svc = StreamService(wanted_intervals(10.0), only=frozenset({SYSID}))
    hb = mavlink2.MAVLink_heartbeat_message(2, 3, 0, 0, 3, 3)
    assert svc.on_message(SYSID, position(1), 0.0) == []  # no heartbeat yet
    out = svc.on_message(SYSID, from_vehicle(hb), 0.0)
    assert len(out) == 1
    assert svc.on_message(9, from_vehicle(hb, 9), 0.0) == []  # not planned
    assert svc.keepers[SYSID].intervals_s["GLOBAL_POSITION_INT"] == pytest.approx(0.1)
    assert set(svc.keepers[SYSID].intervals_s) >= {
        "GPS_RAW_INT",
        "SYS_STATUS",
        "BATTERY_STATUS",
        "EXTENDED_SYS_STATE",
        "MISSION_CURRENT",
        "HOME_POSITION",
    }


def test_bad_intervals_are_refused() -> None:
    with pytest.raises(ValueError, match="interval must be > 0"):
        StreamKeeper(SYSID, {"GPS_RAW_INT": 0.0})
    with pytest.raises(ValueError, match="cannot request"):
        StreamKeeper(SYSID, {"ATTITUDE": 1.0})


def test_a_refused_message_is_not_asked_for_again_until_a_reboot() -> None:
    """ArduPilot answers DENIED and "No ap_message for mavlink id" for what it
    cannot send: asking every few seconds would only repeat that."""
    k = keeper(stale_after_s=5.0)
    k.request_all(0.0)
    k.handle(ack(mavlink2.MAV_RESULT_DENIED), 0.1)  # GLOBAL_POSITION_INT
    k.handle(ack(), 0.2)
    battery = mavlink2.MAVLink_battery_status_message(
        0, 0, 0, 0, [0] * 10, -1, -1, -1, 90
    )
    for t in range(1, 30):
        k.handle(from_vehicle(battery), float(t))
        assert k.poll(float(t)) == []
    k.handle(position(50_000), 30.0)
    assert asked(k.handle(position(100), 31.0)) == [("interval", 33, 200_000.0)]


def test_at_a_speedup_a_silent_stream_is_asked_again_on_the_gcs_clock() -> None:
    """A request lost on the way but 'answered' by a duplicated ack of the
    one before (an ack names only the command): at 100 x a 10 s stream of
    vehicle time is 0.1 s of wall time, so 5 s of silence is long enough to
    ask again (5 of its intervals in vehicle seconds would be 50 s)."""
    intervals = {"GLOBAL_POSITION_INT": 2.0, "SYS_STATUS": 10.0}
    k = StreamKeeper(SYSID, intervals, speedup=100.0, stale_after_s=5.0)
    k.request_all(0.0)
    k.handle(ack(), 0.01)  # GLOBAL_POSITION_INT accepted
    k.handle(ack(), 0.02)  # a duplicate: SYS_STATUS's request was lost
    assert k.settled
    for i in range(1, 60):  # positions keep coming, SYS_STATUS never
        t = 0.1 * i
        k.handle(position(2000 * i), t)
        out = k.poll(t)
        if out:
            assert asked(out) == [("interval", 1, 10_000_000.0)]
            assert 5.0 < t < 5.2
            break
    else:
        raise AssertionError("SYS_STATUS was never asked again")
    with pytest.raises(ValueError, match="speedup"):
        StreamKeeper(SYSID, intervals, speedup=0.0)


def test_a_home_position_that_never_comes_is_asked_again() -> None:
    """Its request lost, a duplicated ack seeming to answer it: without
    asking again the gcs waited for a home that never came (preflight failed
    after 60 s under 10 % loss and duplication)."""
    k = StreamKeeper(SYSID, {"GLOBAL_POSITION_INT": 0.2, "HOME_POSITION": 2.0})
    k.request_all(0.0)
    k.handle(ack(), 0.01)
    k.handle(ack(), 0.02)  # the duplicate
    asked_again = []
    for i in range(1, 120):
        t = 0.1 * i
        k.handle(position(100 * i), t)
        asked_again += asked(k.poll(t))
    assert ("interval", 242, 2_000_000.0) in asked_again


def test_at_a_speedup_streams_are_asked_slower_and_a_real_vehicle_gets_the_defaults() -> (
    None
):
    """At most MAX_WALL_HZ wall messages a second per stream: at 100 x a
    1 Hz stream of vehicle time is asked every 10 s; speedup 1 is unchanged."""
    from gcs.streams import DEFAULT_INTERVALS_S, MAX_WALL_HZ

    assert wanted_intervals() == dict(DEFAULT_INTERVALS_S)
    fast = wanted_intervals(speedup=100.0)
    assert all(s >= 100.0 / MAX_WALL_HZ for s in fast.values())
    assert fast["SYS_STATUS"] == pytest.approx(10.0)
    # the caller's position rate is its need: not capped
    assert wanted_intervals(0.5, speedup=100.0)["GLOBAL_POSITION_INT"] == 2.0
    with pytest.raises(ValueError, match="speedup"):
        wanted_intervals(speedup=0.0)

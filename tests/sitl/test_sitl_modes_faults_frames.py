"""Mode numbering, fault lines, and datagram framing."""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from sitl.errors import SitlUsageError
from sitl.faults import REORDER_DELAY_S, FaultLine, FaultSpec, parse_split
from sitl.modes import Mode, custom_mode_of, mode_from_set_mode, mode_name
from sitl.server import split_frames


@pytest.mark.parametrize(
    ("mode", "ardupilot", "px4"),
    [
        (Mode.AUTO, 3, (4 << 16) | (4 << 24)),
        (Mode.GUIDED, 4, (4 << 16) | (3 << 24)),
        (Mode.RTL, 6, (4 << 16) | (5 << 24)),
        (Mode.LAND, 9, (4 << 16) | (6 << 24)),
        (Mode.HOLD, 5, (4 << 16) | (3 << 24)),
        (Mode.MANUAL, 0, 3 << 16),
    ],
)
def test_heartbeat_custom_mode(mode: Mode, ardupilot: int, px4: int) -> None:
    assert custom_mode_of(mode, "ardupilot") == ardupilot
    assert custom_mode_of(mode, "px4") == px4


@pytest.mark.parametrize(
    ("autopilot", "p2", "p3", "mode"),
    [
        # what MAVSDK 4.1 sends (peers.md §2i)
        ("ardupilot", 3.0, 0.0, Mode.AUTO),
        ("ardupilot", 4.0, 0.0, Mode.GUIDED),
        ("ardupilot", 6.0, 0.0, Mode.RTL),
        ("ardupilot", 9.0, float("nan"), Mode.LAND),
        ("px4", 4.0, 4.0, Mode.AUTO),
        ("px4", 4.0, 5.0, Mode.RTL),
        ("px4", 4.0, 6.0, Mode.LAND),
        ("px4", 4.0, 2.0, Mode.TAKEOFF),
        ("px4", float((4 << 16) | (4 << 24)), float("nan"), Mode.AUTO),
        ("ardupilot", 99.0, 0.0, None),
        ("px4", 4.0, 42.0, None),
        ("px4", float("nan"), 0.0, None),
    ],
)
def test_set_mode_decoding(
    autopilot: str, p2: float, p3: float, mode: Mode | None
) -> None:
    assert mode_from_set_mode(autopilot, p2, p3) is mode  # type: ignore[arg-type]


def test_mode_names() -> None:
    assert mode_name(Mode.AUTO, "ardupilot") == "AUTO"
    assert mode_name(Mode.AUTO, "px4") == "AUTO.MISSION"


def test_parse_split() -> None:
    assert parse_split("20", flag="--loss") == (20.0, 20.0)
    assert parse_split("in:20,out:5", flag="--loss") == (20.0, 5.0)
    assert parse_split("out:3", flag="--loss") == (0.0, 3.0)
    with pytest.raises(SitlUsageError, match="--loss"):
        parse_split("up:3", flag="--loss")
    with pytest.raises(SitlUsageError):
        FaultSpec(loss_pct=101.0)


def test_fault_rates_are_seeded_and_close_to_spec() -> None:
    spec = FaultSpec(loss_pct=20.0, duplicate_pct=5.0, corrupt_pct=10.0)
    a = FaultLine(spec, seed=1)
    b = FaultLine(spec, seed=1)
    data = bytes(range(40))
    out_a = [a.push(data, now_s=0.0) for _ in range(5000)]
    out_b = [b.push(data, now_s=0.0) for _ in range(5000)]
    assert out_a == out_b
    assert a.counts["lost"] == pytest.approx(1000, rel=0.1)
    assert a.counts["duplicated"] == pytest.approx(0.05 * 4000, rel=0.2)
    corrupted = sum(1 for o in out_a for _, d in o if d != data)
    assert corrupted == a.counts["corrupted"] > 0


def test_latency_and_reorder_delay() -> None:
    line = FaultLine(FaultSpec(latency_ms=50.0, reorder_pct=100.0), seed=0)
    ((release, data),) = line.push(b"x", now_s=10.0)
    assert release == pytest.approx(10.0 + 0.05 + REORDER_DELAY_S)
    assert data == b"x"
    assert not FaultSpec().active


def frame(msg: object) -> bytes:
    mav = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
    return bytes(msg.pack(mav))  # type: ignore[attr-defined]


HB = mavlink2.MAVLink_heartbeat_message(
    type=6, autopilot=8, base_mode=0, custom_mode=0, system_status=0, mavlink_version=3
)


def test_split_frames() -> None:
    f = frame(HB)
    assert split_frames(f).frames == (f,)
    two = split_frames(b"\x00\x01" + f + f)
    assert two.frames == (f, f)
    assert two.garbage_bytes == 2
    cut = split_frames(f + f[:-3])
    assert cut.frames == (f,)
    assert cut.truncated
    assert split_frames(b"").frames == ()
    assert split_frames(b"\xfd").truncated
    v1 = bytes([0xFE, 9]) + bytes(4 + 9 + 2)
    assert split_frames(v1).frames == (v1,)

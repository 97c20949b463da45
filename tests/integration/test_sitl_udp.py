"""The simulator over real loopback UDP, with pymavlink's dialect as the client."""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from planner.geo import LocalFrame
from planner.types import MissionItem
from sitl.autopilot import DEFAULT_HOME, VehicleConfig
from sitl.server import ServerConfig
from tests.sitl_harness import (
    TELEMETRY_HZ,
    MavClient,
    SimProcess,
    free_port_block,
    read_back,
    running_simulator,
    same_items,
)

pytestmark = [pytest.mark.integration, pytest.mark.timeout(60)]

FRAME = LocalFrame(DEFAULT_HOME)


def survey(n_wps: int = 3, hold: float = 1.0, home: bool = True) -> list[MissionItem]:
    items: list[MissionItem] = []
    if home:
        items.append(
            MissionItem(
                seq=0, frame=0, command=16, x_e7=473977420, y_e7=85455940, z_m=488.0
            )
        )
    items.append(MissionItem(seq=len(items), frame=3, command=22, z_m=30.0))
    for k in range(n_wps):
        lat, lon, _ = FRAME.to_geodetic([40.0 * k, 60.0 + 20.0 * k, 0.0])
        items.append(
            MissionItem(
                seq=len(items),
                frame=3,
                command=16,
                param1=hold,
                x_e7=round(lat * 1e7),
                y_e7=round(lon * 1e7),
                z_m=30.0,
            )
        )
    items.append(MissionItem(seq=len(items), frame=3, command=20))
    return items


def config(n: int, **kw: object) -> ServerConfig:
    """``n`` vehicles, ready at once (``boot_s`` 0): these tests are about the
    link; test_sitl_signing_rssi.py goes through the boot window."""
    autopilot = kw.pop("autopilot", "ardupilot")
    boot_s = kw.pop("boot_s", 0.0)
    vehicles = tuple(
        VehicleConfig(sysid=i + 1, autopilot=autopilot, boot_s=boot_s)  # type: ignore[arg-type]
        for i in range(n)
    )
    return ServerConfig(vehicles=vehicles, **kw)  # type: ignore[arg-type]


def test_process_binds_consecutive_ports_and_stops_on_sigint() -> None:
    base = free_port_block(3)
    with SimProcess(["--vehicles", "3", "--base-port", str(base)]) as sim:
        assert sim.ports == {1: base, 2: base + 1, 3: base + 2}
        with MavClient(remote=("127.0.0.1", base + 2)) as c:
            c.heartbeat()
            assert c.wait_for("HEARTBEAT", sysid=3, timeout_s=5) is not None
        assert sim.stop(sig=signal.SIGINT) == 0
    assert sim.stopped is not None
    assert sim.stopped["event"] == "stopped"
    assert set(sim.stopped["vehicles"]) == {"1", "2", "3"}


def test_upload_download_fly_and_streams() -> None:
    with running_simulator(config(3, base_port=0, speedup=40.0)) as sim:
        clients = {s: MavClient(remote=("127.0.0.1", p)) for s, p in sim.ports.items()}
        try:
            for s, c in clients.items():
                c.heartbeat()
                hb = c.wait_for("HEARTBEAT", sysid=s, timeout_s=3)
                assert hb is not None
                assert hb.get_srcComponent() == 1
                assert hb.type == mavlink2.MAV_TYPE_QUADROTOR
                assert hb.autopilot == mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA
            c2 = clients[2]
            items = survey()
            assert c2.upload(2, items) == mavlink2.MAV_MISSION_ACCEPTED
            got = c2.download(2)
            assert got is not None
            assert same_items(
                got[1:], read_back(items)[1:]
            )  # seq 0 is home on ArduPilot
            assert (got[0].x_e7, got[0].y_e7) == (473977420, 85455940)
            for s in (1, 3):  # isolation: the others still only have home
                other = clients[s].download(s)
                assert other is not None
                assert len(other) == 1
            # only HEARTBEAT until asked (ArduPilot); then the streams asked
            # for, on the vehicle's clock, measured over ~2 s of wall time
            c2.drain()
            early = c2.poll(0.5)
            assert {m.get_type() for m in early if m.get_srcSystem() == 2} <= {
                "HEARTBEAT"
            }
            assert set(c2.request_streams(2).values()) == {0}
            c2.drain()
            t0 = time.monotonic()
            ticks0 = sim.ticks
            seen: dict[str, int] = {}
            boot_ms: list[int] = []
            while time.monotonic() - t0 < 2.0:
                for m in c2.poll(0.1):
                    if m.get_srcSystem() == 2:
                        seen[m.get_type()] = seen.get(m.get_type(), 0) + 1
                        if m.get_type() == "GLOBAL_POSITION_INT":
                            boot_ms.append(m.time_boot_ms)
            ticks = sim.ticks - ticks0
            span_s = (boot_ms[-1] - boot_ms[0]) / 1000.0  # vehicle seconds
            assert span_s > 2.0 * 40 * 0.5  # the vehicle's clock runs ~40x
            # 5 Hz of vehicle time is more than one per tick (>= 0.8 s
            # simulated each at speedup 40): several per tick, still 5 Hz
            assert ticks > 0
            assert abs(seen["GLOBAL_POSITION_INT"] - 5.0 * span_s) <= 3
            # Slower streams at their rate of vehicle time: never more, and no
            # less unless a late tick (a catch-up of up to 10 ticks, 8
            # simulated seconds here) covered several due times.
            rates = {"HEARTBEAT": 1.0}
            rates.update(
                (mavlink2.mavlink_map[i].msgname, hz)
                for i, hz in TELEMETRY_HZ.items()
                if i != mavlink2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT
            )
            for kind, hz in rates.items():
                n = seen.get(kind, 0)
                due = hz * span_s
                assert 0.75 * min(due, ticks) - 1 <= n <= due + 2, (kind, hz, seen)
            assert c2.command(2, 512, 242.0) == 0
            assert c2.wait_for("HOME_POSITION", sysid=2, timeout_s=2) is not None
            # fly: arm, AUTO, watch it reach every item and land
            assert c2.command(2, 400, 1.0) == 0
            assert c2.command(2, 176, 1.0, 3.0) == 0
            assert c2.command(2, 300) == 0  # ArduCopter takes off on MISSION_START
            reached: list[int] = []
            deadline = time.monotonic() + 20
            landed = False
            while time.monotonic() < deadline and not landed:
                for m in c2.poll(0.1):
                    if m.get_srcSystem() != 2:
                        continue
                    if m.get_type() == "MISSION_ITEM_REACHED" and m.seq not in reached:
                        reached.append(m.seq)
                    if (
                        m.get_type() == "EXTENDED_SYS_STATE"
                        and reached
                        and m.landed_state == 1
                    ):
                        landed = True
            assert reached == list(range(1, len(items)))
            assert landed
            gps = c2.wait_for("GPS_RAW_INT", sysid=2, timeout_s=2)
            assert gps is not None
            assert gps.fix_type == 3
        finally:
            for c in clients.values():
                c.close()
        energy = {e.sysid: e for e in sim.energy()}
    assert energy[2].energy_used_j > 0
    assert energy[1].energy_used_j == 0


def test_push_mode_one_shared_gcs_port_isolates_vehicles() -> None:
    with MavClient() as gcs:
        args = [
            "--vehicles",
            "3",
            "--base-port",
            "0",
            "--gcs",
            f"udp:127.0.0.1:{gcs.port}",
            "--boot-s",
            "0",  # about routing, not the boot window
        ]
        with SimProcess(args) as sim:
            deadline = time.monotonic() + 10
            while len(gcs.peers) < 3 and time.monotonic() < deadline:
                gcs.poll(0.1)
            assert set(gcs.peers) == {1, 2, 3}
            assert {p for _, p in gcs.peers.values()} == set(sim.ports.values())
            # MAVSDK sends every message to every remote: do the same for the COUNT.
            items = survey(2)
            count = mavlink2.MAVLink_mission_count_message(
                target_system=2, target_component=1, count=len(items), mission_type=0
            )
            for addr in list(gcs.peers.values()):
                gcs.send(count, to=addr)
            assert gcs.upload(2, items) == 0
            for s in (1, 3):
                got = gcs.download(s)
                assert got is not None, s
                assert len(got) == 1, s
            got2 = gcs.download(2)
            assert got2 is not None
            assert same_items(got2[1:], read_back(items)[1:])
            assert sim.stop(sig=signal.SIGTERM) == 0
        assert sim.stopped is not None
        assert sim.stopped["vehicles"]["1"]["not_for_us"] >= 1


def test_px4_numbering_over_udp() -> None:
    cfg = config(1, base_port=0, autopilot="px4")
    with (
        running_simulator(cfg) as sim,
        MavClient(remote=("127.0.0.1", sim.ports[1])) as c,
    ):
        c.heartbeat()
        hb = c.wait_for("HEARTBEAT", sysid=1, timeout_s=3)
        assert hb is not None
        assert hb.autopilot == mavlink2.MAV_AUTOPILOT_PX4
        items = survey(1, home=False)
        assert c.upload(1, items) == 0
        got = c.download(1)
        assert got is not None
        assert same_items(got, read_back(items, "px4"))
        assert c.command(1, 400, 1.0) == 0
        assert c.command(1, 176, 1.0, 4.0, 4.0) == 0  # AUTO.MISSION as MAVSDK sends it
        hb = c.wait_for(
            "HEARTBEAT", sysid=1, timeout_s=3, where=lambda m: m.base_mode & 128
        )
        assert hb is not None
        assert hb.custom_mode == (4 << 16) | (4 << 24)
        assert c.wait_for("MISSION_ITEM_REACHED", sysid=1, timeout_s=5) is not None


def test_bad_flags_exit_2() -> None:
    import subprocess
    import sys

    proc = subprocess.run(
        [sys.executable, "-m", "sitl", "--base-port", "0", "--gcs", "tcp:x"],
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert proc.returncode == 2
    assert "sitl: error: --gcs 'tcp:x': expected udp:HOST:PORT" in proc.stderr


def test_two_gcs_at_once_and_the_last_sender_keeps_the_link() -> None:
    with (
        running_simulator(config(1, base_port=0)) as sim,
        MavClient(remote=("127.0.0.1", sim.ports[1])) as a,
        MavClient(remote=("127.0.0.1", sim.ports[1])) as b,
    ):
        a.heartbeat()
        b.heartbeat()
        assert a.wait_for("HEARTBEAT", sysid=1, timeout_s=3) is not None
        assert b.wait_for("HEARTBEAT", sysid=1, timeout_s=3) is not None
        assert a.request_streams(1, {33: 5.0}) == {33: 0}  # a asks for positions
        assert b.upload(1, survey(1)) == 0  # b's transfer does not cut a off
        a.drain()
        assert a.wait_for("GLOBAL_POSITION_INT", sysid=1, timeout_s=2) is not None


def test_gcs_sitl_ends_its_child_on_sigterm() -> None:
    with SimProcess(
        ["--vehicles", "2", "--base-port", "0"], launcher=("-m", "gcs", "sitl")
    ) as sim:
        assert len(sim.ports) == 2
        assert sim.stop(sig=signal.SIGTERM) == 0
    assert sim.stopped is not None
    assert sim.stopped["event"] == "stopped"


def test_gcs_sitl_names_a_simulator_killed_under_it_and_exits_1() -> None:
    """A simulator child killed by someone else's SIGKILL: exit 1 and the
    signal named, not Popen's -9 turned into exit status 247."""
    with SimProcess(
        ["--vehicles", "1", "--base-port", "0"], launcher=("-m", "gcs", "sitl")
    ) as sim:
        children = Path(f"/proc/{sim.pid}/task/{sim.pid}/children").read_text()
        (child,) = (int(c) for c in children.split())
        os.kill(child, signal.SIGKILL)
        assert sim.proc.wait(timeout=20) == 1
        err = sim.stderr_text()
    assert f"gcs sitl: the simulator (pid {child}) was killed by SIGKILL" in err


def test_taken_port_is_a_clear_error() -> None:
    import socket

    from sitl.errors import PortInUseError
    from sitl.server import Simulator

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as taken:
        taken.bind(("127.0.0.1", 0))
        port = taken.getsockname()[1]
        with pytest.raises(PortInUseError, match=f"127.0.0.1:{port} for sysid 1"):
            Simulator(config(2, base_port=port))

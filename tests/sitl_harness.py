"""Start a simulator and talk to it: for tests, benchmarks and demos.

- :class:`SimProcess` runs ``python -m sitl`` as a child process, reads its
  ``ready`` line for the ports, and stops it by PID (SIGINT, then SIGKILL).
- :func:`running_simulator` runs a :class:`~sitl.server.Simulator` on a thread
  of the current process.
- :class:`MavClient` is a small MAVLink 2 GCS over one UDP socket, built on
  pymavlink's generated dialect (its own ``MAVLink`` object, no mavutil
  globals), with a retrying mission upload/download client.

This is test tooling, not the project's ground station (that is ``gcs``):
it lives in ``tests``, where gcs and sitl may meet, and ships in no package.
``scripts/bench_sitl.py`` uses it too (scripts run from a checkout).
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import random
import select
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import IO, Any

from pymavlink.dialects.v20 import common as mavlink2

from planner.types import MissionItem
from sitl.endpoint import FrameCapture
from sitl.mission_server import item_from_message, item_message
from sitl.server import ServerConfig, Simulator, split_frames
from sitl.storage import ardupilot_stored, px4_stored

MAX_DATAGRAMS_PER_POLL = 2000

TELEMETRY_HZ: dict[int, float] = {
    mavlink2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 5.0,
    mavlink2.MAVLINK_MSG_ID_GPS_RAW_INT: 2.0,
    mavlink2.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    mavlink2.MAVLINK_MSG_ID_BATTERY_STATUS: 1.0,
    mavlink2.MAVLINK_MSG_ID_MISSION_CURRENT: 1.0,
    mavlink2.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0,
    mavlink2.MAVLINK_MSG_ID_HOME_POSITION: 0.2,
}
"""What the tests and benchmarks ask a vehicle to stream (an ArduPilot sends
only HEARTBEAT until asked)."""

__all__ = [
    "TELEMETRY_HZ",
    "MavClient",
    "SimProcess",
    "free_port_block",
    "gcs_killed_when",
    "read_back",
    "running_simulator",
    "same_items",
]


class SimProcess:
    """``python -m sitl ARGS`` as a child process."""

    def __init__(
        self,
        args: Sequence[str],
        *,
        python: str = sys.executable,
        ready_timeout_s: float = 30.0,
        cwd: str | Path | None = None,
        launcher: Sequence[str] = ("-m", "sitl"),
    ) -> None:
        """``launcher`` ``("-m", "gcs", "sitl")`` starts it through ``gcs sitl``."""
        self.args = list(args)
        self._stderr: IO[bytes] = tempfile.TemporaryFile()  # noqa: SIM115
        self.proc = subprocess.Popen(
            [python, *launcher, *self.args],
            stdout=subprocess.PIPE,
            stderr=self._stderr,
            cwd=cwd,
        )
        self._buf = b""
        self.ready: dict[str, Any] = {}
        self.stopped: dict[str, Any] | None = None
        try:
            line = self._read_line(ready_timeout_s)
            if line is None:
                raise RuntimeError(f"sitl did not start: {self.stderr_text()}")
            self.ready = json.loads(line)
        except BaseException:
            self.kill()
            self._close_files()  # a failed start leaves no open pipe behind
            raise

    @property
    def pid(self) -> int:
        return self.proc.pid

    @property
    def ports(self) -> dict[int, int]:
        return {int(v["sysid"]): int(v["port"]) for v in self.ready["vehicles"]}

    def _read_line(self, timeout_s: float) -> str | None:
        assert self.proc.stdout is not None
        fd = self.proc.stdout.fileno()
        deadline = time.monotonic() + timeout_s
        while b"\n" not in self._buf:
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            ready, _, _ = select.select([fd], [], [], left)
            if not ready:
                continue
            chunk = os.read(fd, 65536)
            if not chunk:
                return None
            self._buf += chunk
        line, _, self._buf = self._buf.partition(b"\n")
        return line.decode()

    def stderr_text(self) -> str:
        self._stderr.seek(0)
        return self._stderr.read().decode(errors="replace")

    def stop(self, *, sig: int = signal.SIGINT, timeout_s: float = 10.0) -> int:
        """Signal the child by PID, wait, and read its ``stopped`` line."""
        if self.proc.poll() is None:
            os.kill(self.proc.pid, sig)
        deadline = time.monotonic() + timeout_s
        while self.stopped is None:
            line = self._read_line(max(0.0, deadline - time.monotonic()))
            if line is None:
                break
            doc = json.loads(line)
            if doc.get("event") == "stopped":
                self.stopped = doc
        try:
            return self.proc.wait(timeout=max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            self.kill()
            return self.proc.wait(timeout=5)

    def kill(self) -> None:
        if self.proc.poll() is None:
            os.kill(self.proc.pid, signal.SIGKILL)
            self.proc.wait(timeout=5)

    def close(self) -> None:
        try:
            if self.proc.poll() is None:
                self.stop()
        finally:
            self.kill()
            self._close_files()

    def _close_files(self) -> None:
        if self.proc.stdout is not None:
            self.proc.stdout.close()
        self._stderr.close()

    def __enter__(self) -> SimProcess:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


@contextlib.contextmanager
def running_simulator(config: ServerConfig) -> Iterator[Simulator]:
    """A :class:`Simulator` serving on a background thread until the block ends."""
    stop = threading.Event()
    sim = Simulator(config)
    thread = threading.Thread(target=sim.run, args=(stop.is_set,), daemon=True)
    thread.start()
    try:
        yield sim
    finally:
        stop.set()
        thread.join(timeout=10)
        sim.close()


class MavClient:
    """A minimal GCS on one UDP socket (sysid 255, compid 190 by default)."""

    def __init__(
        self,
        *,
        remote: tuple[str, int] | None = None,
        bind: tuple[str, int] = ("127.0.0.1", 0),
        sysid: int = 255,
        compid: int = 190,
        signing_key: bytes | None = None,
    ) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(bind)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        self.remote = remote
        self._capture = FrameCapture()
        self.mav = mavlink2.MAVLink(self._capture, srcSystem=sysid, srcComponent=compid)
        self.sysid, self.compid = sysid, compid
        self.peers: dict[int, tuple[str, int]] = {}  # vehicle sysid -> address
        self.inbox: list[Any] = []
        self.upload_attempts = 0
        if signing_key is not None:
            self.mav.signing.secret_key = signing_key
            self.mav.signing.sign_outgoing = True
            self.mav.signing.link_id = 1
            self.mav.signing.timestamp = int((time.time() - 1_420_070_400) * 100_000)

    @property
    def port(self) -> int:
        return int(self.sock.getsockname()[1])

    def close(self) -> None:
        self.sock.close()

    def __enter__(self) -> MavClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- raw I/O -------------------------------------------------------------

    def pack(self, msg: Any) -> bytes:
        self.mav.send(msg)
        frames, self._capture.frames = self._capture.frames, []
        return b"".join(frames)

    def send(self, msg: Any, *, to: int | tuple[str, int] | None = None) -> None:
        """Send to vehicle sysid ``to`` (its last known address), an address, or
        the default remote."""
        if isinstance(to, int):
            addr = self.peers.get(to, self.remote)
        else:
            addr = to if to is not None else self.remote
        if addr is None:
            raise RuntimeError("no address to send to yet")
        self.sock.sendto(self.pack(msg), addr)

    def send_raw(self, data: bytes, addr: tuple[str, int] | None = None) -> None:
        target = addr if addr is not None else self.remote
        assert target is not None
        self.sock.sendto(data, target)

    def poll(self, timeout_s: float) -> list[Any]:
        """Receive whatever arrives within ``timeout_s`` (at least one select)."""
        out: list[Any] = []
        deadline = time.monotonic() + timeout_s
        for _ in range(MAX_DATAGRAMS_PER_POLL):
            left = 0.0 if out else max(0.0, deadline - time.monotonic())
            ready, _, _ = select.select([self.sock], [], [], left)
            if not ready:
                break
            data, addr = self.sock.recvfrom(65535)
            for frame in split_frames(data).frames:
                try:
                    msg = self.mav.decode(bytearray(frame))
                except mavlink2.MAVError:
                    continue
                self.peers[msg.get_srcSystem()] = addr
                out.append(msg)
        self.inbox.extend(out)
        return out

    def wait_for(
        self,
        types: str | Sequence[str],
        *,
        sysid: int | None = None,
        timeout_s: float = 3.0,
        where: Callable[[Any], bool] | None = None,
    ) -> Any:
        """The first (queued or new) message of ``types`` from ``sysid``; None on
        timeout."""
        names = {types} if isinstance(types, str) else set(types)

        def ok(m: Any) -> bool:
            return (
                m.get_type() in names
                and (sysid is None or m.get_srcSystem() == sysid)
                and (where is None or bool(where(m)))
            )

        for i, m in enumerate(self.inbox):
            if ok(m):
                del self.inbox[i]
                return m
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            for m in self.poll(min(0.05, max(0.0, deadline - time.monotonic()))):
                if ok(m):
                    self.inbox.remove(m)
                    return m
        return None

    def drain(self) -> None:
        self.poll(0.0)
        self.inbox.clear()

    # -- mission protocol (client side, retrying) ----------------------------

    def upload(
        self,
        sysid: int,
        items: Sequence[MissionItem],
        *,
        mission_type: int = 0,
        timeout_s: float = 10.0,
        retry_s: float = 0.5,
        retry_no_space: bool = False,
    ) -> int:
        """Upload ``items``; returns the MISSION_ACK result (-1 on timeout).

        With ``retry_no_space`` a NO_SPACE answer (an ArduPilot in its boot
        window: "Only 0 items are supported") starts the upload again every
        ``retry_s`` until ``timeout_s``; :attr:`upload_attempts` counts the
        MISSION_COUNTs that started one."""
        self.drain()
        count = mavlink2.MAVLink_mission_count_message(
            target_system=sysid,
            target_component=1,
            count=len(items),
            mission_type=mission_type,
        )
        self.send(count, to=sysid)
        self.upload_attempts = 1
        deadline = time.monotonic() + timeout_s
        last_send = time.monotonic()
        requested = False
        result = -1
        while time.monotonic() < deadline:
            for m in self.poll(0.05):
                if m.get_srcSystem() != sysid:
                    continue
                kind = m.get_type()
                if kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
                    if m.mission_type != mission_type or m.seq >= len(items):
                        continue
                    requested = True
                    self.send(
                        item_message(
                            items[m.seq], target=(sysid, 1), mission_type=mission_type
                        ),
                        to=sysid,
                    )
                    last_send = time.monotonic()
                elif kind == "MISSION_ACK" and m.mission_type == mission_type:
                    result = int(m.type)
                    if not (
                        retry_no_space
                        and result == mavlink2.MAV_MISSION_NO_SPACE
                        and not requested
                    ):
                        return result
                    # busy booting: wait, then ask again
                    last_send = time.monotonic()
                    requested = False
                    self.upload_attempts += 1
                    retry_at = last_send + retry_s
                    while time.monotonic() < min(retry_at, deadline):
                        self.poll(0.05)
                    self.send(count, to=sysid)
                    last_send = time.monotonic()
                    break
            if not requested and time.monotonic() - last_send >= retry_s:
                self.send(count, to=sysid)
                last_send = time.monotonic()
        return result

    def download(
        self,
        sysid: int,
        *,
        mission_type: int = 0,
        timeout_s: float = 10.0,
        retry_s: float = 0.25,
    ) -> list[MissionItem] | None:
        """Download the mission; None on timeout or refusal."""
        self.drain()
        req_list = mavlink2.MAVLink_mission_request_list_message(
            target_system=sysid, target_component=1, mission_type=mission_type
        )
        deadline = time.monotonic() + timeout_s
        count: int | None = None
        items: dict[int, MissionItem] = {}
        last_send = 0.0
        while time.monotonic() < deadline:
            if count is None and time.monotonic() - last_send >= retry_s:
                self.send(req_list, to=sysid)
                last_send = time.monotonic()
            elif count is not None:
                if len(items) == count:
                    self.send(
                        mavlink2.MAVLink_mission_ack_message(
                            target_system=sysid,
                            target_component=1,
                            type=0,
                            mission_type=mission_type,
                        ),
                        to=sysid,
                    )
                    return [items[i] for i in range(count)]
                if time.monotonic() - last_send >= retry_s:
                    self.send(
                        mavlink2.MAVLink_mission_request_int_message(
                            target_system=sysid,
                            target_component=1,
                            seq=len(items),
                            mission_type=mission_type,
                        ),
                        to=sysid,
                    )
                    last_send = time.monotonic()
            for m in self.poll(0.02):
                if m.get_srcSystem() != sysid:
                    continue
                kind = m.get_type()
                if kind == "MISSION_COUNT" and m.mission_type == mission_type:
                    if count is None:
                        count = int(m.count)
                        last_send = 0.0
                elif kind == "MISSION_ITEM_INT" and m.mission_type == mission_type:
                    if count is not None and m.seq == len(items):
                        items[m.seq] = item_from_message(m, int(m.mission_type))
                        last_send = 0.0
                elif (
                    kind == "MISSION_ACK"
                    and m.mission_type == mission_type
                    and m.type != 0
                ):
                    return None
        return None

    def command(
        self,
        sysid: int,
        command: int,
        *params: float,
        timeout_s: float = 3.0,
        retry_s: float = 0.5,
    ) -> int:
        """COMMAND_LONG with retries; the COMMAND_ACK result (-1 on timeout)."""
        p = [*params, *([0.0] * (7 - len(params)))]
        msg = mavlink2.MAVLink_command_long_message(
            target_system=sysid,
            target_component=1,
            command=command,
            confirmation=0,
            param1=p[0],
            param2=p[1],
            param3=p[2],
            param4=p[3],
            param5=p[4],
            param6=p[5],
            param7=p[6],
        )
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            self.send(msg, to=sysid)
            ack = self.wait_for(
                "COMMAND_ACK",
                sysid=sysid,
                timeout_s=min(retry_s, max(0.0, deadline - time.monotonic())),
                where=lambda m: m.command == command,
            )
            if ack is not None:
                return int(ack.result)
        return -1

    def request_streams(
        self,
        sysid: int,
        rates_hz: dict[int, float] | None = None,
        *,
        timeout_s: float = 3.0,
    ) -> dict[int, int]:
        """SET_MESSAGE_INTERVAL per message (as MAVSDK and QGC do); the COMMAND_ACK
        result per message id (-1: no ack). ``rates_hz`` defaults to
        :data:`TELEMETRY_HZ`; a rate <= 0 turns that message off."""
        results = {}
        for msg_id, hz in (TELEMETRY_HZ if rates_hz is None else rates_hz).items():
            interval_us = 1e6 / hz if hz > 0 else -1.0
            results[msg_id] = self.command(
                sysid,
                mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL,
                float(msg_id),
                interval_us,
                timeout_s=timeout_s,
            )
        return results

    def wait_ready(self, sysid: int, *, timeout_s: float = 30.0) -> bool:
        """Poll GPS_RAW_INT (REQUEST_MESSAGE) until a 3D fix: the boot window is
        over, so the vehicle takes a mission and has a home."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            self.command(
                sysid,
                mavlink2.MAV_CMD_REQUEST_MESSAGE,
                float(mavlink2.MAVLINK_MSG_ID_GPS_RAW_INT),
                timeout_s=1.0,
            )
            # Any report with a fix: a streaming vehicle queues many older
            # ones without, which one at a time would outlast the timeout.
            gps = self.wait_for(
                "GPS_RAW_INT",
                sysid=sysid,
                timeout_s=0.5,
                where=lambda m: int(m.fix_type) >= 3,
            )
            if gps is not None:
                return True
        return False

    def heartbeat(self, to: int | tuple[str, int] | None = None) -> None:
        self.send(
            mavlink2.MAVLink_heartbeat_message(
                type=mavlink2.MAV_TYPE_GCS,
                autopilot=mavlink2.MAV_AUTOPILOT_INVALID,
                base_mode=0,
                custom_mode=0,
                system_status=0,
                mavlink_version=3,
            ),
            to=to,
        )


def gcs_killed_when(
    argv: Sequence[str],
    path: Path,
    min_bytes: int,
    *,
    cwd: Path,
    timeout_s: float = 30.0,
) -> None:
    """A gcs that dies mid-flight: ``python -m gcs ARGV``, ended by its PID
    with SIGKILL once ``path`` holds more than ``min_bytes`` (or after
    ``timeout_s``), and reaped."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "gcs", *argv],
        cwd=cwd,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if path.exists() and path.stat().st_size > min_bytes:
                break
            time.sleep(0.05)
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)


def read_back(
    items: Sequence[MissionItem], autopilot: str = "ardupilot"
) -> list[MissionItem]:
    """What a vehicle returns on a download of ``items`` (:mod:`sitl.storage`:
    it keeps its own record of each item, not the MISSION_ITEM_INT)."""
    stored = ardupilot_stored if autopilot == "ardupilot" else px4_stored
    out: list[MissionItem] = []
    for it in items:
        kept = stored(it)
        if isinstance(kept, int):
            raise ValueError(f"item {it.seq} would be refused: MAV_MISSION {kept}")
        out.append(kept)
    return out


def same_items(a: Sequence[MissionItem], b: Sequence[MissionItem]) -> bool:
    """Equal field by field, ignoring ``current`` and treating NaN == NaN."""

    def key(it: MissionItem) -> tuple[Any, ...]:
        return tuple(
            "nan" if isinstance(v, float) and math.isnan(v) else v
            for v in (
                it.seq,
                it.frame,
                it.command,
                it.autocontinue,
                it.param1,
                it.param2,
                it.param3,
                it.param4,
                it.x_e7,
                it.y_e7,
                it.z_m,
            )
        )

    return len(a) == len(b) and all(key(x) == key(y) for x, y in zip(a, b, strict=True))


def free_port_block(n: int, *, host: str = "127.0.0.1", attempts: int = 50) -> int:
    """A base port such that ``base .. base+n-1`` were all free UDP ports just now.

    There is a window between this check and the simulator binding them; a
    test that loses the race gets a clear PortInUseError, not a silent hang.
    """
    rng = random.Random()
    for _ in range(attempts):
        base = rng.randrange(20_000, 60_000 - n)
        socks: list[socket.socket] = []
        try:
            for i in range(n):
                s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                socks.append(s)
                s.bind((host, base + i))
        except OSError:
            continue
        finally:
            for s in socks:
                s.close()
        return base
    raise RuntimeError(f"no block of {n} free UDP ports found")

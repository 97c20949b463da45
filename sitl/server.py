"""The only socket code: N vehicles in one process on one thread.

Vehicle ``i`` (sysid ``i + 1``) owns a UDP socket on ``host:(base_port + i)``
(``base_port`` 0: any free port each) and answers whoever last sent it a valid
MAVLink frame (for as long as nobody else speaks), and also to every other
address that sent it one in the last :data:`PEER_TIMEOUT_S`, so a second GCS
does not steal the link from the first.
With ``gcs`` set, it also pushes to that address from the start (QGC style). Each vehicle has its own pymavlink ``MAVLink`` object, so parser,
sequence numbers and signing state are never shared.

The loop is a thin driver: read datagrams (a bounded number per socket per
round, so a flood on one port cannot starve the others), split them into
frames, decode, hand messages to :class:`~sitl.autopilot.SimVehicle`, pack
what it returns, and tick every vehicle on the shared simulated clock.

The simulated clock advances by ``speedup`` times the wall time since the last
tick, but by at most :data:`MAX_CATCHUP_TICKS` nominal ticks at once: a loop
that cannot keep up falls behind visibly (``achieved_speedup`` in
:meth:`Simulator.stats`) instead of teleporting vehicles.
"""

from __future__ import annotations

import contextlib
import heapq
import logging
import selectors
import socket
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from pymavlink.dialects.v20 import common as mavlink2

from planner.types import World
from sitl.autopilot import EnergyRecord, SimVehicle, VehicleConfig
from sitl.errors import PortInUseError
from sitl.faults import FaultLine, Faults

__all__ = [
    "MAX_CATCHUP_TICKS",
    "FrameSplit",
    "ServerConfig",
    "Simulator",
    "split_frames",
]

log = logging.getLogger("sitl")

MAX_CATCHUP_TICKS = 10.0
MAX_DATAGRAMS_PER_ROUND = 64
DEDUPE_WINDOW = 64
REBOOT_SILENCE_S = 1.5
PEER_TIMEOUT_S = 10.0
SIGNING_EPOCH_OFFSET_S = 1_420_070_400  # 2015-01-01 in Unix seconds
PROTECTED_MESSAGES = frozenset(
    {
        mavlink2.MAVLINK_MSG_ID_COMMAND_LONG,
        mavlink2.MAVLINK_MSG_ID_COMMAND_INT,
        mavlink2.MAVLINK_MSG_ID_SET_MODE,
        mavlink2.MAVLINK_MSG_ID_MISSION_COUNT,
        mavlink2.MAVLINK_MSG_ID_MISSION_ITEM,
        mavlink2.MAVLINK_MSG_ID_MISSION_ITEM_INT,
        mavlink2.MAVLINK_MSG_ID_MISSION_REQUEST,
        mavlink2.MAVLINK_MSG_ID_MISSION_REQUEST_INT,
        mavlink2.MAVLINK_MSG_ID_MISSION_REQUEST_LIST,
        mavlink2.MAVLINK_MSG_ID_MISSION_CLEAR_ALL,
        mavlink2.MAVLINK_MSG_ID_MISSION_SET_CURRENT,
        mavlink2.MAVLINK_MSG_ID_MISSION_ACK,
        mavlink2.MAVLINK_MSG_ID_SETUP_SIGNING,
        mavlink2.MAVLINK_MSG_ID_PARAM_SET,
    }
)
_V1, _V2 = 0xFE, 0xFD


@dataclass(frozen=True, slots=True, kw_only=True)
class FrameSplit:
    """A datagram cut into candidate frames."""

    frames: tuple[bytes, ...]
    garbage_bytes: int
    truncated: bool


def split_frames(data: bytes) -> FrameSplit:
    """Cut ``data`` at MAVLink start markers using the length fields.

    Bytes before a marker are garbage; a frame that runs past the end is
    truncated. CRC and signature checks are left to the decoder.
    """
    frames: list[bytes] = []
    garbage = 0
    i, n = 0, len(data)
    while i < n:
        b = data[i]
        if b == _V2 and i + 3 <= n:
            total = 10 + data[i + 1] + 2 + (13 if data[i + 2] & 0x01 else 0)
        elif b == _V1 and i + 2 <= n:
            total = 6 + data[i + 1] + 2
        elif b in (_V1, _V2):
            return FrameSplit(
                frames=tuple(frames), garbage_bytes=garbage, truncated=True
            )
        else:
            garbage += 1
            i += 1
            continue
        if i + total > n:
            return FrameSplit(
                frames=tuple(frames), garbage_bytes=garbage, truncated=True
            )
        frames.append(data[i : i + total])
        i += total
    return FrameSplit(frames=tuple(frames), garbage_bytes=garbage, truncated=False)


@dataclass(frozen=True, slots=True, kw_only=True)
class ServerConfig:
    """How the process runs its vehicles."""

    vehicles: tuple[VehicleConfig, ...]
    host: str = "127.0.0.1"
    base_port: int = 14560
    gcs: tuple[str, int] | None = None
    speedup: float = 20.0
    tick_s: float = 0.02
    world: World | None = None
    faults: Faults = field(default_factory=Faults)
    kill_at_s: tuple[tuple[int, float], ...] = ()
    reboot_at_s: tuple[tuple[int, float], ...] = ()
    signing_key: bytes | None = None
    seed: int = 0


class _Capture:
    """The ``file`` a pymavlink MAVLink object writes packed frames to."""

    __slots__ = ("frames",)

    def __init__(self) -> None:
        self.frames: list[bytes] = []

    def write(self, buf: bytes) -> None:
        self.frames.append(bytes(buf))


@dataclass(slots=True)
class _Counters:
    datagrams_in: int = 0
    frames_in: int = 0
    messages_in: int = 0
    messages_out: int = 0
    garbage_bytes: int = 0
    truncated: int = 0
    bad_frames: int = 0
    mavlink1_frames: int = 0
    duplicates_dropped: int = 0
    unsigned_rejected: int = 0
    not_for_us: int = 0
    handler_errors: int = 0


class _Node:
    """Transport state of one vehicle."""

    def __init__(
        self,
        *,
        sim: SimVehicle,
        sock: socket.socket,
        gcs: tuple[str, int] | None,
        faults: Faults,
        seed: int,
        index: int,
    ) -> None:
        self.index = index
        self.sim = sim
        self.sock = sock
        self.gcs = gcs
        # Everyone who sent us a valid frame, and when (wall s): all of them
        # get our traffic until they have been quiet for PEER_TIMEOUT_S.
        self.peers: dict[tuple[str, int], float] = {}
        self.capture = _Capture()
        self.mav = mavlink2.MAVLink(
            self.capture, srcSystem=sim.config.sysid, srcComponent=sim.config.compid
        )
        self.mav.robust_parsing = False
        self.inbound = FaultLine(
            faults.inbound, seed=seed * 1000 + 2 * sim.config.sysid
        )
        self.outbound = FaultLine(
            faults.outbound, seed=seed * 1000 + 2 * sim.config.sysid + 1
        )
        # (sender address, frame bytes) of recent frames: a byte-identical
        # frame from the same sender is a link-layer duplicate.
        self.recent: deque[tuple[tuple[str, int], bytes]] = deque(maxlen=DEDUPE_WINDOW)
        self.recent_set: set[tuple[tuple[str, int], bytes]] = set()
        self.counters = _Counters()
        self.alive = True
        self.down_until_s: float | None = None
        self.signing_warned = False
        self.logged_errors: set[str] = set()

    @property
    def sysid(self) -> int:
        return self.sim.config.sysid

    @property
    def port(self) -> int:
        return int(self.sock.getsockname()[1])


class Simulator:
    """All vehicles, their sockets, the shared clock, and the loop."""

    def __init__(
        self,
        config: ServerConfig,
        *,
        clock: Callable[[], float] = time.monotonic,
        unix_time: Callable[[], float] = time.time,
    ) -> None:
        self.config = config
        self._clock = clock
        self._unix_time = unix_time
        self._selector = selectors.DefaultSelector()
        self._nodes: list[_Node] = []
        self._heap: list[tuple[float, int, int, bool, bytes, tuple[str, int]]] = []
        self._heap_counter = 0
        now = clock()
        self.start_wall_s = now
        self._last_tick_s = now
        self._next_tick_s = now
        self.sim_time_s = 0.0
        self._pending_kills = sorted(config.kill_at_s, key=lambda kv: kv[1])
        self._pending_reboots = sorted(config.reboot_at_s, key=lambda kv: kv[1])
        self.ticks = 0
        self.late_ticks = 0
        try:
            for i, vconf in enumerate(config.vehicles):
                sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                port = 0 if config.base_port == 0 else config.base_port + i
                try:
                    sock.bind((config.host, port))
                except OSError as err:
                    sock.close()
                    raise PortInUseError(
                        f"cannot bind udp {config.host}:{port} for sysid "
                        f"{vconf.sysid}: {err.strerror}; choose another --base-port "
                        "(0 = any free ports)"
                    ) from err
                sock.setblocking(False)
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
                node = _Node(
                    sim=SimVehicle(vconf, world=config.world, now_s=now),
                    sock=sock,
                    gcs=config.gcs,
                    faults=config.faults,
                    seed=config.seed,
                    index=i,
                )
                if config.signing_key is not None:
                    self._setup_signing(node, config.signing_key)
                self._nodes.append(node)
                self._selector.register(sock, selectors.EVENT_READ, node)
        except BaseException:
            self.close()
            raise

    # -- public --------------------------------------------------------------

    @property
    def ports(self) -> dict[int, int]:
        """sysid -> bound UDP port."""
        return {n.sysid: n.port for n in self._nodes}

    def vehicle(self, sysid: int) -> SimVehicle:
        for n in self._nodes:
            if n.sysid == sysid:
                return n.sim
        raise KeyError(sysid)

    def run(self, should_stop: Callable[[], bool]) -> None:
        """Serve until ``should_stop()`` is true (checked at least every tick)."""
        while not should_stop():
            self.run_once()

    def run_once(self) -> None:
        """One loop round: wait for input or the next deadline, then work."""
        now = self._clock()
        deadline = self._next_tick_s
        if self._heap:
            deadline = min(deadline, self._heap[0][0])
        timeout = max(0.0, deadline - now)
        for key, _ in self._selector.select(timeout):
            self._read(key.data)
        now = self._clock()
        self._release_delayed(now)
        if now >= self._next_tick_s:
            self._tick(now)

    def close(self) -> None:
        for n in self._nodes:
            with contextlib.suppress(KeyError, ValueError):
                self._selector.unregister(n.sock)
            n.sock.close()
        self._selector.close()

    def __enter__(self) -> Simulator:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def stats(self) -> dict[str, Any]:
        wall = self._clock() - self.start_wall_s
        return {
            "wall_s": round(wall, 3),
            "sim_s": round(self.sim_time_s, 3),
            "requested_speedup": self.config.speedup,
            "achieved_speedup": round(self.sim_time_s / wall, 3) if wall > 0 else 0.0,
            "ticks": self.ticks,
            "late_ticks": self.late_ticks,
            "vehicles": {
                str(n.sysid): {
                    "port": n.port,
                    "alive": n.alive,
                    **{
                        k: getattr(n.counters, k)
                        for k in _Counters.__dataclass_fields__
                    },
                    "faults_in": dict(n.inbound.counts),
                    "faults_out": dict(n.outbound.counts),
                }
                for n in self._nodes
            },
        }

    def energy(self) -> list[EnergyRecord]:
        return [n.sim.energy() for n in self._nodes]

    # -- receiving -----------------------------------------------------------

    def _read(self, node: _Node) -> None:
        for _ in range(MAX_DATAGRAMS_PER_ROUND):
            try:
                data, addr = node.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return
            except OSError as err:  # e.g. ICMP port unreachable from a gone peer
                self._log_once(node, "recv", f"recv error: {err}")
                continue
            if not node.alive or node.down_until_s is not None:
                continue
            node.counters.datagrams_in += 1
            if node.inbound.spec.active:
                for release, payload in node.inbound.push(data, now_s=self._clock()):
                    self._schedule(release, node, True, payload, addr)
            else:
                self._datagram(node, data, addr)

    def _datagram(self, node: _Node, data: bytes, addr: tuple[str, int]) -> None:
        split = split_frames(data)
        c = node.counters
        if split.garbage_bytes:
            c.garbage_bytes += split.garbage_bytes
            self._log_once(node, "garbage", "garbage bytes received (counted)")
        if split.truncated:
            c.truncated += 1
            self._log_once(node, "truncated", "truncated frame received (counted)")
        now = self._clock()
        for frame in split.frames:
            c.frames_in += 1
            key = (addr, frame)
            if key in node.recent_set:
                c.duplicates_dropped += 1
                continue
            if len(node.recent) == node.recent.maxlen:
                node.recent_set.discard(node.recent[0])
            node.recent.append(key)
            node.recent_set.add(key)
            msg = self._decode(node, frame)
            if msg is None:
                continue
            if frame[0] == _V1:
                c.mavlink1_frames += 1
            c.messages_in += 1
            target = getattr(msg, "target_system", 0)
            if target not in (0, node.sysid):
                c.not_for_us += 1
                continue
            node.peers[addr] = now
            try:
                replies = node.sim.handle(msg, now_s=now)
            except Exception as err:
                c.handler_errors += 1
                self._log_once(
                    node, "handler", f"error handling {msg.get_type()}: {err!r}"
                )
                continue
            self._send(node, replies)
            if node.sim.reboot_requested:
                self._start_reboot(node, now)

    def _decode(self, node: _Node, frame: bytes) -> Any:
        try:
            msg = node.mav.decode(bytearray(frame))
        except mavlink2.MAVError as err:
            text = str(err)
            if "signature" in text:
                node.counters.unsigned_rejected += 1
                if not node.signing_warned:
                    node.signing_warned = True
                    log.warning(
                        "sysid %d: rejected an unsigned or badly signed command or "
                        "mission message (counted; logged once)",
                        node.sysid,
                    )
                    self._send(
                        node,
                        [
                            mavlink2.MAVLink_statustext_message(
                                severity=mavlink2.MAV_SEVERITY_WARNING,
                                text=b"Rejected unsigned/badly signed message",
                                id=0,
                                chunk_seq=0,
                            )
                        ],
                    )
            else:
                node.counters.bad_frames += 1
                self._log_once(node, "bad", f"bad frame (counted): {text}")
            return None
        except Exception as err:
            node.counters.bad_frames += 1
            self._log_once(node, "decode", f"undecodable frame (counted): {err!r}")
            return None
        if msg.get_type() in ("UNKNOWN", "BAD_DATA") or msg.get_type().startswith(
            "UNKNOWN"
        ):
            node.counters.bad_frames += 1
            return None
        return msg

    # -- sending -------------------------------------------------------------

    def _send(self, node: _Node, messages: list[Any]) -> None:
        if not messages or not node.alive or node.down_until_s is not None:
            return
        now = self._clock()
        dests = self._destinations(node, now)
        if not dests:
            return
        if node.mav.signing.secret_key is not None:
            node.mav.signing.timestamp = max(
                node.mav.signing.timestamp, self._signing_timestamp()
            )
        for msg in messages:
            node.mav.send(msg)
        frames, node.capture.frames = node.capture.frames, []
        node.counters.messages_out += len(frames)
        for frame in frames:
            for addr in dests:
                if node.outbound.spec.active:
                    for release, payload in node.outbound.push(frame, now_s=now):
                        self._schedule(release, node, False, payload, addr)
                else:
                    self._sendto(node, frame, addr)

    def _destinations(self, node: _Node, now: float) -> list[tuple[str, int]]:
        """The GCS push address, if any, and every peer heard recently (the
        last sender always among them)."""
        if len(node.peers) > 1:
            last = max(node.peers, key=node.peers.__getitem__)
            for a in [a for a, t in node.peers.items() if now - t > PEER_TIMEOUT_S]:
                if a != last:  # the last sender keeps the link, however quiet
                    del node.peers[a]
        dests = [] if node.gcs is None else [node.gcs]
        dests += [a for a in node.peers if a != node.gcs]
        return dests

    def _sendto(self, node: _Node, data: bytes, addr: tuple[str, int]) -> None:
        try:
            node.sock.sendto(data, addr)
        except OSError as err:
            self._log_once(node, "send", f"send error: {err}")

    def _schedule(
        self,
        release: float,
        node: _Node,
        inbound: bool,
        data: bytes,
        addr: tuple[str, int],
    ) -> None:
        self._heap_counter += 1
        idx = node.index
        heapq.heappush(
            self._heap, (release, self._heap_counter, idx, inbound, data, addr)
        )

    def _release_delayed(self, now: float) -> None:
        while self._heap and self._heap[0][0] <= now:
            _, _, idx, inbound, data, addr = heapq.heappop(self._heap)
            node = self._nodes[idx]
            if not node.alive or node.down_until_s is not None:
                continue
            if inbound:
                self._datagram(node, data, addr)
            else:
                self._sendto(node, data, addr)

    # -- time ----------------------------------------------------------------

    def _tick(self, now: float) -> None:
        cfg = self.config
        wall_dt = now - self._last_tick_s
        nominal = cfg.tick_s
        if wall_dt > nominal * MAX_CATCHUP_TICKS:
            self.late_ticks += 1
            wall_dt = nominal * MAX_CATCHUP_TICKS
        self._last_tick_s = now
        self._next_tick_s += nominal
        if self._next_tick_s <= now:
            self._next_tick_s = now + nominal
        dt_sim = wall_dt * cfg.speedup
        self.sim_time_s += dt_sim
        self.ticks += 1
        elapsed = now - self.start_wall_s
        while self._pending_kills and self._pending_kills[0][1] <= elapsed:
            sysid, _ = self._pending_kills.pop(0)
            for n in self._nodes:
                if n.sysid == sysid and n.alive:
                    n.alive = False
                    log.warning("sysid %d: killed (stops answering)", sysid)
        while self._pending_reboots and self._pending_reboots[0][1] <= elapsed:
            sysid, _ = self._pending_reboots.pop(0)
            for n in self._nodes:
                if n.sysid == sysid and n.alive:
                    self._start_reboot(n, now)
        for node in self._nodes:
            if not node.alive:
                continue
            if node.down_until_s is not None:
                if now < node.down_until_s:
                    continue
                node.down_until_s = None
                node.sim.reboot(now)
                node.recent.clear()
                node.recent_set.clear()
            self._send(node, node.sim.tick(now_s=now, dt_sim_s=dt_sim))
            for note in node.sim.notes:
                log.info("%s", note)
            node.sim.notes.clear()

    def _start_reboot(self, node: _Node, now: float) -> None:
        node.sim.reboot_requested = False
        node.down_until_s = now + REBOOT_SILENCE_S
        log.warning(
            "sysid %d: rebooting (silent for %.1f s)", node.sysid, REBOOT_SILENCE_S
        )

    # -- signing ---------------------------------------------------------------

    def _signing_timestamp(self) -> int:
        return int((self._unix_time() - SIGNING_EPOCH_OFFSET_S) * 100_000)

    def _setup_signing(self, node: _Node, key: bytes) -> None:
        signing = node.mav.signing
        signing.secret_key = key
        signing.sign_outgoing = True
        signing.link_id = 0
        signing.timestamp = self._signing_timestamp()
        signing.allow_unsigned_callback = _allow_unsigned

    def _log_once(self, node: _Node, kind: str, text: str) -> None:
        if kind not in node.logged_errors:
            node.logged_errors.add(kind)
            log.warning("sysid %d: %s (further ones only counted)", node.sysid, text)


def _allow_unsigned(mav: Any, msg_id: int) -> bool:
    """Signing policy: telemetry and heartbeats may be unsigned; commands and
    mission messages may not."""
    return msg_id not in PROTECTED_MESSAGES

"""The simulator's vehicles in this process, behind a gcs :class:`MemoryLink`.

Tests are where gcs and sitl meet: :class:`MemorySim` builds the same
:class:`sitl.autopilot.SimVehicle` objects :class:`sitl.server.Simulator` runs,
from the same :class:`sitl.server.ServerConfig`, and moves bytes between them
and the gcs the way the server does (frames split, decoded by each vehicle's
own dialect object with the same signing policy, link-layer duplicates
dropped, the same fault lines per direction, reboot silence), but with no
socket and on a :class:`gcs.link.VirtualClock` shared with the gcs's
:class:`gcs.link.Fleet`::

    sim = MemorySim.of(3)                       # sysids 1..3, ArduPilot
    with sim.fleet() as fleet:                  # Fleet([sim.link()], clock=sim.clock)
        fleet.wait_heartbeats([1, 2, 3], timeout_s=5)   # 5 s of virtual time
        run_transfers(fleet, uploads)

Nothing runs between the fleet's polls: :meth:`advance` handles what was
delivered, then every vehicle tick and delayed frame in time order. A tick is
``tick_s`` of the clock and ``tick_s * speedup`` of flight, as in the server;
protocol time (timeouts, boot window) is the clock's.
"""

from __future__ import annotations

import heapq
import math
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from pymavlink.dialects.v20 import common as mavlink2

from gcs.link import Fleet, MemoryLink, VirtualClock
from sitl.autopilot import SimVehicle, VehicleConfig
from sitl.faults import FaultLine
from sitl.modes import Autopilot
from sitl.server import (
    DEDUPE_WINDOW,
    PROTECTED_MESSAGES,
    REBOOT_SILENCE_S,
    SIGNING_EPOCH_OFFSET_S,
    ServerConfig,
    split_frames,
)

__all__ = ["MemorySim"]


class _Capture:
    __slots__ = ("frames",)

    def __init__(self) -> None:
        self.frames: list[bytes] = []

    def write(self, buf: bytes) -> None:
        self.frames.append(bytes(buf))


@dataclass(slots=True)
class _Node:
    """One vehicle and its end of the link (the server's ``_Node`` minus the socket)."""

    index: int
    sim: SimVehicle
    mav: mavlink2.MAVLink
    capture: _Capture
    inbound: FaultLine
    outbound: FaultLine
    recent: deque[bytes] = field(default_factory=lambda: deque(maxlen=DEDUPE_WINDOW))
    alive: bool = True
    down_until_s: float | None = None
    mute_until_s: float = -math.inf
    counters: dict[str, int] = field(default_factory=dict)

    @property
    def sysid(self) -> int:
        return self.sim.config.sysid

    def count(self, name: str) -> None:
        self.counters[name] = self.counters.get(name, 0) + 1


class _Port:
    """One gcs link's end: what the vehicles sent to it (a :class:`MemoryPeer`)."""

    def __init__(self, sim: MemorySim) -> None:
        self.sim = sim
        self._outbox: list[tuple[float, int, bytes]] = []

    @property
    def clock(self) -> VirtualClock:
        return self.sim.clock

    def deliver(self, data: bytes, sysid: int | None) -> None:
        self.sim.deliver(data, sysid)

    def collect(self) -> list[bytes]:
        now = self.sim.clock()
        out = []
        while self._outbox and self._outbox[0][0] <= now:
            out.append(heapq.heappop(self._outbox)[2])
        return out

    def advance(self, until_s: float) -> None:
        self.sim.advance(until_s)

    def next_event_s(self) -> float:
        mine = self._outbox[0][0] if self._outbox else math.inf
        return min(mine, self.sim.next_event_s())

    def push(self, release_s: float, seq: int, data: bytes) -> None:
        heapq.heappush(self._outbox, (release_s, seq, data))


class MemorySim:
    """``config.vehicles`` on ``clock``, as the peer of any number of memory links.

    ``config.host``, ``base_port`` and ``gcs`` are unused; its faults,
    ``kill_at_s``/``reboot_at_s`` (clock seconds after start), signing key and
    seed mean what they mean for the server.
    """

    def __init__(
        self,
        config: ServerConfig,
        *,
        clock: VirtualClock | None = None,
        unix_time: Callable[[], float] = time.time,
    ) -> None:
        self.config = config
        self.clock = clock if clock is not None else VirtualClock()
        self._unix_time = unix_time
        now = self.clock()
        self.start_s = now
        self._next_tick_s = now
        self._inbound: list[tuple[float, int, int, bytes]] = []
        self._seq = 0
        self._ports: list[_Port] = []
        self._kills = sorted(config.kill_at_s, key=lambda kv: kv[1])
        self._reboots = sorted(config.reboot_at_s, key=lambda kv: kv[1])
        self.ticks = 0
        self.sim_time_s = 0.0
        self.notes: list[str] = []
        self.nodes: list[_Node] = []
        for i, vconf in enumerate(config.vehicles):
            capture = _Capture()
            mav = mavlink2.MAVLink(
                capture, srcSystem=vconf.sysid, srcComponent=vconf.compid
            )
            seed = config.seed * 1000 + 2 * vconf.sysid
            node = _Node(
                index=i,
                sim=SimVehicle(vconf, world=config.world, now_s=now),
                mav=mav,
                capture=capture,
                inbound=FaultLine(config.faults.inbound, seed=seed),
                outbound=FaultLine(config.faults.outbound, seed=seed + 1),
            )
            if config.signing_key is not None:
                self._setup_signing(node, config.signing_key)
            self.nodes.append(node)

    @classmethod
    def of(
        cls,
        n: int,
        *,
        autopilot: Autopilot = "ardupilot",
        boot_s: float = 0.0,
        clock: VirtualClock | None = None,
        **server: Any,
    ) -> MemorySim:
        """``n`` vehicles, sysids 1..n, ready after ``boot_s`` clock seconds
        (0 by default: mission store, fix and home at once); ``server`` are
        further :class:`ServerConfig` fields (``speedup``, ``faults``...)."""
        vehicles = tuple(
            VehicleConfig(sysid=i + 1, autopilot=autopilot, boot_s=boot_s)
            for i in range(n)
        )
        server.setdefault("speedup", 1.0)
        return cls(ServerConfig(vehicles=vehicles, **server), clock=clock)

    # -- the gcs side ------------------------------------------------------------

    def link(
        self, *, signing_key: bytes | None = None, name: str = "memory"
    ) -> MemoryLink:
        """A new gcs link to every vehicle (each vehicle sends to every link)."""
        port = _Port(self)
        self._ports.append(port)
        return MemoryLink(
            port, signing_key=signing_key, link_id=len(self._ports) - 1, name=name
        )

    def fleet(self, *, signing_key: bytes | None = None, **kw: Any) -> Fleet:
        """A :class:`Fleet` over one new link, on this simulator's clock."""
        return Fleet([self.link(signing_key=signing_key)], clock=self.clock, **kw)

    def vehicle(self, sysid: int) -> SimVehicle:
        return self._node(sysid).sim

    def counters(self, sysid: int) -> dict[str, int]:
        return dict(self._node(sysid).counters)

    def kill(self, sysid: int) -> None:
        """The vehicle stops answering, for good."""
        self._node(sysid).alive = False

    def mute(self, sysid: int, for_s: float) -> None:
        """Everything the vehicle sends in the next ``for_s`` seconds is lost
        (a radio dropout); it keeps flying and hearing."""
        self._node(sysid).mute_until_s = self.clock() + for_s

    def reboot(self, sysid: int) -> None:
        """Power-cycle now: silent for the server's reboot time, then fresh."""
        self._start_reboot(self._node(sysid), self.clock())

    # -- MemoryPeer, shared by the ports -------------------------------------------

    def deliver(self, data: bytes, sysid: int | None) -> None:
        now = self.clock()
        for node in self.nodes:
            if sysid is not None and node.sysid != sysid and self._has(sysid):
                continue
            if not node.alive or node.down_until_s is not None:
                continue
            node.count("datagrams_in")
            for release, payload in node.inbound.push(data, now_s=now):
                self._seq += 1
                heapq.heappush(self._inbound, (release, self._seq, node.index, payload))

    def next_event_s(self) -> float:
        first_in = self._inbound[0][0] if self._inbound else math.inf
        return min(first_in, self._next_tick_s)

    def advance(self, until_s: float) -> None:
        """Handle what was delivered and run every tick due up to ``until_s``,
        in time order (a frame due at a tick's time goes first)."""
        while True:
            first_in = self._inbound[0][0] if self._inbound else math.inf
            if min(first_in, self._next_tick_s) > until_s:
                return
            if first_in <= self._next_tick_s:
                release, _, index, data = heapq.heappop(self._inbound)
                self._datagram(self.nodes[index], data, release)
            else:
                self._tick(self._next_tick_s)

    # -- internals -------------------------------------------------------------------

    def _has(self, sysid: int) -> bool:
        return any(n.sysid == sysid for n in self.nodes)

    def _node(self, sysid: int) -> _Node:
        for n in self.nodes:
            if n.sysid == sysid:
                return n
        raise KeyError(sysid)

    def _datagram(self, node: _Node, data: bytes, now: float) -> None:
        if not node.alive or node.down_until_s is not None:
            return
        for frame in split_frames(data).frames:
            if frame in node.recent:
                node.count("duplicates_dropped")
                continue
            node.recent.append(frame)
            msg = self._decode(node, frame, now)
            if msg is None:
                continue
            if getattr(msg, "target_system", 0) not in (0, node.sysid):
                node.count("not_for_us")
                continue
            node.count("messages_in")
            self._send(node, node.sim.handle(msg, now_s=now), now)
            if node.sim.reboot_requested:
                self._start_reboot(node, now)

    def _decode(
        self, node: _Node, frame: bytes, now: float
    ) -> mavlink2.MAVLink_message | None:
        try:
            msg = node.mav.decode(bytearray(frame))
        except mavlink2.MAVError as err:
            if "signature" in str(err):
                node.count("unsigned_rejected")
                if node.counters["unsigned_rejected"] == 1:
                    text = mavlink2.MAVLink_statustext_message(
                        severity=mavlink2.MAV_SEVERITY_WARNING,
                        text=b"Rejected unsigned/badly signed message",
                        id=0,
                        chunk_seq=0,
                    )
                    self._send(node, [text], now)
            else:
                node.count("bad_frames")
            return None
        if msg.get_type().startswith(("UNKNOWN", "BAD_DATA")):
            node.count("bad_frames")
            return None
        return msg

    def _send(
        self, node: _Node, messages: list[mavlink2.MAVLink_message], now: float
    ) -> None:
        if not messages or not node.alive or node.down_until_s is not None:
            return
        if node.mav.signing.secret_key is not None:
            node.mav.signing.timestamp = max(
                node.mav.signing.timestamp, self._signing_timestamp()
            )
        for msg in messages:
            node.mav.send(msg)
        frames, node.capture.frames = node.capture.frames, []
        if now < node.mute_until_s:
            for _ in frames:
                node.count("muted")
            return
        for frame in frames:
            for port in self._ports:
                for release, payload in node.outbound.push(frame, now_s=now):
                    self._seq += 1
                    port.push(release, self._seq, payload)

    def _tick(self, now: float) -> None:
        cfg = self.config
        self.ticks += 1
        # On the nominal grid (no drift from adding up tick_s).
        self._next_tick_s = self.start_s + self.ticks * cfg.tick_s
        dt_sim = cfg.tick_s * cfg.speedup
        self.sim_time_s += dt_sim
        elapsed = now - self.start_s
        while self._kills and self._kills[0][1] <= elapsed:
            self.kill(self._kills.pop(0)[0])
        while self._reboots and self._reboots[0][1] <= elapsed:
            sysid, _ = self._reboots.pop(0)
            node = self._node(sysid)
            if node.alive:
                self._start_reboot(node, now)
        for node in self.nodes:
            if not node.alive:
                continue
            if node.down_until_s is not None:
                if now < node.down_until_s:
                    continue
                node.down_until_s = None
                node.sim.reboot(now)
                node.recent.clear()
            self._send(node, node.sim.tick(now_s=now, dt_sim_s=dt_sim), now)
            self.notes.extend(node.sim.notes)
            node.sim.notes.clear()

    def _start_reboot(self, node: _Node, now: float) -> None:
        node.sim.reboot_requested = False
        node.down_until_s = now + REBOOT_SILENCE_S

    def _signing_timestamp(self) -> int:
        return int((self._unix_time() - SIGNING_EPOCH_OFFSET_S) * 100_000)

    def _setup_signing(self, node: _Node, key: bytes) -> None:
        signing = node.mav.signing
        signing.secret_key = key
        signing.sign_outgoing = True
        signing.link_id = 0
        signing.timestamp = self._signing_timestamp()
        signing.allow_unsigned_callback = _allow_unsigned


def _allow_unsigned(_mav: mavlink2.MAVLink, msg_id: int) -> bool:
    """The server's policy: telemetry may be unsigned; commands and missions not."""
    return msg_id not in PROTECTED_MESSAGES

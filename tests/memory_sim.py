"""The simulator's vehicles in this process, behind a gcs :class:`MemoryLink`.

Tests are where gcs and sitl meet: :class:`MemorySim` builds the same
:class:`sitl.autopilot.SimVehicle` objects :class:`sitl.server.Simulator` runs,
from the same :class:`sitl.server.ServerConfig`, each behind the same
:class:`sitl.endpoint.VehicleEndpoint` (frames split, decoded by the
vehicle's own dialect object with the same signing policy, link-layer
duplicates dropped, the same fault lines per direction, reboot silence), and
moves bytes between them and the gcs the way the server does, but with no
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
from collections.abc import Callable
from typing import Any

from gcs.link import Fleet, MemoryLink, VirtualClock
from sitl.autopilot import SimVehicle, VehicleConfig
from sitl.endpoint import SigningStreams, VehicleEndpoint
from sitl.modes import Autopilot
from sitl.proximity import TruthSeparation
from sitl.server import ServerConfig

__all__ = ["MemorySim"]

# What :meth:`MemorySim.counters` reports, when not zero ("muted" besides).
_COUNTED = (
    "datagrams_in",
    "messages_in",
    "not_for_us",
    "duplicates_dropped",
    "unsigned_rejected",
    "replays_rejected",
    "bad_frames",
)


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
        self.separation = TruthSeparation({v.sysid: v.home for v in config.vehicles})
        """The closest approach of two vehicles from the truth, as the server's."""
        # Frames a vehicle packed while muted, and until when it is (by sysid).
        self._muted: dict[int, int] = {}
        self._mute_until_s: dict[int, float] = {}
        streams = SigningStreams()  # one replay table, as the server's
        self.nodes = [
            config.endpoint(
                v, now_s=now, unix_time=self._unix_time, logger=None, streams=streams
            )
            for v in config.vehicles
        ]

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
        """The vehicle's counts that are not zero; ``messages_in`` are those
        for it (not ``not_for_us``), ``muted`` frames lost to :meth:`mute`."""
        c = self._node(sysid).counters
        counts = {name: getattr(c, name) for name in _COUNTED}
        counts["messages_in"] -= c.not_for_us
        counts["muted"] = self._muted.get(sysid, 0)
        return {name: n for name, n in counts.items() if n}

    def kill(self, sysid: int) -> None:
        """The vehicle stops answering, for good."""
        self._node(sysid).alive = False

    def mute(self, sysid: int, for_s: float) -> None:
        """Everything the vehicle sends in the next ``for_s`` seconds is lost
        (a radio dropout); it keeps flying and hearing."""
        self._mute_until_s[self._node(sysid).sysid] = self.clock() + for_s

    def reboot(self, sysid: int) -> None:
        """Power-cycle now: silent for the server's reboot time, then fresh."""
        self._node(sysid).start_reboot(self.clock())

    # -- MemoryPeer, shared by the ports -------------------------------------------

    def deliver(self, data: bytes, sysid: int | None) -> None:
        now = self.clock()
        for index, node in enumerate(self.nodes):
            if sysid is not None and node.sysid != sysid and self._has(sysid):
                continue
            if node.silent:
                continue
            node.counters.datagrams_in += 1
            for release, payload in node.inbound.push(data, now_s=now):
                self._seq += 1
                heapq.heappush(self._inbound, (release, self._seq, index, payload))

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

    def _node(self, sysid: int) -> VehicleEndpoint:
        for n in self.nodes:
            if n.sysid == sysid:
                return n
        raise KeyError(sysid)

    def _datagram(self, node: VehicleEndpoint, data: bytes, now: float) -> None:
        if node.silent:
            return
        for msg in node.accept(
            data, sender=None, reply=lambda m: self._send(node, m, now)
        ):
            self._send(node, node.sim.handle(msg, now_s=now), now)
            if node.sim.reboot_requested:
                node.start_reboot(now)

    def _send(self, node: VehicleEndpoint, messages: list[Any], now: float) -> None:
        if not messages or node.silent:
            return
        unix_s = self._unix_time() if node.signing else None
        frames = node.pack(messages, unix_s=unix_s)
        if now < self._mute_until_s.get(node.sysid, -math.inf):
            self._muted[node.sysid] = self._muted.get(node.sysid, 0) + len(frames)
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
                node.start_reboot(now)
        for node in self.nodes:
            out = node.tick(now_s=now, dt_sim_s=dt_sim)
            if out is None:
                continue
            self._send(node, out, now)
            self.notes.extend(node.sim.notes)
            node.sim.notes.clear()
        self.separation.observe(
            self.sim_time_s, {n.sysid: n.sim.state.pos_enu for n in self.nodes}
        )

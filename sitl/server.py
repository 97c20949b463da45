"""The only socket code: N vehicles in one process on one thread.

Vehicle ``i`` (sysid ``i + 1``) owns a UDP socket on ``host:(base_port + i)``
(``base_port`` 0: any free port each) and answers whoever last sent it a valid
MAVLink frame (for as long as nobody else speaks), and also to every other
address that sent it one in the last :data:`PEER_TIMEOUT_S`, so a second GCS
does not steal the link from the first.
With ``gcs`` set, it also pushes to that address from the start (QGC style). Each vehicle has its own pymavlink ``MAVLink`` object, so parser,
sequence numbers and signing state are never shared.

The loop is a thin driver: read datagrams (a bounded number per socket per
round, so a flood on one port cannot starve the others), pass them through the
vehicle's :class:`~sitl.endpoint.VehicleEndpoint` (frames, duplicates,
decoding, signing), hand the messages to :class:`~sitl.autopilot.SimVehicle`,
send the frames the endpoint packs from what it returns, and tick every
vehicle on the shared simulated clock.

The simulated clock advances by ``speedup`` times the wall time since the last
tick, but by at most :data:`MAX_CATCHUP_TICKS` nominal ticks at once: a loop
that cannot keep up falls behind visibly (``achieved_speedup`` in
:meth:`Simulator.stats`) instead of teleporting vehicles.
"""

from __future__ import annotations

import contextlib
import dataclasses
import heapq
import logging
import selectors
import socket
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from planner.types import World
from sitl.autopilot import EnergyRecord, SimVehicle, VehicleConfig
from sitl.endpoint import FrameSplit, SigningStreams, VehicleEndpoint, split_frames
from sitl.errors import PortInUseError
from sitl.faults import Faults
from sitl.proximity import TruthSeparation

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
PEER_TIMEOUT_S = 10.0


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

    def endpoint(
        self,
        vehicle: VehicleConfig,
        *,
        now_s: float,
        unix_time: Callable[[], float],
        logger: logging.Logger | None,
        streams: SigningStreams | None = None,
    ) -> VehicleEndpoint:
        """``vehicle`` booted at ``now_s``, behind its end of the link: this
        config's world, fault lines (seeded) and signing (``unix_time`` is
        read for the signing timestamp only with a key; ``streams`` is the
        fleet's replay table, one per simulator)."""
        endpoint = VehicleEndpoint(
            SimVehicle(vehicle, world=self.world, now_s=now_s),
            faults=self.faults,
            seed=self.seed,
            logger=logger,
        )
        if self.signing_key is not None:
            endpoint.setup_signing(
                self.signing_key, unix_s=unix_time(), streams=streams
            )
        return endpoint


class _Node:
    """One vehicle's socket and addressing, around its endpoint."""

    __slots__ = ("endpoint", "gcs", "index", "peers", "sock")

    def __init__(
        self,
        *,
        endpoint: VehicleEndpoint,
        sock: socket.socket,
        gcs: tuple[str, int] | None,
        index: int,
    ) -> None:
        self.index = index
        self.endpoint = endpoint
        self.sock = sock
        self.gcs = gcs
        # Everyone who sent us a valid frame, and when (wall s): all of them
        # get our traffic until they have been quiet for PEER_TIMEOUT_S.
        self.peers: dict[tuple[str, int], float] = {}

    @property
    def sysid(self) -> int:
        return self.endpoint.sysid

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
        self.separation = TruthSeparation({v.sysid: v.home for v in config.vehicles})
        """The closest approach of any two vehicles, from the truth (logged
        on :meth:`close`, in :meth:`stats`)."""
        self._closed = False
        streams = SigningStreams()  # one replay table for the simulated fleet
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
                endpoint = config.endpoint(
                    vconf,
                    now_s=now,
                    unix_time=self._unix_time,
                    logger=log,
                    streams=streams,
                )
                node = _Node(endpoint=endpoint, sock=sock, gcs=config.gcs, index=i)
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
                return n.endpoint.sim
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
        """Close the sockets; log the flight's closest approach (once)."""
        if not self._closed:
            self._closed = True
            closest = self.separation.closest
            if closest is not None:
                log.info("%s", closest.text())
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
            "closest_approach": (
                None if (c := self.separation.closest) is None else c.as_dict()
            ),
            "vehicles": {
                str(n.sysid): {
                    "port": n.port,
                    "alive": n.endpoint.alive,
                    **dataclasses.asdict(n.endpoint.counters),
                    "faults_in": dict(n.endpoint.inbound.counts),
                    "faults_out": dict(n.endpoint.outbound.counts),
                }
                for n in self._nodes
            },
        }

    def energy(self) -> list[EnergyRecord]:
        return [n.endpoint.sim.energy() for n in self._nodes]

    # -- receiving -----------------------------------------------------------

    def _read(self, node: _Node) -> None:
        for _ in range(MAX_DATAGRAMS_PER_ROUND):
            try:
                data, addr = node.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return
            except OSError as err:  # e.g. ICMP port unreachable from a gone peer
                node.endpoint.log_once("recv", f"recv error: {err}")
                continue
            ep = node.endpoint
            if ep.silent:
                continue
            ep.counters.datagrams_in += 1
            if ep.inbound.spec.active:
                for release, payload in ep.inbound.push(data, now_s=self._clock()):
                    self._schedule(release, node, True, payload, addr)
            else:
                self._datagram(node, data, addr)

    def _datagram(self, node: _Node, data: bytes, addr: tuple[str, int]) -> None:
        ep = node.endpoint
        now = self._clock()
        for msg in ep.accept(data, sender=addr, reply=lambda m: self._send(node, m)):
            node.peers[addr] = now
            try:
                replies = ep.sim.handle(msg, now_s=now)
            except Exception as err:
                ep.counters.handler_errors += 1
                ep.log_once("handler", f"error handling {msg.get_type()}: {err!r}")
                continue
            self._send(node, replies)
            if ep.sim.reboot_requested:
                ep.start_reboot(now)

    # -- sending -------------------------------------------------------------

    def _send(self, node: _Node, messages: list[Any]) -> None:
        ep = node.endpoint
        if not messages or ep.silent:
            return
        now = self._clock()
        dests = self._destinations(node, now)
        if not dests:
            return
        unix_s = self._unix_time() if ep.signing else None
        for frame in ep.pack(messages, unix_s=unix_s):
            for addr in dests:
                if ep.outbound.spec.active:
                    for release, payload in ep.outbound.push(frame, now_s=now):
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
            node.endpoint.log_once("send", f"send error: {err}")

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
            if node.endpoint.silent:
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
                if n.sysid == sysid and n.endpoint.alive:
                    n.endpoint.alive = False
                    log.warning("sysid %d: killed (stops answering)", sysid)
        while self._pending_reboots and self._pending_reboots[0][1] <= elapsed:
            sysid, _ = self._pending_reboots.pop(0)
            for n in self._nodes:
                if n.sysid == sysid and n.endpoint.alive:
                    n.endpoint.start_reboot(now)
        for node in self._nodes:
            ep = node.endpoint
            out = ep.tick(now_s=now, dt_sim_s=dt_sim)
            if out is None:
                continue
            self._send(node, out)
            for note in ep.sim.notes:
                log.info("%s", note)
            ep.sim.notes.clear()
        self.separation.observe(
            self.sim_time_s,
            {n.sysid: n.endpoint.sim.state.pos_enu for n in self._nodes},
        )

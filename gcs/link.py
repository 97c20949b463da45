"""MAVLink links to vehicles: UDP (connect or listen) and TCP, routed by sysid.

A :class:`Link` owns one socket and its own pymavlink dialect object
(``pymavlink.dialects.v20.common.MAVLink``: MAVLink 2, GCS sysid 255 / compid
190), never mavutil's process globals. Many vehicles may share one link: every
received frame is attributed to its source sysid, and :meth:`Link.send` sends a
message to the address that sysid last spoke from (or, before it has spoken,
to every configured remote; a vehicle ignores messages for other sysids).

:class:`Fleet` sits on top of one or more links: it keeps a sysid -> link
table, sends our HEARTBEAT at 1 Hz on every link, records when each vehicle's
heartbeat was last heard, and reports a vehicle whose heartbeats stopped for
:data:`LINK_LOSS_S` seconds. Every received frame can be handed to a tap (the
tlog writer).

Endpoint strings (``parse_endpoints``)::

    udp:127.0.0.1:14560            send to a vehicle's port (it answers us)
    udp:127.0.0.1:14560-14571      a block of vehicle ports
    udpin:127.0.0.1:14550          listen: vehicles push to this port (QGC style)
    tcp:127.0.0.1:5760             ArduPilot SITL serial0
    3=udp:127.0.0.1:14562          the same, pinned to sysid 3
"""

from __future__ import annotations

import contextlib
import queue
import re
import select
import socket
import threading
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

from pymavlink.dialects.v20 import common as mavlink2

from gcs.errors import LinkError, UsageError
from gcs.streams import StreamService

__all__ = [
    "GCS_COMPID",
    "GCS_SYSID",
    "HEARTBEAT_PERIOD_S",
    "LINK_LOSS_S",
    "Endpoint",
    "Fleet",
    "Link",
    "Received",
    "TcpLink",
    "UdpLink",
    "open_links",
    "parse_endpoints",
    "parse_signing_key",
]

GCS_SYSID = 255
GCS_COMPID = 190
HEARTBEAT_PERIOD_S = 1.0
LINK_LOSS_S = 3.0
_SIGNING_EPOCH_S = 1_420_070_400  # 2015-01-01 00:00 UTC

Kind = Literal["udp", "udpin", "tcp"]


@dataclass(frozen=True, slots=True, kw_only=True)
class Endpoint:
    """One transport address; ``sysid`` pins the vehicle expected there."""

    kind: Kind
    host: str
    port: int
    sysid: int | None = None

    def __str__(self) -> str:
        pin = f"{self.sysid}=" if self.sysid is not None else ""
        return f"{pin}{self.kind}:{self.host}:{self.port}"


_ENDPOINT = re.compile(
    r"^(?:(?P<sysid>\d+)=)?(?P<kind>udp|udpin|udpout|tcp):(?P<host>[^:]+):"
    r"(?P<lo>\d+)(?:-(?P<hi>\d+))?$"
)


def parse_endpoints(spec: str) -> tuple[Endpoint, ...]:
    """Parse a comma-separated endpoint list (see the module docstring).

    Raises
    ------
    UsageError
        Naming the bad element and the accepted forms.
    """
    out: list[Endpoint] = []
    for part in (p.strip() for p in spec.split(",")):
        if not part:
            continue
        m = _ENDPOINT.match(part)
        if m is None:
            raise UsageError(
                f"--vehicles: cannot read {part!r}; use udp:HOST:PORT[-PORT], "
                "udpin:HOST:PORT, tcp:HOST:PORT, optionally prefixed by SYSID="
            )
        kind: Kind = "udp" if m["kind"] == "udpout" else m["kind"]  # type: ignore[assignment]
        lo = int(m["lo"])
        hi = int(m["hi"]) if m["hi"] else lo
        if not 0 < lo <= hi < 65536:
            raise UsageError(f"--vehicles: bad port range in {part!r}")
        if hi > lo and (m["sysid"] or kind != "udp"):
            raise UsageError(
                f"--vehicles: {part!r}: a port range is only for plain udp: endpoints"
            )
        sysid = int(m["sysid"]) if m["sysid"] else None
        if sysid is not None and not 1 <= sysid <= 254:
            raise UsageError(f"--vehicles: sysid {sysid} in {part!r} is not 1..254")
        out.extend(
            Endpoint(kind=kind, host=m["host"], port=p, sysid=sysid)
            for p in range(lo, hi + 1)
        )
    if not out:
        raise UsageError("--vehicles: no endpoint given")
    return tuple(out)


def parse_signing_key(text: str | None) -> bytes | None:
    """A 32-byte MAVLink 2 signing key from 64 hex digits (None: no signing)."""
    if text is None:
        return None
    try:
        key = bytes.fromhex(text.strip())
    except ValueError:
        key = b""
    if len(key) != 32:
        raise UsageError("--signing-key must be 64 hex digits (a 32-byte key)")
    return key


@dataclass(frozen=True, slots=True)
class Received:
    """One decoded message with its raw frame, source and wall arrival time."""

    msg: Any
    frame: bytes
    sysid: int
    time_s: float


class _Capture:
    """File-like sink that keeps what the dialect object writes."""

    __slots__ = ("chunks",)

    def __init__(self) -> None:
        self.chunks: list[bytes] = []

    def write(self, buf: bytes) -> None:
        self.chunks.append(bytes(buf))


def _dialect(signing_key: bytes | None, link_id: int) -> tuple[Any, _Capture]:
    cap = _Capture()
    mav = mavlink2.MAVLink(cap, srcSystem=GCS_SYSID, srcComponent=GCS_COMPID)
    mav.robust_parsing = True
    if signing_key is not None:
        mav.signing.secret_key = signing_key
        mav.signing.sign_outgoing = True
        mav.signing.link_id = link_id
        mav.signing.timestamp = int((time.time() - _SIGNING_EPOCH_S) * 100_000)
        # Telemetry from a vehicle may be unsigned; we only sign what we send.
        mav.signing.allow_unsigned_callback = lambda _mav, _msg_id: True
    return mav, cap


class Link:
    """Base of the transports: one socket, one dialect object, routing by sysid."""

    name: str

    def __init__(self, *, signing_key: bytes | None = None, link_id: int = 0) -> None:
        self.mav, self._cap = _dialect(signing_key, link_id)
        self.sent_frames = 0
        self.bad_frames = 0
        self.sysids: set[int] = set()
        self._closing = threading.Event()
        self._reader: threading.Thread | None = None
        self.eof = False  # the peer closed the connection (TCP)

    # transport hooks -----------------------------------------------------
    def fileno(self) -> int:
        raise NotImplementedError

    def _read(self) -> list[tuple[bytes, Any]]:
        raise NotImplementedError

    def _write(self, data: bytes, sysid: int | None) -> None:
        raise NotImplementedError

    def _close_socket(self) -> None:
        raise NotImplementedError

    def close(self) -> None:
        """Stop the reader thread (if any), then close the socket."""
        self._closing.set()
        if self._reader is not None:
            self._reader.join(timeout=2.0)
            self._reader = None
        self._close_socket()

    def start_reader(self, inbox: queue.SimpleQueue[tuple[Link, bytes, Any]]) -> None:
        """Drain the socket on a daemon thread into ``inbox``.

        The kernel's receive buffer is then emptied even while the driver is
        busy (an fsync per journal line, a slow terminal), so bursts from many
        vehicles are not dropped; decoding stays on the driver's thread.
        """

        def loop() -> None:
            while not self._closing.is_set() and not self.eof:
                try:
                    ready, _, _ = select.select([self.fileno()], [], [], 0.1)
                except (OSError, ValueError):
                    return
                if ready:
                    try:
                        chunks = self._read()
                    except OSError:
                        return
                    for data, addr in chunks:
                        inbox.put((self, data, addr))

        self._reader = threading.Thread(
            target=loop, name=f"link {self.name}", daemon=True
        )
        self._reader.start()

    # common ----------------------------------------------------------------
    def pack(self, msg: Any) -> bytes:
        """Encode ``msg`` (signed when a key is set) into one frame."""
        self.mav.send(msg)
        chunks, self._cap.chunks = self._cap.chunks, []
        return b"".join(chunks)

    def send(self, msg: Any, sysid: int | None = None) -> bytes:
        """Send ``msg`` towards vehicle ``sysid`` (None: every known peer)."""
        frame = self.pack(msg)
        self._write(frame, sysid)
        self.sent_frames += 1
        return frame

    def receive(self, now_s: float) -> list[Received]:
        """Decode whatever the socket holds now (never blocks; no reader thread)."""
        out: list[Received] = []
        for data, addr in self._read():
            out.extend(self.decode(data, addr, now_s))
        return out

    def decode(self, data: bytes, addr: Any, now_s: float) -> list[Received]:
        """Decode one datagram (or TCP chunk) from ``addr``."""
        out: list[Received] = []
        try:
            msgs = self.mav.parse_buffer(data) or []
        except mavlink2.MAVError:
            self.bad_frames += 1
            return out
        for msg in msgs:
            if msg.get_type() == "BAD_DATA":
                self.bad_frames += 1
                continue
            sysid = int(msg.get_srcSystem())
            if sysid == GCS_SYSID:
                continue
            self._learn(sysid, addr)
            self.sysids.add(sysid)
            out.append(Received(msg, bytes(msg.get_msgbuf()), sysid, now_s))
        return out

    def _learn(self, sysid: int, addr: Any) -> None:
        return None


class UdpLink(Link):
    """UDP: send to vehicle ports (``remotes``) and/or listen on ``bind``."""

    def __init__(
        self,
        *,
        remotes: Sequence[tuple[str, int]] = (),
        bind: tuple[str, int] = ("127.0.0.1", 0),
        signing_key: bytes | None = None,
        link_id: int = 0,
    ) -> None:
        super().__init__(signing_key=signing_key, link_id=link_id)
        self.remotes = tuple(remotes)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 21)
            self.sock.bind(bind)
        except OSError as err:
            self.sock.close()
            raise LinkError(
                f"cannot bind udp {bind[0]}:{bind[1]} ({err.strerror}); "
                "is another ground station using it?"
            ) from None
        self.sock.setblocking(False)
        self.peers: dict[int, tuple[str, int]] = {}
        self.name = (
            f"udp:{self.remotes[0][0]}:{self.remotes[0][1]}"
            + (f"+{len(self.remotes) - 1}" if len(self.remotes) > 1 else "")
            if self.remotes
            else f"udpin:{bind[0]}:{self.port}"
        )

    @property
    def port(self) -> int:
        return int(self.sock.getsockname()[1])

    def fileno(self) -> int:
        return self.sock.fileno()

    def _read(self) -> list[tuple[bytes, Any]]:
        out: list[tuple[bytes, Any]] = []
        for _ in range(256):
            try:
                data, addr = self.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                break
            except ConnectionRefusedError:
                continue  # ICMP port unreachable from an earlier send
            out.append((data, addr))
        return out

    def _learn(self, sysid: int, addr: Any) -> None:
        self.peers[sysid] = (str(addr[0]), int(addr[1]))

    def _write(self, data: bytes, sysid: int | None) -> None:
        if sysid is not None and sysid in self.peers:
            addrs: Iterable[tuple[str, int]] = (self.peers[sysid],)
        else:
            addrs = set(self.remotes) | set(self.peers.values())
        for addr in addrs:
            with contextlib.suppress(OSError):
                self.sock.sendto(data, addr)

    def _close_socket(self) -> None:
        self.sock.close()


class TcpLink(Link):
    """TCP client (ArduPilot SITL style ``tcp:127.0.0.1:5760``)."""

    def __init__(
        self,
        host: str,
        port: int,
        *,
        signing_key: bytes | None = None,
        link_id: int = 0,
        connect_timeout_s: float = 5.0,
    ) -> None:
        super().__init__(signing_key=signing_key, link_id=link_id)
        self.name = f"tcp:{host}:{port}"
        try:
            self.sock = socket.create_connection((host, port), connect_timeout_s)
        except OSError as err:
            raise LinkError(
                f"cannot connect to {self.name} ({err.strerror or err}); "
                "is the vehicle or SITL running?"
            ) from None
        self.sock.setblocking(False)

    def fileno(self) -> int:
        return self.sock.fileno()

    def _read(self) -> list[tuple[bytes, Any]]:
        chunks: list[tuple[bytes, Any]] = []
        while True:
            try:
                data = self.sock.recv(65536)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                data = b""
            if not data:
                self.eof = True
                break
            chunks.append((data, None))
        return chunks

    def _write(self, data: bytes, sysid: int | None) -> None:
        with contextlib.suppress(OSError):
            self.sock.sendall(data)

    def _close_socket(self) -> None:
        self.sock.close()


def open_links(
    endpoints: Sequence[Endpoint], *, signing_key: bytes | None = None
) -> list[Link]:
    """One link per distinct transport: all ``udp:`` remotes share one socket."""
    links: list[Link] = []
    remotes = [(e.host, e.port) for e in endpoints if e.kind == "udp"]
    try:
        if remotes:
            links.append(
                UdpLink(remotes=remotes, signing_key=signing_key, link_id=len(links))
            )
        for e in endpoints:
            if e.kind == "udpin":
                links.append(
                    UdpLink(
                        bind=(e.host, e.port),
                        signing_key=signing_key,
                        link_id=len(links),
                    )
                )
            elif e.kind == "tcp":
                links.append(
                    TcpLink(e.host, e.port, signing_key=signing_key, link_id=len(links))
                )
    except BaseException:
        for link in links:
            link.close()
        raise
    return links


Tap = Callable[[float, bytes], None]


@dataclass(slots=True)
class _Peer:
    link: Link
    first_s: float
    last_heartbeat_s: float | None = None
    heartbeat: Any = None
    lost_reported: bool = False


@dataclass(slots=True)
class Fleet:
    """The links of one ground-station session, routed by vehicle sysid.

    ``clock`` is injected (wall monotonic seconds by default) so tests can
    drive heartbeat and loss timing.
    """

    links: list[Link]
    clock: Callable[[], float] = time.monotonic
    tap: Tap | None = None
    streams: StreamService | None = None
    """Asks each vehicle for the telemetry the gcs relies on (gcs.streams)."""
    peers: dict[int, _Peer] = field(default_factory=dict)
    _next_heartbeat_s: float = 0.0
    _inbox: queue.SimpleQueue[tuple[Link, bytes, Any]] = field(
        default_factory=queue.SimpleQueue
    )

    def __post_init__(self) -> None:
        for link in self.links:
            link.start_reader(self._inbox)

    def close(self) -> None:
        for link in self.links:
            link.close()

    def __enter__(self) -> Fleet:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def send(self, msg: Any, sysid: int) -> None:
        """Send ``msg`` to vehicle ``sysid`` over its link (every link if unknown)."""
        peer = self.peers.get(sysid)
        links = [peer.link] if peer is not None else self.links
        for link in links:
            frame = link.send(msg, sysid)
            if self.tap is not None:
                self.tap(time.time(), frame)

    def heartbeat_due(self, now_s: float) -> bool:
        return now_s >= self._next_heartbeat_s

    def send_heartbeat(self, now_s: float) -> None:
        """Our 1 Hz GCS heartbeat on every link, to every peer and remote."""
        self._next_heartbeat_s = now_s + HEARTBEAT_PERIOD_S
        hb = mavlink2.MAVLink_heartbeat_message(
            type=mavlink2.MAV_TYPE_GCS,
            autopilot=mavlink2.MAV_AUTOPILOT_INVALID,
            base_mode=0,
            custom_mode=0,
            system_status=mavlink2.MAV_STATE_ACTIVE,
            mavlink_version=3,
        )
        for link in self.links:
            frame = link.send(hb, None)
            if self.tap is not None:
                self.tap(time.time(), frame)

    def poll(self, timeout_s: float) -> list[Received]:
        """Wait up to ``timeout_s`` for traffic; heartbeats go out when due."""
        now = self.clock()
        if self.heartbeat_due(now):
            self.send_heartbeat(now)
        chunks: list[tuple[Link, bytes, Any]] = []
        try:
            chunks.append(self._inbox.get(timeout=max(0.0, timeout_s)))
            while len(chunks) < 2048:
                chunks.append(self._inbox.get_nowait())
        except queue.Empty:
            pass
        now = self.clock()
        wall = time.time()
        out: list[Received] = []
        for link, data, addr in chunks:
            for rec in link.decode(data, addr, now):
                out.append(rec)
                if self.tap is not None:
                    self.tap(wall, rec.frame)
                peer = self.peers.get(rec.sysid)
                if peer is None:
                    peer = self.peers[rec.sysid] = _Peer(link=link, first_s=now)
                if rec.msg.get_type() == "HEARTBEAT":
                    restored = (
                        peer.last_heartbeat_s is not None
                        and now - peer.last_heartbeat_s >= LINK_LOSS_S
                    )
                    peer.last_heartbeat_s = now
                    peer.heartbeat = rec.msg
                    peer.lost_reported = False
                    if restored and self.streams is not None:
                        for msg in self.streams.on_link_restored(rec.sysid, now):
                            self.send(msg, rec.sysid)
                if self.streams is not None:
                    for msg in self.streams.on_message(rec.sysid, rec.msg, now):
                        self.send(msg, rec.sysid)
        if self.streams is not None:
            for sysid, msg in list(self.streams.poll(now)):
                self.send(msg, sysid)
        return out

    def heartbeat_of(self, sysid: int) -> Any:
        peer = self.peers.get(sysid)
        return None if peer is None else peer.heartbeat

    def silent_s(self, sysid: int, now_s: float) -> float | None:
        """Seconds since ``sysid``'s last heartbeat (None: never heard)."""
        peer = self.peers.get(sysid)
        if peer is None or peer.last_heartbeat_s is None:
            return None
        return now_s - peer.last_heartbeat_s

    def lost(self, now_s: float) -> list[int]:
        """Vehicles silent for :data:`LINK_LOSS_S` or more, each reported once."""
        out: list[int] = []
        for sysid, peer in self.peers.items():
            if peer.last_heartbeat_s is None or peer.lost_reported:
                continue
            if now_s - peer.last_heartbeat_s >= LINK_LOSS_S:
                peer.lost_reported = True
                out.append(sysid)
        return out

    def wait_heartbeats(
        self,
        sysids: Iterable[int] | None,
        *,
        timeout_s: float,
        count: int | None = None,
        on_message: Callable[[Received], None] | None = None,
    ) -> dict[int, Any]:
        """Wait until every sysid in ``sysids`` (or ``count`` vehicles) has sent
        a heartbeat; returns sysid -> HEARTBEAT for those heard."""
        want = None if sysids is None else set(sysids)
        deadline = self.clock() + timeout_s
        while True:
            for rec in self.poll(0.05):
                if on_message is not None:
                    on_message(rec)
            heard = {
                s: p.heartbeat for s, p in self.peers.items() if p.heartbeat is not None
            }
            if want is not None and want <= set(heard):
                return heard
            if want is None and count is not None and len(heard) >= count:
                return heard
            if self.clock() >= deadline:
                return heard

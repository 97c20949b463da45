"""MAVLink links to vehicles: UDP (connect or listen), TCP and in memory,
routed by sysid.

A :class:`Link` owns one transport and its own dialect object
(:class:`gcs.signing.SigningDialect`, the generated MAVLink 2 ``common``
dialect signing as the gcs does; GCS sysid :data:`~gcs.mavlink.GCS_SYSID` /
compid :data:`~gcs.mavlink.GCS_COMPID`), never mavutil's process globals.
Many vehicles may share one link: every received frame is attributed to its
source sysid, and :meth:`Link.send` sends a message to the address that sysid
is routed to (or, before it has spoken, to every configured remote; a vehicle
ignores messages for other sysids). A sysid is routed to the first address
it speaks from; frames claiming it from another address are a stranger's
and dropped (:meth:`UdpLink._admit` says when the route moves instead). With
a signing key only frames signed with it are taken, and only those route.

:class:`MemoryLink` is the in-process transport (tests, and drivers run
against simulated vehicles): the same packed, signed MAVLink bytes, handed to
and taken from a :class:`MemoryPeer` in the same thread, with no socket and no
reader thread. Time on such a link is a :class:`VirtualClock` shared with the
peer, which moves only when the fleet polls.

:class:`Fleet` sits on top of one or more links: it keeps a sysid -> link
table, sends our HEARTBEAT at 1 Hz on every link, records when each vehicle's
heartbeat was last heard, and reports a vehicle whose heartbeats stopped for
:data:`LINK_LOSS_S` seconds. Every received frame can be handed to a tap (the
tlog writer). Over sockets, :meth:`Fleet.poll` waits (wall time) for what the
reader threads queue; over memory links it steps the peers on the virtual
clock, event by event, up to the same timeout, so a driver loop written as
``while fleet.clock() < deadline: fleet.poll(0.05)`` runs unchanged on both
and in virtual time costs only the work done.

Endpoint strings (``parse_endpoints``)::

    udp:127.0.0.1:14560            send to a vehicle's port (it answers us)
    udp:127.0.0.1:14560-14571      a block of vehicle ports
    udpin:127.0.0.1:14550          listen: vehicles push to this port (QGC style)
    tcp:127.0.0.1:5760             ArduPilot SITL serial0
    3=udp:127.0.0.1:14562          the same, pinned to sysid 3
"""

from __future__ import annotations

import contextlib
import math
import queue
import re
import select
import socket
import threading
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Literal, Protocol, TypeAlias

from pymavlink.dialects.v20 import common as mavlink2

from gcs import mavlink
from gcs.errors import LinkError, UsageError
from gcs.frames import FrameDecoder
from gcs.mavlink import GCS_COMPID, GCS_SYSID, Message
from gcs.signing import SigningCounters, SigningDialect
from gcs.streams import StreamService

__all__ = [
    "GCS_COMPID",
    "GCS_SYSID",
    "HEARTBEAT_PERIOD_S",
    "LINK_LOSS_S",
    "Address",
    "AddressChange",
    "Endpoint",
    "Fleet",
    "Heartbeat",
    "Link",
    "LinkReport",
    "MemoryLink",
    "MemoryPeer",
    "Received",
    "TcpLink",
    "UdpLink",
    "VirtualClock",
    "open_links",
    "parse_endpoints",
    "parse_signing_key",
]

HEARTBEAT_PERIOD_S = 1.0
LINK_LOSS_S = 3.0

Kind = Literal["udp", "udpin", "tcp"]
Address: TypeAlias = tuple[str, int] | None
"""Where a datagram came from (UDP); None on a stream or in-memory link."""
Heartbeat: TypeAlias = mavlink2.MAVLink_heartbeat_message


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
    """One decoded message with its raw frame, source and arrival time (s, on
    the fleet's clock).

    ``routable`` is False for a frame that may not speak for its sysid: an
    unsigned allow-listed frame on a signing link (:data:`gcs.signing.UNSIGNED_ALLOWED`).
    It is passed on for what it says, but it neither creates nor moves a
    vehicle's route.
    """

    msg: Message
    frame: bytes
    sysid: int
    time_s: float
    routable: bool = True


@dataclass(frozen=True, slots=True)
class AddressChange:
    """A sysid heard from a second address (UDP), reported once per address.

    ``followed``: the route moved to ``new`` (a signed frame from it, or the
    configured remote replacing an address it had not been told); otherwise
    frames from ``new`` are dropped as a stranger's.
    """

    sysid: int
    old: tuple[str, int]
    new: tuple[str, int]
    followed: bool

    def __str__(self) -> str:
        what = "now routed there" if self.followed else "its frames from there dropped"
        return (
            f"sysid {self.sysid} spoke from udp:{self.new[0]}:{self.new[1]}, not "
            f"udp:{self.old[0]}:{self.old[1]} ({what})"
        )


@dataclass(frozen=True, slots=True, kw_only=True)
class LinkReport:
    """What a fleet's links refused: by signing (``signing``; ``keyed``: a
    key was in use), as a stranger's (``strangers`` frames, ``changes``),
    or as invalid (``bad_frames``)."""

    signing: SigningCounters
    keyed: bool
    strangers: int
    changes: tuple[AddressChange, ...]
    bad_frames: int

    @property
    def rejected(self) -> int:
        return self.signing.rejected + self.strangers + self.bad_frames

    def lines(self) -> list[str]:
        """One line per kind of refusal seen (none: no lines)."""
        out: list[str] = []
        if self.keyed:
            out.append(f"signing: {self.signing.describe()}")
        if self.strangers:
            out.append(
                f"{self.strangers} frames dropped from addresses that are not "
                "their vehicle's"
            )
        out.extend(str(c) for c in self.changes)
        if self.bad_frames:
            out.append(f"{self.bad_frames} invalid frames dropped (bad CRC, garbage)")
        return out


class _Capture:
    """File-like sink that keeps what the dialect object writes."""

    __slots__ = ("chunks",)

    def __init__(self) -> None:
        self.chunks: list[bytes] = []

    def write(self, buf: bytes) -> None:
        self.chunks.append(bytes(buf))


def _dialect(
    signing_key: bytes | None, link_id: int
) -> tuple[SigningDialect, _Capture]:
    cap = _Capture()
    mav = SigningDialect(cap, key=signing_key, link_id=link_id, unix_s=time.time())
    return mav, cap


class Link:
    """Base of the transports: one socket, one dialect object, routing by sysid."""

    name: str
    datagrams = False
    """Each read is a datagram of whole frames (UDP, memory), not a byte
    stream (TCP) whose frames may be cut across reads."""

    def __init__(self, *, signing_key: bytes | None = None, link_id: int = 0) -> None:
        self.mav, self._cap = _dialect(signing_key, link_id)
        self.frames = FrameDecoder(self.mav)  # parses with the link's own dialect
        self.sent_frames = 0
        self.sysids: set[int] = set()
        self.strangers = 0
        """Frames dropped because their sysid speaks from another address."""
        self.changes: list[AddressChange] = []
        """Sysids heard from a second address, in order (UDP links)."""
        self._closing = threading.Event()
        self._reader: threading.Thread | None = None
        self.eof = False  # the peer closed the connection (TCP)

    # transport hooks -----------------------------------------------------
    def fileno(self) -> int:
        raise NotImplementedError

    def _read(self) -> list[tuple[bytes, Address]]:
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

    def start_reader(
        self, inbox: queue.SimpleQueue[tuple[Link, bytes, Address]]
    ) -> None:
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
    def pack(self, msg: Message) -> bytes:
        """Encode ``msg`` (signed when a key is set) into one frame."""
        self.mav.send(msg)
        chunks, self._cap.chunks = self._cap.chunks, []
        return b"".join(chunks)

    def send(self, msg: Message, sysid: int | None = None) -> bytes:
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

    @property
    def bad_frames(self) -> int:
        """Frames dropped as invalid (bad CRC, garbage between frames)."""
        return self.frames.bad_frames

    @property
    def signing(self) -> SigningCounters:
        """What the signing check accepted and refused on this link."""
        return self.mav.counters

    def signing_hint(self, sysid: int) -> str | None:
        """Why ``sysid`` may be ignoring us, if signing explains it."""
        sender = self.mav.senders.get(sysid)
        return None if sender is None else sender.hint(self.mav.keyed)

    def decode(self, data: bytes, addr: Address, now_s: float) -> list[Received]:
        """Decode one datagram (or TCP chunk) from ``addr``.

        With :class:`gcs.frames.FrameDecoder`, the gcs's one frame parser, on
        the link's dialect object (its signing policy, :mod:`gcs.signing`, and
        the tail of a frame a TCP chunk cut). Invalid frames, frames refused
        by signing and frames of a message id the common dialect does not
        know are counted there and dropped (the last kept for
        :class:`Fleet`'s tap, the tlog); so are our own frames (sysid
        :data:`~gcs.mavlink.GCS_SYSID`) echoed back, and frames a UDP link
        takes for a stranger's (:meth:`UdpLink._admit`).
        """
        out: list[Received] = []
        keyed = self.mav.keyed
        for msg in self.frames.decode(data, datagram=self.datagrams):
            sysid = msg.get_srcSystem()
            if sysid == GCS_SYSID:
                continue
            authentic = bool(getattr(msg, "_signed", False))
            if not self._admit(sysid, addr, authentic=authentic):
                continue
            routable = authentic or not keyed
            if routable:
                self.sysids.add(sysid)
            out.append(Received(msg, bytes(msg.get_msgbuf()), sysid, now_s, routable))
        return out

    def _admit(self, sysid: int, addr: Address, *, authentic: bool) -> bool:
        """Whether a frame claiming ``sysid`` from ``addr`` is taken (and
        learn its route); only UDP links have addresses to judge."""
        return True


class UdpLink(Link):
    """UDP: send to vehicle ports (``remotes``) and/or listen on ``bind``."""

    datagrams = True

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
        self._remote_set = frozenset(self.remotes)
        self._reported: set[tuple[int, tuple[str, int]]] = set()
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

    def _read(self) -> list[tuple[bytes, Address]]:
        out: list[tuple[bytes, Address]] = []
        for _ in range(256):
            try:
                data, addr = self.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                break
            except ConnectionRefusedError:
                continue  # ICMP port unreachable from an earlier send
            out.append((data, (str(addr[0]), int(addr[1]))))
        return out

    def _admit(self, sysid: int, addr: Address, *, authentic: bool) -> bool:
        """Route ``sysid`` to the first address it speaks from; refuse its
        frames from any other.

        A vehicle answers from the port it is reached at, so a second address
        claiming the same sysid is a stranger, and its frames are dropped
        (counted in :attr:`strangers`, reported once in :attr:`changes`).
        Two exceptions move the route: a frame signed with our key (a
        signing link only routes on those), and, on a link told where its
        vehicles are (``remotes``), a configured remote replacing an address
        that is not one.
        """
        if addr is None:
            return True
        keyed = self.mav.keyed
        if keyed and not authentic:
            return True  # passed on (allow-listed), routes nothing
        known = self.peers.get(sysid)
        if known is None or known == addr:
            self.peers[sysid] = addr
            return True
        follow = (keyed and authentic) or (
            addr in self._remote_set and known not in self._remote_set
        )
        if (sysid, addr) not in self._reported:
            self._reported.add((sysid, addr))
            self.changes.append(AddressChange(sysid, known, addr, follow))
        if follow:
            self.peers[sysid] = addr
            return True
        self.strangers += 1
        return False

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

    def _read(self) -> list[tuple[bytes, Address]]:
        chunks: list[tuple[bytes, Address]] = []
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


class VirtualClock:
    """Monotonic seconds that move only when told: the time of memory links.

    Call it for the time (it stands in for ``time.monotonic``). A
    :class:`Fleet` over memory links moves it forward as it polls; a test may
    move it too. It never runs backwards.
    """

    __slots__ = ("_now_s",)

    def __init__(self, start_s: float = 0.0) -> None:
        self._now_s = float(start_s)

    def __call__(self) -> float:
        return self._now_s

    def __repr__(self) -> str:
        return f"VirtualClock({self._now_s!r})"

    def advance_to(self, t_s: float) -> None:
        """Move to ``t_s`` (no-op if that is not later than now)."""
        if t_s > self._now_s:
            self._now_s = float(t_s)

    def advance(self, dt_s: float) -> None:
        """Move ``dt_s`` seconds forward.

        Raises
        ------
        ValueError
            ``dt_s`` is negative or not finite.
        """
        if not (math.isfinite(dt_s) and dt_s >= 0):
            raise ValueError(f"a clock only moves forward, got dt_s={dt_s}")
        self._now_s += dt_s


class MemoryPeer(Protocol):
    """The far end of a :class:`MemoryLink`: vehicles run in this process.

    It runs on ``clock`` (shared with the link's fleet) and only when asked:
    :meth:`advance` runs it to a time; it must not act on its own between
    calls. ``tests/memory_sim.py`` puts the simulator's vehicles behind it.
    """

    @property
    def clock(self) -> VirtualClock:
        """The time the peer runs on."""
        ...

    def deliver(self, data: bytes, sysid: int | None) -> None:
        """Bytes the gcs sent now, towards vehicle ``sysid`` (None: every one)."""
        ...

    def collect(self) -> list[bytes]:
        """Bytes the peer has sent to the gcs since the last call (due by now)."""
        ...

    def advance(self, until_s: float) -> None:
        """Handle what was delivered and run everything due up to ``until_s``."""
        ...

    def next_event_s(self) -> float:
        """When the peer next does something, after everything due by the
        last :meth:`advance` (a tick, a delayed frame; inf: nothing)."""
        ...


class MemoryLink(Link):
    """An in-process link: real MAVLink bytes to and from a :class:`MemoryPeer`.

    Frames are packed (and signed, with ``signing_key``) by this link's own
    dialect object and decoded by it, exactly as over a socket; only the
    transport differs: no socket, no reader thread, and time is the peer's
    :class:`VirtualClock`. A :class:`Fleet` of memory links must run on that
    clock: ``Fleet([link], clock=link.clock)``.
    """

    datagrams = True  # the peer hands over datagrams, as a UDP socket would

    def __init__(
        self,
        peer: MemoryPeer,
        *,
        signing_key: bytes | None = None,
        link_id: int = 0,
        name: str = "memory",
    ) -> None:
        super().__init__(signing_key=signing_key, link_id=link_id)
        self.peer = peer
        self.name = name

    @property
    def clock(self) -> VirtualClock:
        return self.peer.clock

    def start_reader(
        self, inbox: queue.SimpleQueue[tuple[Link, bytes, Address]]
    ) -> None:
        raise LinkError(f"{self.name} is an in-process link: it has no reader thread")

    def _read(self) -> list[tuple[bytes, Address]]:
        return [(data, None) for data in self.peer.collect()]

    def _write(self, data: bytes, sysid: int | None) -> None:
        self.peer.deliver(data, sysid)

    def _close_socket(self) -> None:
        return None

    def pump(self, until_s: float) -> None:
        """Let the peer handle what we sent and run up to ``until_s``."""
        self.peer.advance(until_s)

    def next_event_s(self) -> float:
        """When the peer next does something (inf: nothing scheduled)."""
        return self.peer.next_event_s()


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
    heartbeat: Heartbeat | None = None
    lost_reported: bool = False


_Chunk: TypeAlias = tuple[Link, bytes, Address]


@dataclass(slots=True)
class Fleet:
    """The links of one ground-station session, routed by vehicle sysid.

    ``clock`` is injected (wall monotonic seconds by default) so tests can
    drive heartbeat and loss timing. Over memory links (:class:`MemoryLink`)
    it must be their peers' :class:`VirtualClock`, which :meth:`poll` then
    moves.

    Raises
    ------
    ValueError
        Memory and socket links mixed, or memory links with another clock.
    """

    links: list[Link]
    clock: Callable[[], float] = time.monotonic
    tap: Tap | None = None
    streams: StreamService | None = None
    """Asks each vehicle for the telemetry the gcs relies on (gcs.streams)."""
    peers: dict[int, _Peer] = field(default_factory=dict)
    _next_heartbeat_s: float = 0.0
    _inbox: queue.SimpleQueue[_Chunk] = field(default_factory=queue.SimpleQueue)
    _memory: list[MemoryLink] = field(default_factory=list, init=False)
    _virtual: VirtualClock | None = field(default=None, init=False)

    def __post_init__(self) -> None:
        memory = [link for link in self.links if isinstance(link, MemoryLink)]
        if memory:
            if len(memory) != len(self.links):
                raise ValueError("a Fleet runs memory links or socket links, not both")
            clock = self.clock
            if not isinstance(clock, VirtualClock) or any(
                link.clock is not clock for link in memory
            ):
                raise ValueError(
                    "a Fleet of memory links runs on their peers' VirtualClock: "
                    "pass clock=link.clock"
                )
            self._memory = memory
            self._virtual = clock
            return
        for link in self.links:
            link.start_reader(self._inbox)

    def close(self) -> None:
        for link in self.links:
            link.close()

    def __enter__(self) -> Fleet:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def virtual(self) -> bool:
        """The links are in memory: :meth:`poll` moves the virtual clock."""
        return self._virtual is not None

    def send(self, msg: Message, sysid: int) -> None:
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
        hb = mavlink.heartbeat()
        for link in self.links:
            frame = link.send(hb, None)
            if self.tap is not None:
                self.tap(time.time(), frame)

    def poll(self, timeout_s: float) -> list[Received]:
        """Wait up to ``timeout_s`` for traffic; heartbeats go out when due.

        Over memory links "waiting" is stepping the peers on the virtual
        clock, from one of their events to the next, until one sends
        something or ``timeout_s`` has passed on that clock.
        """
        now = self.clock()
        if self.heartbeat_due(now):
            self.send_heartbeat(now)
        chunks = self._step(timeout_s) if self.virtual else self._wait(timeout_s)
        now = self.clock()
        wall = time.time()
        out: list[Received] = []
        for link, data, addr in chunks:
            received = link.decode(data, addr, now)
            if self.tap is not None:
                # Frames of ids the common dialect lacks (ArduPilot's own
                # messages) are unverified, so they route nothing; the tlog
                # still records them, as every ground station's does.
                for frame in link.frames.take_unknown():
                    self.tap(wall, frame)
            else:
                link.frames.take_unknown()
            for rec in received:
                out.append(rec)
                if self.tap is not None:
                    self.tap(wall, rec.frame)
                if not rec.routable:
                    continue
                peer = self.peers.get(rec.sysid)
                if peer is None:
                    peer = self.peers[rec.sysid] = _Peer(link=link, first_s=now)
                if isinstance(rec.msg, mavlink2.MAVLink_heartbeat_message):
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

    def _wait(self, timeout_s: float) -> list[_Chunk]:
        """What the reader threads queue within ``timeout_s`` (wall time)."""
        chunks: list[_Chunk] = []
        try:
            chunks.append(self._inbox.get(timeout=max(0.0, timeout_s)))
            while len(chunks) < 2048:
                chunks.append(self._inbox.get_nowait())
        except queue.Empty:
            pass
        return chunks

    def _step(self, timeout_s: float) -> list[_Chunk]:
        """Run the memory links' peers on the virtual clock, event by event,
        until they send something or ``timeout_s`` has passed on it."""
        clock = self._virtual
        assert clock is not None
        end = clock() + max(0.0, timeout_s)
        while True:
            now = clock()
            for link in self._memory:
                link.pump(now)
            chunks: list[_Chunk] = [
                (link, data, addr)
                for link in self._memory
                for data, addr in link._read()
            ]
            if chunks or now >= end:
                return chunks
            nxt = min(link.next_event_s() for link in self._memory)
            # A peer must schedule past what it just ran; never spin on it.
            clock.advance_to(min(nxt, end) if nxt > now else end)

    def signing_hint(self, sysid: int) -> str | None:
        """Why ``sysid`` may be ignoring us or unheard, if signing explains it
        (:meth:`gcs.signing.SenderSigning.hint`)."""
        for link in self.links:
            hint = link.signing_hint(sysid)
            if hint is not None:
                return hint
        return None

    @property
    def signing(self) -> SigningCounters:
        """The signing counters of all links together."""
        total = SigningCounters()
        for link in self.links:
            total.add(link.signing)
        return total

    @property
    def strangers(self) -> int:
        """Frames dropped on all links as a stranger's (another address)."""
        return sum(link.strangers for link in self.links)

    def address_changes(self) -> list[AddressChange]:
        """Every sysid heard from a second address, on any link."""
        return [c for link in self.links for c in link.changes]

    def report(self) -> LinkReport:
        """What the links refused so far."""
        return LinkReport(
            signing=self.signing,
            keyed=any(link.mav.keyed for link in self.links),
            strangers=self.strangers,
            changes=tuple(self.address_changes()),
            bad_frames=sum(link.bad_frames for link in self.links),
        )

    def heartbeat_of(self, sysid: int) -> Heartbeat | None:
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
    ) -> dict[int, Heartbeat]:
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

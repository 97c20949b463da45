"""A session with the planned vehicles: connect, check, upload, verify.

:func:`connect` opens the links of an endpoints spec (``gcs.link``), waits for
each planned vehicle's heartbeat and refuses, before anything is sent, a
vehicle whose sysid or autopilot does not match the plan
(:func:`check_vehicles`); :func:`join` does the same over links the caller
opened (memory links in tests). :func:`upload_missions` uploads every mission
concurrently (``gcs.mission_client``), then each vehicle's geofence
(:mod:`gcs.fence`: the polygon as a fence plan, mission_type 1, then the
ceiling and the switches as parameters, each read back from the vehicle's
answer); :func:`verify_missions` reads each mission and fence back (and the
fence parameters) and compares them with the plan. ``gcs upload``,
``gcs fly`` and ``gcs run`` are built on them.

Progress is the caller's: ``say`` gets one line of text per event (the
command line prints it to stderr), ``progress`` the transfers at most twice a
second with a label (``upload``, ``verify``) to draw them live.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

from gcs.errors import (
    GcsError,
    LinkTimeoutError,
    MissionFailedError,
    MissionMismatchError,
    SigningError,
    UsageError,
    VehicleMismatchError,
)
from gcs.fence import (
    CEILING_HEADROOM_M,
    FENCE_MISSION_TYPE,
    Fence,
    compare_fences,
    fence_params,
    fleet_fences,
)
from gcs.flight import FlightPlan, autopilot_id
from gcs.link import (
    Endpoint,
    Fleet,
    Link,
    Received,
    Tap,
    UdpLink,
    open_links,
    parse_endpoints,
)
from gcs.mission_client import (
    Download,
    ParamWrite,
    Timeouts,
    Transfer,
    Upload,
    compare_missions,
    run_transfers,
)
from gcs.streams import StreamService, wanted_intervals

__all__ = [
    "DEFAULT_BASE_PORT",
    "LinkOptions",
    "Progress",
    "Say",
    "check_vehicles",
    "connect",
    "default_endpoints",
    "fences_of",
    "join",
    "quiet",
    "upload_fences",
    "upload_missions",
    "upload_plan",
    "verify_fences",
    "verify_missions",
]

DEFAULT_BASE_PORT = 14560

Say = Callable[[str], None]
"""Where a library function's progress text goes (one line per call)."""

Progress = Callable[[str, Mapping[int, Transfer]], None]
"""``(label, sysid -> transfer)``: the mission transfers while they run."""


def quiet(text: str) -> None:
    """A :data:`Say` that drops the text (the default of the library)."""


@dataclass(frozen=True, slots=True, kw_only=True)
class LinkOptions:
    """How to reach the planned vehicles.

    ``vehicles`` is an endpoints spec (:func:`gcs.link.parse_endpoints`; None:
    :func:`default_endpoints`), ``signing_key`` a 32-byte MAVLink 2 key (None:
    unsigned), ``connect_timeout_s`` how long to wait for every heartbeat.
    """

    vehicles: str | None = None
    signing_key: bytes | None = None
    connect_timeout_s: float = 10.0


def default_endpoints(fp: FlightPlan) -> str:
    """One loopback UDP port per planned vehicle, from :data:`DEFAULT_BASE_PORT`."""
    n = len(fp.sysids)
    return f"udp:127.0.0.1:{DEFAULT_BASE_PORT}-{DEFAULT_BASE_PORT + n - 1}"


def connect(
    fp: FlightPlan,
    link: LinkOptions,
    *,
    tap: Tap | None = None,
    on_message: Callable[[Received], None] | None = None,
    position_hz: float | None = None,
    speedup: float = 1.0,
) -> Fleet:
    """Open the links and wait for the vehicles; check them against the plan.

    Like QGroundControl and MAVProxy, the fleet asks every planned vehicle for
    the telemetry the gcs relies on as soon as it hears it (``gcs.streams``;
    GLOBAL_POSITION_INT at ``position_hz``, default 5 Hz), and again after a
    reboot or a link that comes back. ``speedup``: the vehicles' clock rate
    against the wall clock (a simulator's); the streams are asked slower
    above :data:`gcs.streams.MAX_WALL_HZ` wall messages a second.

    Raises
    ------
    VehicleMismatchError
        A vehicle answered with a sysid or autopilot the plan does not have.
    LinkTimeoutError
        A planned vehicle sent no heartbeat within ``link.connect_timeout_s``.
    """
    endpoints = parse_endpoints(link.vehicles or default_endpoints(fp))
    return join(
        fp,
        open_links(endpoints, signing_key=link.signing_key),
        endpoints=endpoints,
        timeout_s=link.connect_timeout_s,
        tap=tap,
        on_message=on_message,
        position_hz=position_hz,
        speedup=speedup,
    )


def join(
    fp: FlightPlan,
    links: list[Link],
    *,
    endpoints: Sequence[Endpoint] = (),
    clock: Callable[[], float] = time.monotonic,
    timeout_s: float,
    tap: Tap | None = None,
    on_message: Callable[[Received], None] | None = None,
    position_hz: float | None = None,
    speedup: float = 1.0,
) -> Fleet:
    """:func:`connect` over ``links`` already open (closed here on failure);
    ``endpoints`` are what they were opened from (None for memory links),
    ``clock`` the fleet's (memory links: their ``VirtualClock``)."""
    try:
        fleet = Fleet(
            links,
            clock=clock,
            tap=tap,
            streams=StreamService(
                wanted_intervals(position_hz, speedup=speedup),
                only=frozenset(fp.sysids),
                speedup=speedup,
            ),
        )
    except BaseException:
        for each in links:
            each.close()
        raise
    try:
        _wait_for_vehicles(fleet, fp, endpoints, timeout_s, on_message)
        check_vehicles(fleet, fp, endpoints)
    except BaseException:
        fleet.close()
        raise
    return fleet


def _expected_at(
    fp: FlightPlan, endpoints: Sequence[Endpoint]
) -> dict[tuple[str, int], int]:
    """Address -> the sysid the plan expects there (pinned, or k-th udp port)."""
    out: dict[tuple[str, int], int] = {}
    unpinned = [e for e in endpoints if e.kind == "udp" and e.sysid is None]
    for e, sysid in zip(unpinned, fp.sysids, strict=False):
        out[(e.host, e.port)] = sysid
    for e in endpoints:
        if e.kind == "udp" and e.sysid is not None:
            out[(e.host, e.port)] = e.sysid
    return out


def _addr_of(fleet: Fleet, sysid: int) -> tuple[str, int] | None:
    peer = fleet.peers.get(sysid)
    if peer is None or not isinstance(peer.link, UdpLink):
        return None
    return peer.link.peers.get(sysid)


def _wait_for_vehicles(
    fleet: Fleet,
    fp: FlightPlan,
    endpoints: Sequence[Endpoint],
    timeout_s: float,
    on_message: Callable[[Received], None] | None,
) -> None:
    want = set(fp.sysids)
    udp_addrs = {(e.host, e.port) for e in endpoints if e.kind == "udp"}
    only_udp = bool(endpoints) and all(e.kind == "udp" for e in endpoints)
    deadline = fleet.clock() + timeout_s
    while fleet.clock() < deadline:
        for rec in fleet.poll(0.05):
            if on_message is not None:
                on_message(rec)
        heard = {s for s, p in fleet.peers.items() if p.heartbeat is not None}
        if want <= heard:
            return
        answered = {_addr_of(fleet, s) for s in heard}
        if only_udp and udp_addrs <= answered:
            return  # every port answered; check_vehicles says what is wrong


def check_vehicles(fleet: Fleet, fp: FlightPlan, endpoints: Sequence[Endpoint]) -> None:
    """Refuse vehicles that do not match the plan; all planned must be there.

    Raises
    ------
    VehicleMismatchError
        A vehicle answers at another vehicle's address, is not in the plan, or
        runs another autopilot than the plan's missions are for.
    LinkTimeoutError
        A planned vehicle has sent no heartbeat.
    """
    expected_at = _expected_at(fp, endpoints)
    want_autopilot = autopilot_id(fp.firmware)
    problems: list[str] = []
    for sysid, peer in sorted(fleet.peers.items()):
        hb = peer.heartbeat
        if hb is None:
            continue
        addr = _addr_of(fleet, sysid)
        where = f"udp:{addr[0]}:{addr[1]}" if addr else peer.link.name
        if addr is not None and addr in expected_at and expected_at[addr] != sysid:
            problems.append(
                f"{where} answers as sysid {sysid}, but the plan puts sysid "
                f"{expected_at[addr]} there"
            )
        elif sysid not in fp.missions:
            problems.append(f"{where}: sysid {sysid} is not in the plan")
        elif int(hb.autopilot) != want_autopilot:
            problems.append(
                f"{where}: sysid {sysid} runs autopilot {int(hb.autopilot)}, the "
                f"plan's missions are for {fp.firmware} ({want_autopilot}); "
                "re-plan with --firmware"
            )
    if problems:
        raise VehicleMismatchError(
            "refusing to upload: " + "; ".join(problems) + " (check --vehicles)"
        )
    heard = {s for s, p in fleet.peers.items() if p.heartbeat is not None}
    missing = [s for s in fp.sysids if s not in heard]
    if missing:
        hints = [(s, fleet.signing_hint(s)) for s in missing]
        named = [f"sysid {s}: {h}" for s, h in hints if h is not None]
        if named:
            raise SigningError(
                "no heartbeat accepted from sysid "
                + ", ".join(map(str, missing))
                + ": "
                + "; ".join(named)
            )
        raise LinkTimeoutError(
            "no heartbeat from sysid "
            + ", ".join(map(str, missing))
            + "; are the vehicles on and --vehicles right?"
        )


def _reporter(
    label: str, say: Say, progress: Progress | None
) -> Callable[[Mapping[int, Transfer]], None]:
    """Say once per vehicle that its mission store is not ready; pass the
    transfers on to ``progress``."""
    announced: set[int] = set()

    def report(transfers: Mapping[int, Transfer]) -> None:
        for sysid, t in sorted(transfers.items()):
            if isinstance(t, Upload) and t.waiting and sysid not in announced:
                announced.add(sysid)
                said = f' ("{t.vehicle_text}")' if t.vehicle_text else ""
                say(
                    f"{label}: sysid {sysid}: mission store not ready yet{said}; "
                    f"retrying for up to {t.timeouts.ready_s:.0f} s"
                )
        if progress is not None:
            progress(label, transfers)

    return report


def _signing_explains(fleet: Fleet, sysid: int, err: GcsError) -> GcsError:
    """``err`` as a :class:`SigningError` naming the cause when a timeout has
    one in signing (the vehicle signs and we do not, or not with our key)."""
    hint = fleet.signing_hint(sysid)
    if hint is None or not isinstance(err, LinkTimeoutError):
        return err
    return SigningError(f"{err}: {hint}".replace("; is the vehicle connected?", ""))


def _run(
    fleet: Fleet,
    transfers: Mapping[int, Transfer],
    what: str,
    on_progress: Callable[[Mapping[int, Transfer]], None],
    on_message: Callable[[Received], None] | None,
) -> None:
    """Run ``transfers`` together to the end; raise what failed, as ``what``."""
    run_transfers(fleet, transfers, on_progress=on_progress, on_message=on_message)
    _raise_errors(fleet, transfers, what)


def _raise_errors(fleet: Fleet, transfers: Mapping[int, Transfer], what: str) -> None:
    errors = [
        (s, _signing_explains(fleet, s, t.error))
        for s, t in sorted(transfers.items())
        if t.error
    ]
    if not errors:
        return
    if len(errors) == 1:
        raise errors[0][1]
    # One line per distinct cause, naming its vehicles ("sysid 1, 2: ...").
    causes: dict[str, list[int]] = {}
    for sysid, err in errors:
        causes.setdefault(str(err).removeprefix(f"sysid {sysid}: "), []).append(sysid)
    text = f"{what} failed for {len(errors)} vehicles: " + "; ".join(
        f"sysid {', '.join(map(str, sysids))}: {cause}"
        for cause, sysids in causes.items()
    )
    if all(isinstance(err, SigningError) for _, err in errors):
        raise SigningError(text)
    raise MissionFailedError(text)


def upload_missions(
    fleet: Fleet,
    fp: FlightPlan,
    *,
    timeouts: Timeouts | None = None,
    on_message: Callable[[Received], None] | None = None,
    say: Say = quiet,
    progress: Progress | None = None,
    fence: bool = True,
) -> dict[int, Upload]:
    """Upload every planned mission concurrently, then (``fence``) every
    vehicle's geofence (:func:`upload_fences`); raise on any failure.

    Raises
    ------
    MissionFailedError
        A vehicle rejected its mission or timed out (the one error, or all).
    """
    t = timeouts or Timeouts()
    uploads = {s: Upload(s, timeouts=t, items=fp.missions[s].items) for s in fp.sysids}
    _run(fleet, uploads, "upload", _reporter("upload", say, progress), on_message)
    if fence:
        upload_fences(
            fleet, fp, timeouts=t, on_message=on_message, say=say, progress=progress
        )
    return uploads


def fences_of(fp: FlightPlan) -> dict[int, Fence]:
    """sysid -> the fence :func:`gcs.fence.fleet_fences` gives its mission
    and launch point.

    Raises
    ------
    UsageError
        A planned position is above the plan's ceiling.
    """
    missions = {s: fp.missions[s].items for s in fp.sysids}
    try:
        return fleet_fences(fp.home, missions, fp.launch_points, fp.ceiling_m)
    except ValueError as err:
        raise UsageError(str(err)) from err


def upload_fences(
    fleet: Fleet,
    fp: FlightPlan,
    *,
    timeouts: Timeouts | None = None,
    on_message: Callable[[Received], None] | None = None,
    say: Say = quiet,
    progress: Progress | None = None,
) -> dict[int, Fence]:
    """Upload every vehicle's fence polygon (mission_type 1), then set its
    ceiling and switch it on (parameters, each read back); sysid -> fence.

    Raises
    ------
    MissionFailedError
        A vehicle rejected its fence, kept another parameter value, or timed out.
    """
    t = timeouts or Timeouts()
    fences = fences_of(fp)
    polygons = {
        s: Upload(s, mission_type=FENCE_MISSION_TYPE, timeouts=t, items=f.items)
        for s, f in fences.items()
    }
    _run(fleet, polygons, "fence upload", _reporter("fence", say, progress), on_message)
    params = {
        s: ParamWrite(
            s, timeouts=t, params=fence_params(f, fp.firmware), firmware=fp.firmware
        )
        for s, f in fences.items()
    }
    _run(
        fleet, params, "fence parameters", _reporter("fence", say, progress), on_message
    )
    tight = sorted(
        s for s, f in fences.items() if f.ceiling_m - f.highest_m < CEILING_HEADROOM_M
    )
    if tight:
        f = fences[tight[0]]
        say(
            f"fence: warning: sysid {', '.join(map(str, tight))} fly within "
            f"{CEILING_HEADROOM_M:.0f} m of the {f.ceiling_m:.0f} m ceiling (at "
            f"{f.highest_m:.0f} m): an altitude overshoot trips the fence"
        )
    sizes = sorted(len(f.vertices_e7) for f in fences.values())
    if sizes:
        span = f"{sizes[0]}" if sizes[0] == sizes[-1] else f"{sizes[0]}-{sizes[-1]}"
        say(
            f"fence: {len(fences)} vehicles, polygons of {span} vertices "
            f"{fences[fp.sysids[0]].margin_m:.0f} m outside every planned "
            f"position, ceiling {fp.ceiling_m:.0f} m, RTL on breach"
        )
    return fences


def verify_missions(
    fleet: Fleet,
    fp: FlightPlan,
    *,
    timeouts: Timeouts | None = None,
    on_message: Callable[[Received], None] | None = None,
    progress: Progress | None = None,
    fence: bool = True,
) -> dict[int, list[str]]:
    """Download every mission (and, with ``fence``, every fence and its
    parameters: :func:`verify_fences`) and compare it with the plan; sysid ->
    the differences (all empty).

    Raises
    ------
    MissionMismatchError
        A mission on board differs from the plan.
    MissionFailedError
        A download failed.
    """
    t = timeouts or Timeouts()
    downloads = {s: Download(s, timeouts=t) for s in fp.sysids}
    _run(fleet, downloads, "download", _reporter("verify", quiet, progress), on_message)
    diffs = {
        s: compare_missions(fp.missions[s].items, d.items, firmware=fp.firmware)
        for s, d in downloads.items()
    }
    if fence:
        for s, more in verify_fences(
            fleet, fp, timeouts=t, on_message=on_message, progress=progress
        ).items():
            diffs[s] = diffs[s] + more
    bad = {s: d for s, d in diffs.items() if d}
    if bad:
        raise MissionMismatchError(
            "mission on board differs from the plan: "
            + "; ".join(
                f"sysid {s}: {', '.join(d[:3])}" for s, d in sorted(bad.items())
            )
            + "; run 'gcs upload' again"
        )
    return diffs


def verify_fences(
    fleet: Fleet,
    fp: FlightPlan,
    *,
    timeouts: Timeouts | None = None,
    on_message: Callable[[Received], None] | None = None,
    progress: Progress | None = None,
) -> dict[int, list[str]]:
    """Download every fence (mission_type 1) and compare it with the plan's
    (:func:`gcs.fence.compare_fences`); sysid -> the differences. The fence
    parameters are read again (PARAM_REQUEST_READ): one with another value
    raises :class:`MissionMismatchError` at once."""
    t = timeouts or Timeouts()
    fences = fences_of(fp)
    downloads = {
        s: Download(s, mission_type=FENCE_MISSION_TYPE, timeouts=t) for s in fp.sysids
    }
    _run(
        fleet,
        downloads,
        "fence download",
        _reporter("verify", quiet, progress),
        on_message,
    )
    reads = {
        s: ParamWrite(
            s,
            timeouts=t,
            params=fence_params(f, fp.firmware),
            firmware=fp.firmware,
            write=False,
        )
        for s, f in fences.items()
    }
    _run(
        fleet,
        reads,
        "fence parameters",
        _reporter("verify", quiet, progress),
        on_message,
    )
    return {s: compare_fences(fences[s].items, d.items) for s, d in downloads.items()}


def upload_plan(
    fp: FlightPlan,
    link: LinkOptions,
    *,
    say: Say = quiet,
    progress: Progress | None = None,
) -> dict[int, Upload]:
    """``gcs upload``: connect, upload every mission, read each back and
    compare; sysid -> its upload. Raises what :func:`connect`,
    :func:`upload_missions` and :func:`verify_missions` raise."""
    t0 = time.monotonic()
    with connect(fp, link) as fleet:
        say(f"connected to {len(fp.sysids)} vehicles in {time.monotonic() - t0:.1f} s")
        uploads = upload_missions(fleet, fp, say=say, progress=progress)
        verify_missions(fleet, fp, progress=progress)
    return uploads

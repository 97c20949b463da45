"""``gcs upload OUT --vehicles ENDPOINTS``: upload every planned mission, then verify.

Connects (``gcs.link``), waits for each vehicle's heartbeat and refuses, before
anything is sent, a vehicle whose sysid or autopilot does not match the plan;
then uploads all missions concurrently (``gcs.mission_client``), reads each
one back and compares it with the plan. Exit 0 when every mission is on board
and equal to the plan, 1 if a vehicle rejected, timed out or differs, 2 on bad
input (including a mismatched vehicle).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from gcs.errors import (
    LinkTimeoutError,
    MissionFailedError,
    MissionMismatchError,
    VehicleMismatchError,
)
from gcs.flight import FlightPlan, autopilot_id, load_flight_plan
from gcs.link import (
    Endpoint,
    Fleet,
    Received,
    UdpLink,
    open_links,
    parse_endpoints,
    parse_signing_key,
)
from gcs.mission_client import (
    Download,
    Timeouts,
    Transfer,
    Upload,
    compare_missions,
    run_transfers,
)
from gcs.streams import StreamService, wanted_intervals

__all__ = [
    "add_link_arguments",
    "check_vehicles",
    "connect",
    "default_endpoints",
    "register",
    "run",
    "upload_missions",
    "verify_missions",
]

DEFAULT_BASE_PORT = 14560


def add_link_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--vehicles",
        metavar="ENDPOINTS",
        default=None,
        help="comma-separated endpoints: udp:HOST:PORT[-PORT] (the vehicles' "
        "ports, vehicle k of the plan on the k-th port), udpin:HOST:PORT "
        "(vehicles push to us), tcp:HOST:PORT, each optionally SYSID=...; "
        f"default udp:127.0.0.1:{DEFAULT_BASE_PORT}-(one port per planned vehicle)",
    )
    p.add_argument(
        "--signing-key",
        metavar="HEX",
        default=None,
        help="MAVLink 2 signing: sign everything we send with this 32-byte key "
        "(64 hex digits)",
    )
    p.add_argument(
        "--connect-timeout",
        type=float,
        default=10.0,
        metavar="S",
        help="seconds to wait for every vehicle's heartbeat (default 10)",
    )


def register(sub: Any) -> None:
    p: argparse.ArgumentParser = sub.add_parser(
        "upload",
        help="upload and verify each vehicle's mission",
        description=(
            "Upload OUT/plan.json's missions to the vehicles over MAVLink 2, "
            "read each back and compare it with the plan. A vehicle whose "
            "heartbeat sysid or autopilot does not match the plan is refused "
            "before anything is uploaded. Exit 0 all verified, 1 a vehicle "
            "rejected, timed out or differs, 2 bad input or mismatched vehicle."
        ),
    )
    p.add_argument(
        "out", type=Path, nargs="?", default=Path("out"), help="plan folder (out/)"
    )
    add_link_arguments(p)
    p.set_defaults(func=run)


def default_endpoints(fp: FlightPlan) -> str:
    n = len(fp.sysids)
    return f"udp:127.0.0.1:{DEFAULT_BASE_PORT}-{DEFAULT_BASE_PORT + n - 1}"


def _say(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


def connect(
    fp: FlightPlan,
    spec: str | None,
    *,
    signing_key: bytes | None,
    timeout_s: float,
    tap: Callable[[float, bytes], None] | None = None,
    on_message: Callable[[Received], None] | None = None,
    position_hz: float | None = None,
) -> Fleet:
    """Open the links and wait for the vehicles; check them against the plan.

    Like QGroundControl and MAVProxy, the fleet asks every planned vehicle for
    the telemetry the gcs relies on as soon as it hears it (``gcs.streams``;
    GLOBAL_POSITION_INT at ``position_hz``, default 5 Hz), and again after a
    reboot or a link that comes back.

    Raises
    ------
    VehicleMismatchError
        A vehicle answered with a sysid or autopilot the plan does not have.
    LinkTimeoutError
        A planned vehicle sent no heartbeat within ``timeout_s``.
    """
    endpoints = parse_endpoints(spec or default_endpoints(fp))
    fleet = Fleet(
        open_links(endpoints, signing_key=signing_key),
        tap=tap,
        streams=StreamService(wanted_intervals(position_hz), only=frozenset(fp.sysids)),
    )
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
    only_udp = all(e.kind == "udp" for e in endpoints)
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
    """Refuse vehicles that do not match the plan; all planned must be there."""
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
        raise LinkTimeoutError(
            "no heartbeat from sysid "
            + ", ".join(map(str, missing))
            + "; are the vehicles on and --vehicles right?"
        )


def _progress_printer(label: str) -> Callable[[Mapping[int, Transfer]], None]:
    tty = sys.stderr.isatty()
    announced: set[int] = set()

    def show(transfers: Mapping[int, Transfer]) -> None:
        for sysid, t in sorted(transfers.items()):
            if isinstance(t, Upload) and t.waiting and sysid not in announced:
                announced.add(sysid)
                said = f' ("{t.vehicle_text}")' if t.vehicle_text else ""
                newline = "\n" if tty else ""
                _say(
                    f"{newline}{label}: sysid {sysid}: mission store not "
                    f"ready yet{said}; retrying for up to {t.timeouts.ready_s:.0f} s"
                )
        if not tty:
            return
        cells = []
        for sysid, t in sorted(transfers.items()):
            done, total = t.progress
            mark = "!" if t.error else ("ok" if t.done else f"{done}/{total}")
            if isinstance(t, Upload) and t.waiting and not t.done:
                mark = f"not ready {t.not_ready_s:.0f}s"
            cells.append(f"{sysid}:{mark}")
        end = "\n" if all(t.done for t in transfers.values()) else ""
        print(f"\r{label} " + " ".join(cells), end=end, file=sys.stderr, flush=True)

    return show


def _raise_errors(transfers: Mapping[int, Transfer], what: str) -> None:
    errors = [(s, t.error) for s, t in sorted(transfers.items()) if t.error]
    if not errors:
        return
    if len(errors) == 1:
        raise errors[0][1]
    raise MissionFailedError(
        f"{what} failed for {len(errors)} vehicles: "
        + "; ".join(str(e) for _, e in errors)
    )


def upload_missions(
    fleet: Fleet,
    fp: FlightPlan,
    *,
    timeouts: Timeouts | None = None,
    on_message: Callable[[Received], None] | None = None,
) -> dict[int, Upload]:
    """Upload every planned mission concurrently; raise on any failure."""
    t = timeouts or Timeouts()
    uploads = {s: Upload(s, timeouts=t, items=fp.missions[s].items) for s in fp.sysids}
    run_transfers(
        fleet,
        uploads,
        on_progress=_progress_printer("upload"),
        on_message=on_message,
    )
    _raise_errors(uploads, "upload")
    return uploads


def verify_missions(
    fleet: Fleet,
    fp: FlightPlan,
    *,
    timeouts: Timeouts | None = None,
    on_message: Callable[[Received], None] | None = None,
) -> dict[int, list[str]]:
    """Download every mission and compare it with the plan; raise on a difference."""
    t = timeouts or Timeouts()
    downloads = {s: Download(s, timeouts=t) for s in fp.sysids}
    run_transfers(
        fleet,
        downloads,
        on_progress=_progress_printer("verify"),
        on_message=on_message,
    )
    _raise_errors(downloads, "download")
    diffs = {
        s: compare_missions(fp.missions[s].items, d.items, firmware=fp.firmware)
        for s, d in downloads.items()
    }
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


def run(args: argparse.Namespace) -> int:
    fp = load_flight_plan(args.out)
    key = parse_signing_key(args.signing_key)
    t0 = time.monotonic()
    with connect(
        fp, args.vehicles, signing_key=key, timeout_s=args.connect_timeout
    ) as fleet:
        _say(f"connected to {len(fp.sysids)} vehicles in {time.monotonic() - t0:.1f} s")
        uploads = upload_missions(fleet, fp)
        verify_missions(fleet, fp)
    for s in fp.sysids:
        u = uploads[s]
        note = "" if u.confirmed else " (final ACK lost; verified by read-back)"
        print(f"sysid {s}: {len(u.items)} items uploaded and verified{note}")
    _say(f"upload: {len(fp.sysids)} missions verified in {time.monotonic() - t0:.1f} s")
    return 0

"""``gcs upload OUT --vehicles ENDPOINTS``: upload every planned mission, then verify.

Connects (``gcs.link``), waits for each vehicle's heartbeat and refuses, before
anything is sent, a vehicle whose sysid or autopilot does not match the plan;
then uploads all missions concurrently (``gcs.mission_client``), reads each
one back and compares it with the plan (:func:`gcs.session.upload_plan`).
Exit 0 when every mission is on board and equal to the plan, 1 if a vehicle
rejected, timed out or differs, 2 on bad input (including a mismatched
vehicle).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

from gcs.flight import load_flight_plan
from gcs.link import parse_signing_key
from gcs.live_view import Console
from gcs.session import DEFAULT_BASE_PORT, LinkOptions, upload_plan

__all__ = ["add_link_arguments", "link_options", "register", "run"]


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


def link_options(args: argparse.Namespace) -> LinkOptions:
    """:func:`add_link_arguments`' flags as :class:`LinkOptions`."""
    return LinkOptions(
        vehicles=args.vehicles,
        signing_key=parse_signing_key(args.signing_key),
        connect_timeout_s=args.connect_timeout,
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


def run(args: argparse.Namespace) -> int:
    fp = load_flight_plan(args.out)
    link = link_options(args)
    console = Console()
    t0 = time.monotonic()
    uploads = upload_plan(fp, link, say=console.say, progress=console.transfers)
    for s in fp.sysids:
        u = uploads[s]
        note = "" if u.confirmed else " (final ACK lost; verified by read-back)"
        print(f"sysid {s}: {len(u.items)} items uploaded and verified{note}")
    console.say(
        f"upload: {len(fp.sysids)} missions verified in {time.monotonic() - t0:.1f} s"
    )
    return 0

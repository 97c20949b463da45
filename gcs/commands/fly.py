"""``gcs fly OUT``: preflight, arm, start and monitor every vehicle; collect RSSI.

Per vehicle (``gcs.flight.VehicleFlight``): heartbeat, 3D fix, battery >=
planned energy + ``--reserve-j``, and the mission on board equal to the plan
(read back and compared); then arm (retrying while temporarily rejected),
start the mission the way the autopilot expects, and monitor until it lands
(:func:`gcs.fleet_flight.fly_mission`). A live view (one row per vehicle:
item, energy used vs planned, state, last measurement) goes to stderr. RSSI
samples go to ``OUT/measurements.jsonl`` (``gcs.collect``), every frame to
``OUT/flight.tlog``.

``--resume`` (after the gcs process died mid-flight) reconnects without
uploading, arming or starting anything, keeps appending to the same journal
and tlog, and skips samples the journal already holds. ``--start-late``
with it flies the vehicles that never took off, once every vehicle that
flew is down, with their planned takeoff spacing among themselves.

Separation is watched from the vehicles' GLOBAL_POSITION_INT
(``gcs.proximity``): a pair of airborne vehicles within 1.5 x the minimum
separation (``--min-separation-m``, default the plan's, else 10 m) is warned
about, and the summary gives the closest measured approach.

Ctrl-C stops the gcs (exit 130) and leaves the vehicles flying their
missions, as before; it then prints the ``gcs rtl`` command that brings them
home (and ``gcs fly --resume`` to reconnect). ``--rtl-on-interrupt`` commands
the RTL itself, over the same links, before it exits (130 when every vehicle
confirmed, 1 naming the ones that did not).

Exit 0 when every vehicle flew its mission and landed; 1 naming each vehicle
that failed and why (link lost, early RTL or battery failsafe, rejected
command); 2 on bad input.
"""

from __future__ import annotations

import argparse
import shlex
from pathlib import Path
from typing import Any

from gcs.abort import InterruptAborted
from gcs.commands.upload import add_link_arguments, link_options
from gcs.errors import UsageError
from gcs.fleet_flight import (
    FlightOptions,
    FlightOptionsError,
    energy_note,
    fly_mission,
    report,
    summary_rows,
)
from gcs.flight import load_flight_plan
from gcs.live_view import Console

__all__ = ["add_fly_arguments", "flight_options", "register", "rtl_hint", "run"]

# flag, FlightOptions field (the flag's dest), default, metavar, help
# fmt: off
_FLAGS: tuple[tuple[str, str, float | None, str, str], ...] = (
    ("--reserve-j", "reserve_j", 0.0, "J",
     "energy a battery must hold beyond the planned energy (default 0)"),
    ("--position-hz", "position_hz", None, "HZ",
     "GLOBAL_POSITION_INT rate to ask for (default 5; the vehicle's clock: a "
     "sped-up ArduPilot SITL sends it faster in wall time)"),
    ("--ready-timeout", "ready_timeout_s", 60.0, "S",
     "wait this long for each vehicle to be ready (3D fix, home set, battery "
     "reported) before it fails preflight (default 60; a vehicle that just "
     "booted needs some seconds)"),
    ("--arm-timeout", "arm_timeout_s", 30.0, "S",
     "keep asking a vehicle whose pre-arm checks fail to arm for this long; "
     "its PreArm texts are shown (default 30)"),
    ("--link-timeout", "link_timeout_s", 10.0, "S",
     "a vehicle silent this long fails the flight; shorter silences are "
     "reported and monitoring goes on (default 10; loss is reported after 3)"),
    ("--settle-s", "settle_s", 10.0, "S",
     "after landing, wait up to this many wall seconds for replays of RSSI "
     "samples lost on the way (default 10; see docs/sitl.md)"),
    ("--max-flight-s", "max_flight_s", 3600.0, "S",
     "give up monitoring after this many wall seconds (default 3600)"),
    ("--min-separation-m", "min_separation_m", None, "M",
     "minimum separation between two vehicles: a pair measured within 1.5 x "
     "it (both more than 2 m above their homes) is warned about (default: "
     "the plan's, else 10)"),
    ("--home-tolerance-m", "home_tolerance_m", 3.0, "M",
     "a vehicle whose own home (HOME_POSITION) is further than this from its "
     "planned launch point fails preflight and does not fly (default 3)"),
    ("--arm-lead-s", "arm_lead_s", 5.0, "S",
     "arm and switch to AUTO this many seconds (the vehicle's clock) before "
     "each takeoff slot, then take off with one command (default 5; under "
     "ArduCopter's 10 s DISARM_DELAY)"),
)
# fmt: on


def add_fly_arguments(p: argparse.ArgumentParser) -> None:
    for flag, dest, default, metavar, text in _FLAGS:
        p.add_argument(
            flag, dest=dest, type=float, default=default, metavar=metavar, help=text
        )


def flight_options(args: argparse.Namespace) -> FlightOptions:
    """:func:`add_fly_arguments`' flags as :class:`FlightOptions`; a value out
    of range is a :class:`UsageError` naming its flag (exit 2)."""
    try:
        return FlightOptions(**{dest: getattr(args, dest) for _, dest, *_ in _FLAGS})
    except FlightOptionsError as err:
        flag = next(f for f, dest, *_ in _FLAGS if dest == err.option)
        raise UsageError(
            f"{flag} must be a number {err.need}, got {err.value:g}"
        ) from None


def register(sub: Any) -> None:
    p: argparse.ArgumentParser = sub.add_parser(
        "fly",
        help="arm, start and monitor every vehicle; collect RSSI",
        description=(
            "Preflight (heartbeat, 3D fix, battery, mission on board equals the "
            "plan), arm, start each mission and monitor until every vehicle has "
            "landed, writing OUT/measurements.jsonl and OUT/flight.tlog. "
            "--resume reconnects after a crash without re-uploading. One gcs "
            "flies from a folder at a time (a second is refused, naming the "
            "first). Pairs of vehicles closer than 1.5 x --min-separation-m are "
            "warned about, and the summary gives the closest measured approach. "
            "Ctrl-C leaves the vehicles flying their missions and prints the "
            "'gcs rtl' command that brings them home; --rtl-on-interrupt sends "
            "it itself. Exit 0 all landed, 1 a vehicle failed (named with its "
            "cause), 2 bad input, 130 interrupted."
        ),
    )
    p.add_argument(
        "out", type=Path, nargs="?", default=Path("out"), help="plan folder (out/)"
    )
    p.add_argument(
        "--resume",
        action="store_true",
        help="reconnect to a flight in progress: no upload, no arming, no start; "
        "append to the journal without duplicating samples. A vehicle on the "
        "ground that the flight's log never shows in the air never took off: "
        "it is disarmed if armed (after 5 s of its time for a takeoff already "
        "commanded) and named as failed (see --start-late)",
    )
    p.add_argument(
        "--start-late",
        action="store_true",
        help="with --resume: a vehicle that never took off is not failed but "
        "flown, once every vehicle that flew is down (disarmed first if armed; "
        "the vehicles started late keep their planned takeoff spacing among "
        "themselves); every mission on board is checked against the plan first",
    )
    p.add_argument(
        "--rtl-on-interrupt",
        action="store_true",
        help="on Ctrl-C, command every vehicle to RTL and confirm it (as 'gcs "
        "rtl') before exiting; without it the vehicles keep flying their "
        "missions and the 'gcs rtl' command is printed",
    )
    add_link_arguments(p)
    add_fly_arguments(p)
    p.set_defaults(func=run)


def rtl_hint(args: argparse.Namespace) -> str:
    """What to type to bring the vehicles home, with this command's link."""
    words = ["gcs", "rtl", shlex.quote(str(args.out))]
    if args.vehicles is not None:
        words += ["--vehicles", shlex.quote(args.vehicles)]
    if args.signing_key is not None:
        words += ["--signing-key", "HEX"]  # never echo the key
    again = ["gcs", "fly", shlex.quote(str(args.out)), "--resume", *words[3:]]
    return (
        "fly: interrupted; the vehicles keep flying their missions. Bring them "
        f"home now: {' '.join(words)} (--land: land in place); or reconnect: "
        f"{' '.join(again)}"
    )


def run(args: argparse.Namespace) -> int:
    if args.start_late and not args.resume:
        raise UsageError(
            "--start-late needs --resume: it starts the vehicles a crashed "
            "flight never launched"
        )
    options = flight_options(args)
    fp = load_flight_plan(args.out)
    link = link_options(args)
    out = args.out if args.out.is_dir() else args.out.parent
    console = Console()
    try:
        result = fly_mission(
            fp,
            out,
            link,
            options,
            resume=args.resume,
            start_late=args.start_late,
            say=console.say,
            show=console.show,
            progress=console.transfers,
            rtl_on_interrupt=args.rtl_on_interrupt,
        )
    except InterruptAborted:
        raise
    except KeyboardInterrupt:
        console.say(rtl_hint(args))
        raise
    print(summary_rows(fp, result))
    console.say(energy_note(fp, result, out))
    return report(result, say=console.say)

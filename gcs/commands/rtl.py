"""``gcs rtl [OUT] [--sysids 1,2] [--land] [--now]``: every vehicle home.

Commands each of the plan's vehicles (or the ``--sysids`` listed) to return
to launch, or with ``--land`` to land where it is, and confirms each by the
mode in its HEARTBEAT (:func:`gcs.abort.return_home`): ArduPilot RTL (6) /
LAND (9), PX4 AUTO.RTL / AUTO.LAND, by DO_SET_MODE, or the
NAV_RETURN_TO_LAUNCH / NAV_LAND command where that is refused; retried on
silence. For a plan with separation measures the vehicles first hold where
they are (ArduPilot BRAKE, PX4 AUTO.LOITER) and are then sent one by one at
the times :func:`planner.returns.schedule_returns` gives, so their ways home
keep the plan's minimum separation; ``--now`` sends them all at once. A
vehicle that never answers does not hold up the others. It takes no folder
lock, so it works while a ``gcs fly`` still runs from OUT.

Exit 0 when every vehicle confirmed, 1 naming each vehicle that did not and
why, 2 on bad input.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from gcs.abort import report_abort, return_home
from gcs.commands.upload import add_link_arguments, link_options
from gcs.errors import UsageError
from gcs.flight import load_flight_plan
from gcs.live_view import Console

__all__ = ["parse_sysids", "register", "run"]


def parse_sysids(text: str | None, planned: tuple[int, ...]) -> tuple[int, ...]:
    """``--sysids 1,3,5`` (None: every planned vehicle).

    Raises
    ------
    UsageError
        Not a comma-separated list of the plan's sysids.
    """
    if text is None:
        return planned
    out: list[int] = []
    for part in text.split(","):
        try:
            sysid = int(part.strip())
        except ValueError:
            raise UsageError(
                f"--sysids: {part.strip()!r} is not a sysid (e.g. --sysids 1,3)"
            ) from None
        if sysid not in planned:
            raise UsageError(
                f"--sysids: sysid {sysid} is not in the plan (its vehicles: "
                f"{', '.join(map(str, planned))})"
            )
        if sysid not in out:
            out.append(sysid)
    return tuple(out)


def register(sub: Any) -> None:
    p: argparse.ArgumentParser = sub.add_parser(
        "rtl",
        help="abort: bring every vehicle home, kept apart (or --land in place)",
        description=(
            "Abort the flight: command every vehicle of OUT/plan.json (or the "
            "--sysids listed) to return to launch, or with --land to land "
            "where it is, and confirm each by the mode in its HEARTBEAT "
            "(retried on silence). With a plan's separation measures the "
            "vehicles first hold where they are (BRAKE / AUTO.LOITER), then "
            "each is sent at its own time so the returns keep the plan's "
            "minimum separation (the schedule is printed; a few minutes for a "
            "dozen vehicles landing near each other); --now sends them all at "
            "once. Reach the vehicles with the same --vehicles and "
            "--signing-key as 'gcs fly'; --connect-timeout is how long to wait "
            "for a vehicle's heartbeat. Works while 'gcs fly' runs. Exit 0 all "
            "confirmed, 1 a vehicle did not confirm (named, with why), 2 bad "
            "input."
        ),
    )
    p.add_argument(
        "out", type=Path, nargs="?", default=Path("out"), help="plan folder (out/)"
    )
    p.add_argument(
        "--sysids",
        metavar="LIST",
        default=None,
        help="only these vehicles, comma-separated sysids (default: every "
        "planned vehicle)",
    )
    p.add_argument(
        "--land",
        action="store_true",
        help="land where each vehicle is (LAND) instead of returning to launch",
    )
    p.add_argument(
        "--now",
        action="store_true",
        help="send every vehicle at once, without holding them first (the ways "
        "home are not kept apart)",
    )
    add_link_arguments(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    fp = load_flight_plan(args.out)
    sysids = parse_sysids(args.sysids, fp.sysids)
    console = Console()
    result = return_home(
        fp,
        link_options(args),
        sysids=sysids,
        land=args.land,
        now=args.now,
        say=console.say,
    )
    for s, a in sorted(result.aborts.items()):
        state = "confirmed" if a.confirmed else f"NOT confirmed: {a.cause}"
        print(f"sysid {s}: {a.mode} {state}")
    return report_abort(result, say=console.say)

"""``gcs sitl``: run the simulator (``python -m sitl``) as a child process.

gcs never imports sitl (DESIGN.md): this command starts
``sys.executable -m sitl`` with the flags given here, lets it print to this
terminal, and on Ctrl-C or SIGTERM ends it by its PID (SIGINT, then SIGKILL
after :data:`STOP_TIMEOUT_S`); the child gets SIGTERM if this process dies
(``PR_SET_PDEATHSIG``). Exit codes: the simulator's own (0 done, 2 bad
input), 1 when the simulator was killed by a signal this command did not
send (named on stderr), 130 after Ctrl-C.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
from types import FrameType
from typing import Any

__all__ = ["STOP_TIMEOUT_S", "exit_code", "register", "run", "sitl_argv"]

STOP_TIMEOUT_S = 10.0

# (flag, type, help); every flag is forwarded verbatim when given.
_FLAGS: tuple[tuple[str, type[Any], str], ...] = (
    ("--vehicles", int, "number of vehicles (1)"),
    ("--base-port", int, "vehicle i listens on base+i (14560); 0 = any free ports"),
    ("--host", str, "bind address (127.0.0.1)"),
    ("--gcs", str, "udp:HOST:PORT: also push to this GCS port (QGC style)"),
    ("--autopilot", str, "ardupilot|px4 mode numbering and seq-0 convention"),
    ("--world", str, "world.json with the RSSI ground truth"),
    ("--speedup", float, "simulated seconds per wall second (20)"),
    ("--speed", float, "cruise speed m/s (10)"),
    ("--climb-speed", float, "m/s (5)"),
    ("--descent-speed", float, "m/s (3)"),
    ("--acceptance-radius", float, "m (2)"),
    ("--takeoff-alt", float, "m (10)"),
    ("--rtl-alt", float, "m (15)"),
    ("--rtl-loiter-s", float, "hover over home before an RTL lands, s (5)"),
    ("--land-speed", float, "landing speed below --land-alt-low, m/s (0.5)"),
    ("--land-alt-low", float, "m (10)"),
    (
        "--disarm-delay",
        int,
        "armed and idle on the ground, it disarms after whole s (0: never)",
    ),
    ("--home", str, "LAT,LON[,ALT] (default: world home)"),
    ("--move-j-per-m", float, "e_mo J per horizontal metre (13.19)"),
    ("--hover-j-per-s", float, "J per hover second (154.355)"),
    ("--battery-j", float, "battery e_eta J (300000)"),
    ("--reserve-j", float, "RTL reserve J (0)"),
    ("--capacity", int, "mission item capacity (700)"),
    ("--gps-fix-delay", float, "wall seconds until a 3D fix (0)"),
    (
        "--boot-s",
        float,
        "boot window, wall seconds (5): uploads refused NO_SPACE, no 3D fix, "
        "no home, no arming, as a freshly booted ArduCopter; 0 = ready at once",
    ),
    ("--rssi-hz", float, "RSSI samples per simulated second (5)"),
    ("--energy-log", str, "append per-vehicle energy JSON lines here"),
    ("--signing-key", str, "MAVLink 2 signing key, 64 hex digits"),
    ("--seed", int, "fault seed (0)"),
    ("--loss", str, "lost datagrams %%: N, or in:N,out:M"),
    ("--duplicate", str, "duplicated datagrams %%"),
    ("--reorder", str, "reordered datagrams %%"),
    ("--corrupt", str, "corrupted datagrams %%"),
    ("--latency-ms", str, "added latency ms"),
    ("--duration", float, "exit after this many wall seconds"),
    ("--log-level", str, "DEBUG|INFO|WARNING|ERROR"),
)
_REPEATED = (
    ("--kill-vehicle", "SYSID@SECONDS: stop answering (repeatable)"),
    ("--reboot-vehicle", "SYSID@SECONDS: reboot (repeatable)"),
)


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "sitl",
        help="start simulated vehicles on loopback (python -m sitl)",
        description=(
            "Start N simulated MAVLink vehicles in a child process "
            "(`python -m sitl`); vehicle i listens on udp 127.0.0.1:base+i. "
            "Ctrl-C stops it. Exit 0 done (--duration), 2 bad input, 1 the "
            "simulator was killed by a signal (named), 130 after Ctrl-C."
        ),
    )
    for flag, kind, text in _FLAGS:
        p.add_argument(flag, type=kind, default=None, help=text)
    for flag, text in _REPEATED:
        p.add_argument(flag, action="append", default=[], help=text)
    p.set_defaults(func=run)


def sitl_argv(args: argparse.Namespace) -> list[str]:
    """The child's command line for the parsed ``gcs sitl`` flags."""
    argv = [sys.executable, "-m", "sitl"]
    for flag, _, _ in _FLAGS:
        value = getattr(args, flag[2:].replace("-", "_"), None)
        if value is not None:
            argv += [flag, str(value)]
    for flag, _ in _REPEATED:
        for value in getattr(args, flag[2:].replace("-", "_"), []) or []:
            argv += [flag, str(value)]
    return argv


def run(args: argparse.Namespace) -> int:
    from gcs.ardupilot_sitl import die_with_parent

    child = subprocess.Popen(sitl_argv(args), preexec_fn=die_with_parent)
    sent: set[int] = set()

    def forward(signum: int, frame: FrameType | None) -> None:
        if child.poll() is None:
            sent.add(signal.SIGTERM)
            os.kill(child.pid, signal.SIGTERM)

    old = signal.signal(signal.SIGTERM, forward)
    try:
        return exit_code(child.wait(), child.pid, sent)
    except KeyboardInterrupt:
        if child.poll() is None:
            os.kill(child.pid, signal.SIGINT)
        try:
            child.wait(timeout=STOP_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            os.kill(child.pid, signal.SIGKILL)
            child.wait()
        return 130 if child.returncode not in (0, None) else 0
    finally:
        signal.signal(signal.SIGTERM, old)
        if child.poll() is None:
            os.kill(child.pid, signal.SIGKILL)
            child.wait()


def exit_code(returncode: int, pid: int, sent: set[int]) -> int:
    """The simulator's exit code, or 1 (named on stderr) when a signal this
    command did not send killed it (Popen's negative return code, which as an
    exit status would read 247 for SIGKILL)."""
    if returncode >= 0:
        return returncode
    signum = -returncode
    if signum in sent:
        return 0
    name = signal.Signals(signum).name if signum in signal.valid_signals() else signum
    print(
        f"gcs sitl: the simulator (pid {pid}) was killed by {name}",
        file=sys.stderr,
    )
    return 1

"""``gcs run CSV --uavs N``: plan, simulate, upload, fly, locate, summarise.

The whole product against the embedded simulator: plan exactly as
``gcs plan`` does and write ``OUT/`` (plus ``world.json``, the simulator's
ground truth), start ``python -m sitl`` as a child process on free loopback
ports (gcs never imports sitl), upload and verify every mission, fly them,
locate the targets (``gcs locate``, when available), and print a per-phase
summary with the energy planned vs flown per vehicle. The simulator is ended
by its PID in every exit path (SIGINT, then SIGKILL after 10 s), Ctrl-C and
SIGTERM included.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import select
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from types import FrameType
from typing import IO, Any

from gcs.ardupilot_sitl import ArduPilotSitl, SitlConfig, die_with_parent
from gcs.commands.fly import (
    FlightResult,
    add_fly_arguments,
    check_fly_arguments,
    energy_note,
    fly,
    live_view,
    open_flight,
    report,
)
from gcs.commands.plan import plan_files
from gcs.commands.upload import connect, upload_missions, verify_missions
from gcs.errors import GcsError, LinkError, UsageError
from gcs.export import (
    add_export_arguments,
    write_outputs,
)
from gcs.flight import FlightPlan, energy_text, load_flight_plan
from gcs.link import parse_signing_key
from gcs.netns import enter_private_netns
from gcs.params import add_plan_arguments
from planner.types import Plan
from planner.world import dump_world, load_world, world_from_scenario

__all__ = ["SimChild", "register", "run"]

STOP_TIMEOUT_S = 10.0
AUTOPILOT_GCS_PORT = 14550
READY_TIMEOUT_S = 30.0


def register(sub: Any) -> None:
    p: argparse.ArgumentParser = sub.add_parser(
        "run",
        help="plan, fly the fleet on the embedded simulator and locate the targets",
        description=(
            "Plan CSV like 'gcs plan', write OUT/ and OUT/world.json, start the "
            "simulator (python -m sitl) on free loopback ports, upload and "
            "verify, fly, locate, and print a per-phase summary (times, energy "
            "planned vs flown per vehicle, localization). Exit 0 success, 1 a "
            "vehicle or phase failed, 2 bad input."
        ),
    )
    p.add_argument("csv", type=Path, metavar="CSV", help="targets file")
    p.add_argument(
        "--out", type=Path, default=Path("out"), help="output folder (default out/)"
    )
    p.add_argument(
        "--allow-infeasible",
        action="store_true",
        help="fly even if some UAV needs more than the battery",
    )
    sim = p.add_argument_group("simulator")
    sim.add_argument(
        "--speedup",
        type=float,
        default=50.0,
        help="simulated seconds per wall second (default 50)",
    )
    sim.add_argument(
        "--shadowing-db",
        type=float,
        default=0.0,
        metavar="SIGMA",
        help="log-normal shadowing of the simulated RSSI, dB (default 0: exact)",
    )
    sim.add_argument(
        "--truth-offset-m",
        type=float,
        default=0.0,
        metavar="M",
        help="move each true beacon this far from its CSV position, in a seeded "
        "direction (default 0: the CSV positions are the truth)",
    )
    sim.add_argument(
        "--sitl-arg",
        action="append",
        default=[],
        metavar="ARG",
        help="extra flag passed to the simulator verbatim (repeatable), e.g. "
        "--sitl-arg=--loss=10",
    )
    sim.add_argument(
        "--autopilot",
        type=Path,
        default=None,
        metavar="PATH",
        help="fly real ArduCopter SITL instead of the embedded simulator: PATH "
        "is the arducopter SITL binary (copter.parm beside it); one instance "
        "per vehicle, each with the project's Lua RSSI payload, all in a "
        "private network namespace (needs root); --speedup applies (10 is a "
        "good value there)",
    )
    sim.add_argument(
        "--signing-key",
        metavar="HEX",
        default=None,
        help="MAVLink 2 signing on both sides with this 32-byte key",
    )
    add_plan_arguments(p)
    add_export_arguments(p)
    add_fly_arguments(p)
    p.set_defaults(func=run, position_hz=None)


class SimChild:
    """``python -m sitl`` as a child: ports from its ready line, ended by PID."""

    def __init__(self, argv: list[str], log_path: Path) -> None:
        self.argv = argv
        self._log: IO[bytes] = log_path.open("wb")
        self.proc = subprocess.Popen(
            argv,
            stdout=subprocess.PIPE,
            stderr=self._log,
            stdin=subprocess.DEVNULL,
            preexec_fn=die_with_parent,  # no orphaned simulator after a SIGKILL
        )
        self._buf = b""
        self.stopped: dict[str, Any] | None = None
        self.log_path = log_path

    def _line(self, timeout_s: float) -> str | None:
        assert self.proc.stdout is not None
        fd = self.proc.stdout.fileno()
        deadline = time.monotonic() + timeout_s
        while b"\n" not in self._buf:
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            ready, _, _ = select.select([fd], [], [], left)
            if ready:
                chunk = os.read(fd, 65536)
                if not chunk:
                    return None
                self._buf += chunk
        line, _, self._buf = self._buf.partition(b"\n")
        return line.decode(errors="replace")

    def wait_ready(self) -> dict[int, int]:
        """sysid -> UDP port, from the simulator's ``ready`` line."""
        line = self._line(READY_TIMEOUT_S)
        if line is None:
            self._log.flush()
            tail = self.log_path.read_text(errors="replace")[-800:]
            raise LinkError(f"the simulator did not start: {tail.strip()}")
        doc = json.loads(line)
        return {int(v["sysid"]): int(v["port"]) for v in doc["vehicles"]}

    def stop(self) -> None:
        """SIGINT by PID, wait, then SIGKILL; read the ``stopped`` line."""
        try:
            self._stop()
        finally:
            # Even if a second Ctrl-C cut the orderly stop short.
            if self.proc.poll() is None:
                with contextlib.suppress(ProcessLookupError):
                    os.kill(self.proc.pid, signal.SIGKILL)
                self.proc.wait(timeout=5)

    def _stop(self) -> None:
        if self.proc.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.kill(self.proc.pid, signal.SIGINT)
        deadline = time.monotonic() + STOP_TIMEOUT_S
        while self.stopped is None and time.monotonic() < deadline:
            line = self._line(max(0.0, deadline - time.monotonic()))
            if line is None:
                break
            with contextlib.suppress(ValueError):
                doc = json.loads(line)
                if doc.get("event") == "stopped":
                    self.stopped = doc
        try:
            self.proc.wait(timeout=max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            with contextlib.suppress(ProcessLookupError):
                os.kill(self.proc.pid, signal.SIGKILL)
            self.proc.wait(timeout=5)
        if self.proc.stdout is not None:
            self.proc.stdout.close()
        self._log.close()

    def energy_j(self) -> dict[int, float]:
        if not self.stopped:
            return {}
        return {
            int(e["sysid"]): float(e["energy_used_j"])
            for e in self.stopped.get("energy", [])
        }


@dataclass(slots=True)
class _Phases:
    rows: list[tuple[str, float, str]] = field(default_factory=list)
    _t: float = field(default_factory=time.monotonic)

    def done(self, name: str, note: str = "") -> None:
        now = time.monotonic()
        self.rows.append((name, now - self._t, note))
        self._t = now
        print(f"run: {name} done in {self.rows[-1][1]:.1f} s {note}", file=sys.stderr)


def _say(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


def _sitl_argv(args: argparse.Namespace, result: Plan, world: Path | None) -> list[str]:
    params = result.params
    home = result.scenario.home
    argv = [
        sys.executable,
        "-m",
        "sitl",
        "--vehicles",
        str(len(result.routes)),
        "--base-port",
        "0",
        "--speedup",
        str(args.speedup),
        "--autopilot",
        args.firmware,
        "--home",
        f"{home.lat_deg!r},{home.lon_deg!r},{home.alt_m!r}",
        "--speed",
        str(params.speed_m_s),
        "--move-j-per-m",
        str(params.energy.move_j_per_m),
        "--battery-j",
        str(params.energy.budget_j),
    ]
    if params.hover_s > 0:
        argv += ["--hover-j-per-s", str(params.energy.measure_j / params.hover_s)]
    if world is not None:
        argv += ["--world", str(world)]
    if args.signing_key:
        argv += ["--signing-key", args.signing_key]
    return argv + list(args.sitl_arg)


def _enter_autopilot_namespace(args: argparse.Namespace) -> None:
    """Refuse what cannot work before anything is written; then move this
    process into a private network namespace (ArduPilot SITL binds ports on
    every interface; inside, nothing outside can reach them)."""
    if args.firmware != "ardupilot":
        raise UsageError(
            "--autopilot flies ArduCopter SITL: plan with --firmware ardupilot"
        )
    if args.signing_key:
        raise UsageError("--autopilot: signing is not set up on ArduPilot SITL here")
    if not (args.autopilot.is_file() and os.access(args.autopilot, os.X_OK)):
        raise UsageError(
            f"--autopilot {args.autopilot}: no executable ArduCopter SITL binary "
            "there (see README, 'Flying ArduPilot SITL')"
        )
    enter_private_netns()


def _start_autopilots(
    args: argparse.Namespace, result: Plan, world: Path
) -> ArduPilotSitl:
    """One ArduCopter SITL per planned vehicle, pushing to our udpin port."""
    sitl = ArduPilotSitl(
        SitlConfig(
            binary=args.autopilot,
            parent_dir=args.out / "ardupilot",
            vehicles=len(result.routes),
            homes=(result.scenario.home,),
            world=load_world(world.read_text(encoding="utf-8"), source=str(world)),
            speedup=args.speedup,
            gcs_port=AUTOPILOT_GCS_PORT,
        )
    )
    try:
        sitl.start()
    except BaseException:
        sitl.stop()
        raise
    return sitl


def _write_plan(args: argparse.Namespace) -> tuple[Plan, Path]:
    result, files = plan_files(args)
    files["world.json"] = dump_world(
        world_from_scenario(
            result.scenario,
            seed=result.seed,
            displacement_m=args.truth_offset_m,
            shadowing_sigma_db=args.shadowing_db,
        )
    ).encode()
    write_outputs(args.out, files)
    return result, args.out / "world.json"


def _locate(out: Path) -> tuple[int, str]:
    """Run ``gcs locate OUT`` in-process."""
    from gcs.commands import locate

    parser = argparse.ArgumentParser(prog="gcs")
    sub = parser.add_subparsers()
    locate.register(sub)
    largs = parser.parse_args(["locate", str(out)])
    try:
        code = int(largs.func(largs))
    except GcsError as err:
        print(f"gcs: locate: {err}", file=sys.stderr)
        return 1, f"failed: {err}"
    return code, "every target located" if code == 0 else "some targets not located"


def energy_table(fp: FlightPlan, flight: FlightResult, sim_j: dict[int, float]) -> str:
    lines = [
        f"{'sysid':>5}  {'planned kJ':>10}  {'flown kJ':>9}  {'sim kJ':>7}  "
        f"{'diff':>7}  {'samples':>7}  result"
    ]
    for s, f in sorted(flight.flights.items()):
        planned = fp.planned_energy_j[s]
        flown = sim_j.get(s, f.used_j)
        diff = (
            f"{100 * (flown - planned) / planned:+.1f}%"
            if flown is not None and planned > 0
            else "-"
        )
        lines.append(
            f"{s:>5}  {planned / 1000:>10.1f}  {energy_text(f.used_j):>9}  "
            f"{energy_text(sim_j.get(s)):>7}  {diff:>7}  "
            f"{flight.counts.get(s, 0):>7}  {'ok' if f.ok else f.state_text}"
        )
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    check_fly_arguments(args)
    for flag, value in (
        ("--truth-offset-m", args.truth_offset_m),
        ("--shadowing-db", args.shadowing_db),
    ):
        if not math.isfinite(value) or value < 0:
            raise UsageError(f"{flag} must be a number >= 0, got {value:g}")
    key = parse_signing_key(args.signing_key)
    if args.autopilot is not None:
        _enter_autopilot_namespace(args)
    phases = _Phases()
    result, world = _write_plan(args)
    phases.done(
        "plan",
        f"({len(result.routes)} vehicles, {len(result.scenario.targets)} targets)",
    )
    out: Path = args.out
    fp = load_flight_plan(out)
    position_hz = args.position_hz
    if position_hz is None:
        # At least 4 position reports per hover, in vehicle time (the
        # simulator schedules streams on its own clock, at most one per tick).
        position_hz = max(5.0, 4.0 / max(result.params.hover_s, 0.5))

    def on_term(signum: int, frame: FrameType | None) -> None:
        raise KeyboardInterrupt

    old = signal.signal(signal.SIGTERM, on_term)
    sim: SimChild | None = None
    autopilots: ArduPilotSitl | None = None
    flight: FlightResult | None = None
    try:
        if args.autopilot is not None:
            autopilots = _start_autopilots(args, result, world)
            spec = f"udpin:127.0.0.1:{AUTOPILOT_GCS_PORT}"
            phases.done(
                "sitl",
                f"({len(result.routes)} ArduCopter SITL instances under "
                f"{autopilots.config.parent_dir})",
            )
            position_hz = args.position_hz
        else:
            sim = SimChild(_sitl_argv(args, result, world), out / "sitl.log")
            ports = sim.wait_ready()
            phases.done("sitl", f"(pid {sim.proc.pid}, ports {min(ports.values())}..)")
            spec = ",".join(f"{s}=udp:127.0.0.1:{p}" for s, p in sorted(ports.items()))
        collector, tlog, journal, feed = open_flight(fp, out, resume=False)
        try:
            with connect(
                fp,
                spec,
                signing_key=key,
                timeout_s=10.0,
                tap=tlog.write,
                on_message=feed,
                position_hz=position_hz,
            ) as fleet:
                upload_missions(fleet, fp, on_message=feed)
                verify_missions(fleet, fp, on_message=feed)
                phases.done("upload", "(every mission read back and equal to the plan)")
                flight = fly(
                    fp,
                    fleet,
                    collector,
                    reserve_j=args.reserve_j,
                    ready_timeout_s=args.ready_timeout,
                    arm_timeout_s=args.arm_timeout,
                    max_flight_s=args.max_flight_s,
                    link_timeout_s=args.link_timeout,
                    settle_s=args.settle_s,
                    feed=feed,
                    show=live_view(),
                )
        finally:
            collector.flush(float("inf"), force=True)
            journal.close()
            tlog.close()
        phases.done("fly", f"({flight.samples} samples)")
    finally:
        # Every exit path, Ctrl-C and SIGTERM included, ends the simulator.
        if sim is not None:
            sim.stop()
        if autopilots is not None:
            autopilots.stop()
        signal.signal(signal.SIGTERM, old)
    sim_j = sim.energy_j() if sim is not None else {}
    located, note = _locate(out)
    phases.done("locate", f"({note})")
    print()
    print("phase     wall s  note")
    for name, secs, note in phases.rows:
        print(f"{name:<8}  {secs:>6.1f}  {note}")
    print()
    print(energy_table(fp, flight, sim_j))
    print(energy_note(fp, flight, out), file=sys.stderr)
    code = report(flight)
    return max(code, located)

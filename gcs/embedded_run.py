"""``gcs run``'s flight: start the vehicles, upload, verify, fly, stop them.

:func:`run_mission` takes a planned :class:`gcs.flight.FlightPlan` and a
:class:`Vehicles` source and does the rest of ``gcs run`` up to locating:
start the vehicles, connect, upload and verify every mission, fly it
(:func:`gcs.fleet_flight.fly`), and stop the vehicles on every exit path.
Each phase is timed by :class:`Phases`. The sources:

- :class:`Simulator`: ``python -m sitl`` as a child process on free loopback
  ports (gcs never imports sitl), ended by its PID (SIGINT, then SIGKILL
  after :data:`STOP_TIMEOUT_S`); it reports the energy each vehicle used.
- :class:`ArduPilotFleet`: one real ArduCopter SITL per planned vehicle
  (:mod:`gcs.ardupilot_sitl`), all pushing to one ``udpin`` port; call
  :func:`enter_autopilot_namespace` first (ArduPilot binds ports on every
  interface: :mod:`gcs.netns`).

Tests bring their own source (the simulator's vehicles in memory).
"""

from __future__ import annotations

import contextlib
import json
import os
import select
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any, Protocol

from gcs.ardupilot_sitl import ArduPilotSitl, SitlConfig, die_with_parent
from gcs.errors import LinkError, UsageError
from gcs.fleet_flight import FlightOptions, FlightResult, fly, open_flight
from gcs.flight import FlightPlan, energy_text
from gcs.link import Fleet, Received, Tap
from gcs.netns import enter_private_netns
from gcs.session import (
    LinkOptions,
    Progress,
    Say,
    connect,
    quiet,
    upload_missions,
    verify_missions,
)
from planner.types import Firmware, Plan
from planner.worldfile import load_world

__all__ = [
    "AUTOPILOT_GCS_PORT",
    "ArduPilotFleet",
    "Phases",
    "RunResult",
    "SimChild",
    "Simulator",
    "Vehicles",
    "energy_table",
    "enter_autopilot_namespace",
    "run_mission",
    "simulator_position_hz",
    "sitl_argv",
]

STOP_TIMEOUT_S = 10.0
AUTOPILOT_GCS_PORT = 14550
READY_TIMEOUT_S = 30.0
CONNECT_TIMEOUT_S = 10.0


@dataclass(slots=True)
class Phases:
    """Wall time per phase of a run, each said when done."""

    say: Say = quiet
    rows: list[tuple[str, float, str]] = field(default_factory=list)
    _t: float = field(default_factory=time.monotonic)

    def done(self, name: str, note: str = "") -> None:
        now = time.monotonic()
        self.rows.append((name, now - self._t, note))
        self._t = now
        self.say(f"run: {name} done in {self.rows[-1][1]:.1f} s {note}")

    def table(self) -> str:
        lines = ["phase     wall s  note"]
        lines += [f"{name:<8}  {secs:>6.1f}  {note}" for name, secs, note in self.rows]
        return "\n".join(lines)


class Vehicles(Protocol):
    """Where the vehicles of a run come from."""

    def start(self) -> str:
        """Start them; a note for the ``sitl`` phase. May raise
        (:meth:`stop` is called after it whatever it did)."""
        ...

    def connect(
        self,
        fp: FlightPlan,
        *,
        tap: Tap | None,
        on_message: Callable[[Received], None] | None,
        position_hz: float | None,
    ) -> Fleet:
        """A fleet of the started vehicles, checked against the plan
        (:func:`gcs.session.connect`)."""
        ...

    def stop(self) -> None:
        """Stop them (idempotent; also when :meth:`start` failed)."""
        ...

    def energy_j(self) -> dict[int, float]:
        """sysid -> energy used, as the vehicles' own model counted it
        (after :meth:`stop`; empty when unknown)."""
        ...


@dataclass(frozen=True, slots=True, kw_only=True)
class RunResult:
    flight: FlightResult
    vehicle_energy_j: dict[int, float]
    """What :meth:`Vehicles.energy_j` said after the flight."""


def run_mission(
    fp: FlightPlan,
    out: Path,
    vehicles: Vehicles,
    options: FlightOptions,
    *,
    phases: Phases,
    say: Say = quiet,
    show: Callable[[str], None] | None = None,
    progress: Progress | None = None,
) -> RunResult:
    """Start ``vehicles``, upload and verify ``fp``'s missions, fly them
    (journal and tlog in ``out``), stop the vehicles; phases ``sitl``,
    ``upload`` and ``fly`` go to ``phases``.

    The vehicles are stopped on every exit path (an exception, Ctrl-C).

    Raises
    ------
    LinkError
        The vehicles did not start or answer.
    MissionFailedError
        A mission was rejected or differs on board; the journal failed.
    """
    try:
        phases.done("sitl", vehicles.start())
        with (
            open_flight(fp, out, resume=False, say=say) as files,
            vehicles.connect(
                fp,
                tap=files.tlog.write,
                on_message=files.feed,
                position_hz=options.position_hz,
            ) as fleet,
        ):
            upload_missions(
                fleet, fp, on_message=files.feed, say=say, progress=progress
            )
            verify_missions(fleet, fp, on_message=files.feed, progress=progress)
            phases.done("upload", "(every mission read back and equal to the plan)")
            flight = fly(
                fp,
                fleet,
                files.collector,
                options,
                feed=files.feed,
                show=show,
                say=say,
            )
        phases.done("fly", f"({flight.samples} samples)")
    finally:
        vehicles.stop()
    return RunResult(flight=flight, vehicle_energy_j=vehicles.energy_j())


def energy_table(fp: FlightPlan, flight: FlightResult, sim_j: dict[int, float]) -> str:
    """Per vehicle: energy planned, flown (the gcs's reading and the
    vehicle's own), samples, result."""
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


# -- the embedded simulator ---------------------------------------------------------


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


def sitl_argv(
    plan: Plan,
    *,
    firmware: Firmware,
    speedup: float,
    world: Path | None,
    signing_key: bytes | None = None,
    extra: tuple[str, ...] = (),
) -> list[str]:
    """``python -m sitl`` for ``plan``'s vehicles on free ports, with the
    plan's home (from ``world``, which places each vehicle at its launch
    point, when given), speeds (cruise, climb, descent, landing), RTL loiter
    and energy model;
    ``extra`` flags verbatim."""
    params = plan.params
    home = plan.scenario.home
    argv = [
        sys.executable,
        "-m",
        "sitl",
        "--vehicles",
        str(len(plan.routes)),
        "--base-port",
        "0",
        "--speedup",
        str(speedup),
        "--autopilot",
        firmware,
        "--speed",
        str(params.speed_m_s),
        "--climb-speed",
        str(params.climb_m_s),
        "--descent-speed",
        str(params.descent_m_s),
        "--land-speed",
        str(params.land_speed_m_s),
        "--land-alt-low",
        str(params.land_alt_low_m),
        "--rtl-loiter-s",
        str(params.rtl_loiter_s),
        "--move-j-per-m",
        str(params.energy.move_j_per_m),
        "--battery-j",
        str(params.energy.budget_j),
    ]
    if params.hover_s > 0:
        argv += ["--hover-j-per-s", str(params.energy.measure_j / params.hover_s)]
    if world is not None:
        # world.json holds the plan's home and each vehicle's launch point,
        # where the simulator boots it (its HOME_POSITION); --home would
        # put every vehicle on the one point.
        argv += ["--world", str(world)]
    else:
        argv += ["--home", f"{home.lat_deg!r},{home.lon_deg!r},{home.alt_m!r}"]
    if signing_key is not None:
        argv += ["--signing-key", signing_key.hex()]
    return argv + list(extra)


POSITION_WALL_HZ = 25.0
"""GLOBAL_POSITION_INT reports per wall second and vehicle at most, on the
embedded simulator at a speedup (unless a hover needs more)."""


def simulator_position_hz(plan: Plan, speedup: float) -> float:
    """GLOBAL_POSITION_INT for the embedded simulator at ``speedup``: 5 Hz of
    vehicle time, slower above :data:`POSITION_WALL_HZ` wall reports a second,
    but at least one report per hover (the simulator streams on its own
    clock, so a report falls inside every hover at that rate)."""
    return max(
        min(5.0, POSITION_WALL_HZ / speedup), 1.0 / max(plan.params.hover_s, 0.5)
    )


class Simulator:
    """:class:`Vehicles` from a :class:`SimChild` running ``argv``
    (:func:`sitl_argv`), its log in ``log_path``."""

    def __init__(
        self,
        argv: list[str],
        log_path: Path,
        *,
        speedup: float,
        signing_key: bytes | None = None,
    ) -> None:
        self.argv = argv
        self.speedup = speedup
        self.log_path = log_path
        self.signing_key = signing_key
        self.child: SimChild | None = None
        self._spec = ""

    def start(self) -> str:
        self.child = SimChild(self.argv, self.log_path)
        ports = self.child.wait_ready()
        self._spec = ",".join(
            f"{s}=udp:127.0.0.1:{p}" for s, p in sorted(ports.items())
        )
        return f"(pid {self.child.proc.pid}, ports {min(ports.values())}..)"

    def connect(
        self,
        fp: FlightPlan,
        *,
        tap: Tap | None,
        on_message: Callable[[Received], None] | None,
        position_hz: float | None,
    ) -> Fleet:
        link = LinkOptions(
            vehicles=self._spec,
            signing_key=self.signing_key,
            connect_timeout_s=CONNECT_TIMEOUT_S,
        )
        if position_hz is None:
            position_hz = simulator_position_hz(fp.plan, self.speedup)
        return connect(
            fp,
            link,
            tap=tap,
            on_message=on_message,
            position_hz=position_hz,
            speedup=self.speedup,
        )

    def stop(self) -> None:
        if self.child is not None:
            self.child.stop()

    def energy_j(self) -> dict[int, float]:
        return {} if self.child is None else self.child.energy_j()


# -- real ArduCopter SITL -------------------------------------------------------------


def enter_autopilot_namespace(
    binary: Path, *, firmware: Firmware, signing: bool
) -> None:
    """Refuse what cannot work before anything is written; then move this
    process into a private network namespace (ArduPilot SITL binds ports on
    every interface; inside, nothing outside can reach them).

    Raises
    ------
    UsageError
        Not an ArduPilot plan, signing asked for, no executable ``binary``, or
        no private network namespace possible here.
    """
    if firmware != "ardupilot":
        raise UsageError(
            "--autopilot flies ArduCopter SITL: plan with --firmware ardupilot"
        )
    if signing:
        raise UsageError("--autopilot: signing is not set up on ArduPilot SITL here")
    if not (binary.is_file() and os.access(binary, os.X_OK)):
        raise UsageError(
            f"--autopilot {binary}: no executable ArduCopter SITL binary "
            "there (see README, 'Flying ArduPilot SITL')"
        )
    enter_private_netns()


class ArduPilotFleet:
    """:class:`Vehicles`: one ArduCopter SITL (``binary``) per planned vehicle,
    working directories under ``parent_dir``, beacons from ``world`` (a
    world.json), all pushing to our ``udpin`` port :data:`AUTOPILOT_GCS_PORT`."""

    def __init__(
        self, binary: Path, plan: Plan, world: Path, parent_dir: Path, speedup: float
    ) -> None:
        self.binary = binary
        self.plan = plan
        self.world = world
        self.parent_dir = parent_dir
        self.speedup = speedup
        self.sitl: ArduPilotSitl | None = None

    def start(self) -> str:
        self.sitl = ArduPilotSitl(
            SitlConfig(
                binary=self.binary,
                parent_dir=self.parent_dir,
                vehicles=len(self.plan.routes),
                # No homes: each boots at its launch point in world.json.
                world=load_world(
                    self.world.read_text(encoding="utf-8"), source=str(self.world)
                ),
                speedup=self.speedup,
                gcs_port=AUTOPILOT_GCS_PORT,
            )
        )
        self.sitl.start()
        return (
            f"({len(self.plan.routes)} ArduCopter SITL instances under "
            f"{self.sitl.config.parent_dir})"
        )

    def connect(
        self,
        fp: FlightPlan,
        *,
        tap: Tap | None,
        on_message: Callable[[Received], None] | None,
        position_hz: float | None,
    ) -> Fleet:
        link = LinkOptions(
            vehicles=f"udpin:127.0.0.1:{AUTOPILOT_GCS_PORT}",
            connect_timeout_s=CONNECT_TIMEOUT_S,
        )
        return connect(
            fp,
            link,
            tap=tap,
            on_message=on_message,
            position_hz=position_hz,
            speedup=self.speedup,
        )

    def stop(self) -> None:
        if self.sitl is not None:
            self.sitl.stop()

    def energy_j(self) -> dict[int, float]:
        return {}

"""Start and stop real ArduCopter SITL instances (``gcs run --autopilot PATH``, tests).

Each vehicle gets a fresh working directory ``<parent>/vehicle-<sysid>`` (no
stale ``eeprom.bin``: parameters and mission start from the defaults), our RSSI
payload ``payload/ardupilot/rssi.lua`` in its ``scripts/`` with the beacons
file written from a :class:`planner.types.World`, and an extra defaults file
that enables Lua scripting plus the caller's parameter overrides. It runs::

    arducopter --model + --speedup S --defaults copter.parm,extra.parm \\
               --sysid K --home LAT,LON,ALT_AMSL,HEADING -I<i> --serial0 LINK

with ``LINK`` either ``udpclient:127.0.0.1:PORT`` (every vehicle pushes to one
gcs ``udpin`` port and boots at once) or ``tcp:0`` (the gcs connects to
``127.0.0.1:5760 + 10*i``; the vehicle waits for that client before it
boots). stdout and stderr go to ``ardupilot.log`` in the working directory.

Every instance is ended by its PID (SIGTERM, then SIGKILL after
``stop_timeout_s``) when the context exits, at interpreter exit, and, on
Linux, when the starting thread dies (``PR_SET_PDEATHSIG``), so a killed test
leaves no autopilot behind. ArduPilot binds some ports on all interfaces:
start it inside a private network namespace (:mod:`gcs.netns`).

This module is a library: it prints nothing and raises
:class:`gcs.errors.UsageError` for a bad binary, parameter file or config.
"""

from __future__ import annotations

import atexit
import contextlib
import ctypes
import ctypes.util
import math
import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import Literal, Self

from gcs.errors import LinkError, UsageError
from planner.types import GeoPoint, World

__all__ = [
    "ARDUCOPTER_CLIMB_M_S",
    "ARDUCOPTER_DESCENT_M_S",
    "DEFAULT_PAYLOAD",
    "SCRIPTING_PARAMS",
    "ArduPilotSitl",
    "SitlConfig",
    "SitlVehicle",
    "beacons_file_text",
    "die_with_parent",
    "extra_parm_text",
]

LinkKind = Literal["udpclient", "tcp"]

ARDUCOPTER_CLIMB_M_S = 2.5
"""ArduCopter's WPNAV_SPEED_UP default (250 cm/s): how fast its missions climb."""
ARDUCOPTER_DESCENT_M_S = 1.5
"""ArduCopter's WPNAV_SPEED_DN default (150 cm/s), its landing speed above
LAND_ALT_LOW when LAND_SPEED_HIGH is 0."""

DEFAULT_PAYLOAD = Path(__file__).resolve().parent.parent / "payload/ardupilot/rssi.lua"
BEACONS_FILE = "rssi_beacons.txt"
EXTRA_PARM_FILE = "gcs-extra.parm"
LOG_FILE = "ardupilot.log"
# Written into each working directory we make, so that only directories this
# module made are ever deleted to start afresh.
_MARKER = ".gcs-ardupilot-sitl"
# Lua on; 200 kB heap is plenty for rssi.lua (it needs about 40 kB).
SCRIPTING_PARAMS: Mapping[str, float] = {"SCR_ENABLE": 1, "SCR_HEAP_SIZE": 200_000}
TCP_BASE_PORT = 5760
_PORTS_PER_INSTANCE = 10
_PR_SET_PDEATHSIG = 1


@dataclass(frozen=True, slots=True, kw_only=True)
class SitlConfig:
    """How to start the vehicles.

    Parameters
    ----------
    binary
        The ``arducopter`` SITL executable.
    parent_dir
        Where the per-vehicle working directories ``vehicle-<sysid>`` go.
    homes
        One home (shared) or one per vehicle; ``alt_m`` is AMSL metres.
        Empty: each vehicle's launch point in the world, else the world's home.
    vehicles
        Number of instances; sysids ``first_sysid ..``.
    world
        Beacons for the payload's simulated receiver; None: no beacons file
        (rssi.lua then says so and stays silent). Shadowing and quantization
        are not simulated on the autopilot: its readings are exact eq. 1.
    link
        ``"udpclient"``: push to ``127.0.0.1:gcs_port``; ``"tcp"``: serve
        ``5760 + 10*i`` and wait for the gcs to connect.
    params
        Parameter overrides (name -> value), after :data:`SCRIPTING_PARAMS`.
        A gcs that arms in AUTO with no pilot needs ``AUTO_OPTIONS: 3``
        (arming in AUTO allowed, take off without raising the throttle).
    defaults
        ArduPilot's defaults file; None: ``copter.parm`` next to the binary.
    payload
        The Lua script copied to ``scripts/``; None: no script.
    """

    binary: Path
    parent_dir: Path
    homes: tuple[GeoPoint, ...] = ()
    vehicles: int = 1
    first_sysid: int = 1
    world: World | None = None
    link: LinkKind = "udpclient"
    gcs_host: str = "127.0.0.1"
    gcs_port: int = 14550
    speedup: float = 10.0
    heading_deg: float = 0.0
    model: str = "+"
    first_instance: int = 0
    params: Mapping[str, float] = field(default_factory=dict)
    defaults: Path | None = None
    payload: Path | None = DEFAULT_PAYLOAD
    stop_timeout_s: float = 5.0

    def __post_init__(self) -> None:
        if self.vehicles < 1:
            raise UsageError(f"vehicles must be >= 1, got {self.vehicles}")
        if not 1 <= self.first_sysid <= 255 - self.vehicles + 1:
            raise UsageError(f"sysids {self.first_sysid}.. do not fit in 1..255")
        if not self.homes and self.world is None:
            raise UsageError("give a home per vehicle (homes=...) or a world")
        if len(self.homes) not in (0, 1, self.vehicles):
            raise UsageError(
                f"{len(self.homes)} homes for {self.vehicles} vehicles; "
                "give one (shared) or one per vehicle"
            )
        if not (math.isfinite(self.speedup) and self.speedup > 0):
            raise UsageError(f"speedup must be > 0, got {self.speedup}")
        if self.link not in ("udpclient", "tcp"):
            raise UsageError(f"link must be 'udpclient' or 'tcp', got {self.link!r}")
        if not 0 < self.gcs_port < 65536:
            raise UsageError(f"gcs_port {self.gcs_port} is not a UDP port")
        if self.stop_timeout_s <= 0:
            raise UsageError("stop_timeout_s must be > 0")
        for name, value in self.params.items():
            if not name or not name.replace("_", "").isalnum() or len(name) > 16:
                raise UsageError(f"{name!r} is not an ArduPilot parameter name")
            if not math.isfinite(value):
                raise UsageError(f"parameter {name} must be finite, got {value!r}")

    def home_of(self, index: int) -> GeoPoint:
        """The home (AMSL) of vehicle ``index`` (0-based): given, else its
        launch point in the world (where the plan has it take off), else the
        world's home."""
        if not self.homes:
            assert self.world is not None  # checked in __post_init__
            home = self.world.home
            sysid = self.first_sysid + index
            for lp in self.world.launch:
                if lp.sysid == sysid:
                    p = lp.position
                    return GeoPoint(
                        lat_deg=p.lat_deg, lon_deg=p.lon_deg, alt_m=home.alt_m + p.alt_m
                    )
            return home
        return self.homes[index if len(self.homes) > 1 else 0]


@dataclass(frozen=True, slots=True, kw_only=True)
class SitlVehicle:
    """One running instance."""

    sysid: int
    instance: int
    pid: int
    workdir: Path
    log_path: Path
    home: GeoPoint
    # 127.0.0.1 port of SERIAL0 for ``link="tcp"``; None for udpclient.
    tcp_port: int | None


def extra_parm_text(overrides: Mapping[str, float]) -> str:
    """The extra defaults file: scripting on, then ``overrides`` (later wins)."""
    merged = {**SCRIPTING_PARAMS, **overrides}
    return "".join(f"{name} {value:g}\n" for name, value in merged.items())


def beacons_file_text(world: World) -> str:
    """``rssi_beacons.txt`` for rssi.lua (format documented at the top of the script).

    Beacon altitudes in a world are metres above home; the file wants AMSL,
    so the world's home altitude is added. Latitude and longitude are degE7
    integers because ArduPilot's Lua numbers are 32-bit floats.
    """
    r = world.radio
    lines = [
        "# rssi_beacons.txt for rssi.lua, written by gcs.ardupilot_sitl",
        "p0_dbm,d0_m,exponent,range_m",
        f"{r.p0_dbm!r},{r.d0_m!r},{r.exponent!r},{world.range_m!r}",
        "number,lat_e7,lon_e7,alt_amsl_m",
    ]
    for b in sorted(world.beacons, key=lambda b: b.number):
        alt_amsl_m = world.home.alt_m + b.position.alt_m
        lines.append(
            f"{b.number},{round(b.position.lat_deg * 1e7)},"
            f"{round(b.position.lon_deg * 1e7)},{alt_amsl_m:.3f}"
        )
    return "\n".join(lines) + "\n"


def _check_executable(path: Path, what: str) -> Path:
    if not path.is_file():
        raise UsageError(
            f"{what} {path} does not exist; build ArduCopter for the sitl board "
            "(./waf configure --board sitl && ./waf copter) or point "
            "GCS_ARDUPILOT_BIN / --autopilot at it"
        )
    if not os.access(path, os.X_OK):
        raise UsageError(f"{what} {path} is not executable; chmod +x it")
    return path


def die_with_parent() -> None:
    """preexec_fn: SIGTERM this child when the thread that started it dies
    (Linux ``PR_SET_PDEATHSIG``), so a gcs killed with SIGKILL leaves no
    vehicle behind."""
    libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
    libc.prctl(_PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)


def _fresh_dir(path: Path) -> None:
    if path.exists():
        if not (path / _MARKER).exists():
            raise UsageError(
                f"{path} exists and was not made by gcs.ardupilot_sitl; "
                "choose another parent directory or remove it"
            )
        shutil.rmtree(path)
    path.mkdir(parents=True)
    (path / _MARKER).write_text("made by gcs.ardupilot_sitl; deleted on reuse\n")


class ArduPilotSitl:
    """N ArduCopter SITL processes; a context manager that always ends them.

    >>> with ArduPilotSitl(config) as sitl:      # doctest: +SKIP
    ...     port = sitl.vehicles[0].tcp_port
    """

    def __init__(self, config: SitlConfig) -> None:
        self.config = config
        binary = _check_executable(config.binary, "ArduPilot SITL binary")
        self._binary = binary.resolve()
        defaults = config.defaults or binary.parent / "copter.parm"
        if not defaults.is_file():
            raise UsageError(
                f"ArduPilot defaults file {defaults} does not exist; put "
                "ArduPilot's Tools/autotest/default_params/copter.parm next to "
                "the binary or pass defaults="
            )
        self._defaults = defaults.resolve()
        if config.payload is not None and not config.payload.is_file():
            raise UsageError(f"payload script {config.payload} does not exist")
        self._procs: list[subprocess.Popen[bytes]] = []
        self.vehicles: list[SitlVehicle] = []
        self._atexit_registered = False

    def __enter__(self) -> Self:
        self.start()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.stop()

    def _prepare(self, index: int) -> tuple[Path, list[str]]:
        cfg = self.config
        sysid = cfg.first_sysid + index
        instance = cfg.first_instance + index
        workdir = (cfg.parent_dir / f"vehicle-{sysid}").resolve()
        _fresh_dir(workdir)
        extra = workdir / EXTRA_PARM_FILE
        extra.write_text(extra_parm_text(cfg.params))
        if cfg.payload is not None:
            scripts = workdir / "scripts"
            scripts.mkdir()
            shutil.copyfile(cfg.payload, scripts / cfg.payload.name)
            if cfg.world is not None:
                (scripts / BEACONS_FILE).write_text(beacons_file_text(cfg.world))
        home = cfg.home_of(index)
        serial0 = (
            f"udpclient:{cfg.gcs_host}:{cfg.gcs_port}"
            if cfg.link == "udpclient"
            else "tcp:0"
        )
        args = [
            str(self._binary),
            "--model",
            cfg.model,
            "--speedup",
            f"{cfg.speedup:g}",
            "--defaults",
            f"{self._defaults},{extra}",
            "--sysid",
            str(sysid),
            "--home",
            f"{home.lat_deg:.9f},{home.lon_deg:.9f},{home.alt_m:.3f},{cfg.heading_deg:g}",
            f"-I{instance}",
            "--serial0",
            serial0,
        ]
        return workdir, args

    def start(self) -> list[SitlVehicle]:
        """Start every instance; on any failure the ones started are stopped."""
        if self._procs:
            raise UsageError("these SITL instances are already running")
        cfg = self.config
        self.vehicles = []
        try:
            for index in range(cfg.vehicles):
                workdir, args = self._prepare(index)
                log_path = workdir / LOG_FILE
                with log_path.open("wb") as log:
                    proc = subprocess.Popen(
                        args,
                        cwd=workdir,
                        stdin=subprocess.DEVNULL,
                        stdout=log,
                        stderr=subprocess.STDOUT,
                        preexec_fn=die_with_parent
                        if sys.platform.startswith("linux")
                        else None,
                    )
                self._procs.append(proc)
                if not self._atexit_registered:
                    atexit.register(self.stop)
                    self._atexit_registered = True
                instance = cfg.first_instance + index
                self.vehicles.append(
                    SitlVehicle(
                        sysid=cfg.first_sysid + index,
                        instance=instance,
                        pid=proc.pid,
                        workdir=workdir,
                        log_path=log_path,
                        home=cfg.home_of(index),
                        tcp_port=TCP_BASE_PORT + _PORTS_PER_INSTANCE * instance
                        if cfg.link == "tcp"
                        else None,
                    )
                )
        except BaseException:
            self.stop()
            raise
        return list(self.vehicles)

    def check_alive(self) -> None:
        """Raise LinkError naming any instance that has exited, with its log tail."""
        for vehicle, proc in zip(self.vehicles, self._procs, strict=True):
            code = proc.poll()
            if code is not None:
                tail = ""
                with contextlib.suppress(OSError):
                    tail = vehicle.log_path.read_text(errors="replace")[-600:]
                raise LinkError(
                    f"ArduPilot SITL sysid {vehicle.sysid} (pid {vehicle.pid}) exited "
                    f"with code {code}; log {vehicle.log_path}:\n{tail}"
                )

    def cpu_s(self) -> dict[int, float]:
        """CPU seconds (user + system) used so far by each running instance, by sysid."""
        ticks = os.sysconf("SC_CLK_TCK")
        used: dict[int, float] = {}
        for vehicle in self.vehicles:
            try:
                stat = Path(f"/proc/{vehicle.pid}/stat").read_text()
            except OSError:
                continue
            # Fields after the ")" of the command name; utime, stime are 14, 15.
            fields = stat.rsplit(")", 1)[1].split()
            used[vehicle.sysid] = (int(fields[11]) + int(fields[12])) / ticks
        return used

    def stop(self) -> None:
        """End every instance by PID: SIGTERM, then SIGKILL after the timeout. Idempotent."""
        procs, self._procs = self._procs, []
        for proc in procs:
            if proc.poll() is None:
                with contextlib.suppress(ProcessLookupError):
                    proc.send_signal(signal.SIGTERM)
        deadline = time.monotonic() + self.config.stop_timeout_s
        for proc in procs:
            try:
                proc.wait(timeout=max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                with contextlib.suppress(ProcessLookupError):
                    proc.kill()
                proc.wait()
        if self._atexit_registered:
            atexit.unregister(self.stop)
            self._atexit_registered = False

"""``python -m sitl``: parse flags, run the simulator, stop cleanly on a signal.

On start it prints one JSON line to stdout,
``{"event": "ready", "vehicles": [{"sysid": 1, "port": 14560}, ...]}``, and on
exit another, ``{"event": "stopped", ...}``, with the achieved speedup, the
per-vehicle counters and energy used. Logs go to stderr.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import re
import signal
import sys
import time
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path
from types import FrameType

from planner.errors import InvalidScenarioError
from planner.types import GeoPoint, World
from sitl.autopilot import DEFAULT_BOOT_S, DEFAULT_HOME, VehicleConfig
from sitl.battery import BatteryModel
from sitl.errors import SitlError, SitlUsageError
from sitl.faults import Faults, FaultSpec, parse_split
from sitl.mission_server import DEFAULT_CAPACITY
from sitl.server import ServerConfig, Simulator
from sitl.vehicle import FlightParams
from sitl.world import load_world

__all__ = ["build_parser", "config_from_args", "main"]

log = logging.getLogger("sitl")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m sitl",
        description=(
            "Simulated MAVLink vehicles on loopback UDP: mission protocol, "
            "commands, point-mass flight, battery, and an RSSI payload."
        ),
    )
    add_arguments(p)
    return p


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The simulator's flags (``gcs sitl`` forwards the same ones)."""
    g = p.add_argument_group("vehicles and links")
    g.add_argument("--vehicles", type=int, default=1, help="number of vehicles (1)")
    g.add_argument(
        "--base-port",
        type=int,
        default=14560,
        help="vehicle i listens on base+i (14560); 0 = any free port each",
    )
    g.add_argument("--host", default="127.0.0.1", help="bind address (127.0.0.1)")
    g.add_argument(
        "--gcs",
        metavar="udp:HOST:PORT",
        help="also push every vehicle's traffic to this GCS port (QGC style)",
    )
    g.add_argument(
        "--autopilot",
        choices=("ardupilot", "px4"),
        default="ardupilot",
        help="mode numbering and seq-0-is-home convention (ardupilot)",
    )
    g.add_argument(
        "--signing-key", metavar="HEX", help="MAVLink 2 signing key (64 hex)"
    )
    g.add_argument("--seed", type=int, default=0, help="seed for faults (0)")
    f = p.add_argument_group("flight and battery")
    f.add_argument("--speedup", type=float, default=20.0, help="sim/wall speed (20)")
    f.add_argument("--speed", type=float, default=10.0, help="cruise m/s (10)")
    f.add_argument("--climb-speed", type=float, default=5.0, help="m/s (5)")
    f.add_argument("--descent-speed", type=float, default=3.0, help="m/s (3)")
    f.add_argument("--acceptance-radius", type=float, default=2.0, help="m (2)")
    f.add_argument("--takeoff-alt", type=float, default=10.0, help="m (10)")
    f.add_argument("--rtl-alt", type=float, default=15.0, help="m (15)")
    f.add_argument(
        "--rtl-loiter-s",
        type=float,
        default=5.0,
        help="hover over home before an RTL lands, s (5, ArduCopter RTL_LOIT_TIME)",
    )
    f.add_argument(
        "--land-speed",
        type=float,
        default=0.5,
        help="landing speed below --land-alt-low, m/s (0.5, ArduCopter LAND_SPEED)",
    )
    f.add_argument(
        "--land-alt-low",
        type=float,
        default=10.0,
        help="height below which a landing slows to --land-speed, m (10, "
        "ArduCopter LAND_ALT_LOW)",
    )
    f.add_argument(
        "--disarm-delay",
        type=int,
        default=0,
        help="armed and idle on the ground this long, a vehicle disarms, whole "
        "s (ArduCopter DISARM_DELAY, PX4 COM_DISARM_PRFLT; both 10 by default). "
        "0 = never, the default here: at --speedup 100, 10 s of flight is "
        "100 ms of wall time, less than a loaded machine's command round trips",
    )
    f.add_argument(
        "--home",
        metavar="LAT,LON[,ALT]",
        help="home of every vehicle (default: each vehicle at its world.json "
        "launch point, else the world home, or Zurich)",
    )
    f.add_argument("--move-j-per-m", type=float, default=13.19, help="e_mo (13.19)")
    f.add_argument(
        "--hover-j-per-s",
        type=float,
        default=308.71 / 2.0,
        help="J per hover second (e_p / hover_s = 154.355)",
    )
    f.add_argument("--battery-j", type=float, default=300_000.0, help="e_eta (300000)")
    f.add_argument("--reserve-j", type=float, default=0.0, help="RTL reserve J (0)")
    f.add_argument(
        "--capacity", type=int, default=DEFAULT_CAPACITY, help="mission items (700)"
    )
    f.add_argument(
        "--gps-fix-delay", type=float, default=0.0, help="wall s to 3D fix (0)"
    )
    f.add_argument(
        "--boot-s",
        type=float,
        default=DEFAULT_BOOT_S,
        help=(
            f"wall s after boot with no mission store, fix or home "
            f"({DEFAULT_BOOT_S:g}; 0 = ready at once)"
        ),
    )
    f.add_argument("--energy-log", metavar="PATH", help="append energy JSON lines")
    r = p.add_argument_group("payload")
    r.add_argument("--world", metavar="world.json", help="RSSI ground truth")
    r.add_argument("--rssi-hz", type=float, default=5.0, help="samples/sim s (5)")
    x = p.add_argument_group("faults (N for both ways, or in:N,out:M)")
    x.add_argument("--loss", default="0", help="datagrams lost, %%")
    x.add_argument("--duplicate", default="0", help="datagrams sent twice, %%")
    x.add_argument("--reorder", default="0", help="datagrams held back, %%")
    x.add_argument("--corrupt", default="0", help="datagrams with flipped bits, %%")
    x.add_argument("--latency-ms", default="0", help="added delay, ms")
    x.add_argument(
        "--kill-vehicle",
        action="append",
        default=[],
        metavar="SYSID@SECONDS",
        help="stop answering at this wall time (repeatable)",
    )
    x.add_argument(
        "--reboot-vehicle",
        action="append",
        default=[],
        metavar="SYSID@SECONDS",
        help="reboot at this wall time (repeatable)",
    )
    o = p.add_argument_group("run")
    o.add_argument("--duration", type=float, help="exit after this many wall seconds")
    o.add_argument(
        "--log-level", default="INFO", choices=("DEBUG", "INFO", "WARNING", "ERROR")
    )


def _gcs(text: str | None) -> tuple[str, int] | None:
    if text is None:
        return None
    parts = text.split(":")
    if len(parts) != 3 or parts[0] != "udp" or not parts[2].isdigit():
        raise SitlUsageError(f"--gcs {text!r}: expected udp:HOST:PORT")
    return parts[1], int(parts[2])


def _home(text: str | None, world: World | None) -> GeoPoint:
    if text is None:
        return world.home if world is not None else DEFAULT_HOME
    try:
        nums = [float(v) for v in text.split(",")]
        if len(nums) not in (2, 3):
            raise ValueError(text)
        return GeoPoint(
            lat_deg=nums[0], lon_deg=nums[1], alt_m=nums[2] if len(nums) == 3 else 0.0
        )
    except (ValueError, InvalidScenarioError) as err:
        raise SitlUsageError(f"--home {text!r}: expected LAT,LON[,ALT]") from err


def _launch_homes(world: World | None) -> dict[int, GeoPoint]:
    """``sysid -> boot position`` (AMSL) from the world's launch points."""
    if world is None:
        return {}
    return {
        p.sysid: GeoPoint(
            lat_deg=p.position.lat_deg,
            lon_deg=p.position.lon_deg,
            alt_m=world.home.alt_m + p.position.alt_m,
        )
        for p in world.launch
    }


def _at(values: list[str], flag: str, n: int) -> tuple[tuple[int, float], ...]:
    out = []
    for v in values:
        sysid, _, seconds = v.partition("@")
        try:
            pair = (int(sysid), float(seconds))
        except ValueError as err:
            raise SitlUsageError(f"{flag} {v!r}: expected SYSID@SECONDS") from err
        if not 1 <= pair[0] <= n or not math.isfinite(pair[1]) or pair[1] < 0:
            raise SitlUsageError(f"{flag} {v!r}: no such vehicle or bad time")
        out.append(pair)
    return tuple(out)


def _key(text: str | None) -> bytes | None:
    if text is None:
        return None
    try:
        key = bytes.fromhex(text)
    except ValueError as err:
        raise SitlUsageError("--signing-key must be 64 hexadecimal digits") from err
    if len(key) != 32:
        raise SitlUsageError("--signing-key must be 64 hexadecimal digits (32 bytes)")
    return key


_FLIGHT_FLAGS = {
    "cruise_speed_m_s": "speed",
    "climb_speed_m_s": "climb_speed",
    "descent_speed_m_s": "descent_speed",
    "acceptance_radius_m": "acceptance_radius",
    "takeoff_alt_m": "takeoff_alt",
    "rtl_alt_m": "rtl_alt",
    "rtl_loiter_s": "rtl_loiter_s",
    "land_speed_m_s": "land_speed",
    "land_alt_low_m": "land_alt_low",
    "rssi_hz": "rssi_hz",
    "disarm_delay_s": "disarm_delay",
}
""":class:`FlightParams` field -> the flag (argparse dest) that sets it."""
_BATTERY_FLAGS = {
    "move_j_per_m": "move_j_per_m",
    "hover_j_per_s": "hover_j_per_s",
    "capacity_j": "battery_j",
    "reserve_j": "reserve_j",
}
""":class:`BatteryModel` field -> its flag, as :data:`_FLIGHT_FLAGS`."""


def _flag_named(message: str) -> str:
    """A model's refusal ("rtl_loiter_s must be ...") with the field named by
    its flag ("--rtl-loiter-s must be ..."), as the user typed it."""
    for name, dest in (*_FLIGHT_FLAGS.items(), *_BATTERY_FLAGS.items()):
        flag = "--" + dest.replace("_", "-")
        message = re.sub(rf"\b(battery )?{name}\b", flag, message)
    return message


def config_from_args(args: argparse.Namespace) -> ServerConfig:
    """Validate parsed flags into a :class:`ServerConfig`."""
    if not 1 <= args.vehicles <= 254:
        raise SitlUsageError(f"--vehicles {args.vehicles}: give 1..254")
    if not (args.base_port >= 0 and args.base_port + args.vehicles - 1 <= 65535):
        raise SitlUsageError(f"--base-port {args.base_port}: ports out of range")
    if not (math.isfinite(args.speedup) and args.speedup > 0):
        raise SitlUsageError("--speedup must be > 0")
    world = load_world(args.world) if args.world else None
    try:
        battery = BatteryModel(
            **{name: getattr(args, dest) for name, dest in _BATTERY_FLAGS.items()}
        )
        flight = FlightParams(
            **{name: getattr(args, dest) for name, dest in _FLIGHT_FLAGS.items()},
            battery=battery,
        )
    except ValueError as err:
        raise SitlUsageError(_flag_named(str(err))) from err
    home = _home(args.home, world)
    splits = {
        name: parse_split(getattr(args, name), flag=f"--{name.replace('_', '-')}")
        for name in ("loss", "duplicate", "reorder", "corrupt", "latency_ms")
    }

    def spec(side: int) -> FaultSpec:
        return FaultSpec(
            loss_pct=splits["loss"][side],
            duplicate_pct=splits["duplicate"][side],
            reorder_pct=splits["reorder"][side],
            corrupt_pct=splits["corrupt"][side],
            latency_ms=splits["latency_ms"][side],
        )

    launch = _launch_homes(world) if args.home is None else {}
    try:
        vehicles = tuple(
            VehicleConfig(
                sysid=i + 1,
                autopilot=args.autopilot,
                home=launch.get(i + 1, home),
                flight=flight,
                capacity=args.capacity,
                gps_fix_delay_s=args.gps_fix_delay,
                boot_s=args.boot_s,
            )
            for i in range(args.vehicles)
        )
    except ValueError as err:
        raise SitlUsageError(f"--boot-s / --gps-fix-delay: {err}") from err
    return ServerConfig(
        vehicles=vehicles,
        host=args.host,
        base_port=args.base_port,
        gcs=_gcs(args.gcs),
        speedup=args.speedup,
        world=world,
        faults=Faults(inbound=spec(0), outbound=spec(1)),
        kill_at_s=_at(args.kill_vehicle, "--kill-vehicle", args.vehicles),
        reboot_at_s=_at(args.reboot_vehicle, "--reboot-vehicle", args.vehicles),
        signing_key=_key(args.signing_key),
        seed=args.seed,
    )


def _emit(doc: dict[str, object]) -> None:
    sys.stdout.write(json.dumps(doc) + "\n")
    sys.stdout.flush()


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(
        level=args.log_level, format="sitl %(levelname)s %(message)s", stream=sys.stderr
    )
    try:
        config = config_from_args(args)
        sim = Simulator(config)
    except SitlError as err:
        print(f"sitl: error: {err}", file=sys.stderr)
        return 2
    stop = {"flag": False}

    def on_signal(signum: int, frame: FrameType | None) -> None:
        stop["flag"] = True

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    deadline = (
        None if args.duration is None else time.monotonic() + max(0.0, args.duration)
    )
    energy_path = Path(args.energy_log) if args.energy_log else None
    written = {n: 0 for n in sim.ports}
    try:
        _emit(
            {
                "event": "ready",
                "autopilot": args.autopilot,
                "speedup": config.speedup,
                "vehicles": [{"sysid": s, "port": p} for s, p in sim.ports.items()],
            }
        )
        log.info(
            "%d vehicle(s) on udp %s ports %s",
            len(config.vehicles),
            config.host,
            ",".join(str(p) for p in sim.ports.values()),
        )
        while not stop["flag"]:
            if deadline is not None and time.monotonic() >= deadline:
                break
            sim.run_once()
            if energy_path is not None:
                _append_energy(sim, energy_path, written)
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        stats = sim.stats()
        stats["cpu_s"] = round(time.process_time(), 3)
        stats["energy"] = [asdict(r) for r in sim.energy()]
        sim.close()
        for rec in stats["energy"]:
            log.info(
                "sysid %d: energy used %.1f J (%.1f m, %.1f s hover)",
                rec["sysid"],
                rec["energy_used_j"],
                rec["horizontal_m"],
                rec["hover_s"],
            )
        _emit({"event": "stopped", **stats})
    return 0


def _append_energy(sim: Simulator, path: Path, written: dict[int, int]) -> None:
    for sysid in written:
        records = sim.vehicle(sysid).energy_records
        if len(records) > written[sysid]:
            with path.open("a", encoding="utf-8") as fh:
                for rec in records[written[sysid] :]:
                    fh.write(json.dumps(asdict(rec)) + "\n")
            written[sysid] = len(records)

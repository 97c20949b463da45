"""Ground control for cooperative multi-UAV RSSI trilateration, as a library.

The steps the ``gcs`` commands run, with typed arguments (the commands in
:mod:`gcs.commands` only parse, call these and print)::

    record = read_plan_file(Path("out"))              # plan.json -> PlanRecord
    fp = load_flight_plan(Path("out"))                # + the missions to fly
    with connect(fp, LinkOptions(vehicles="udp:127.0.0.1:14560-14571")) as fleet:
        upload_missions(fleet, fp)
        verify_missions(fleet, fp)
    ...
    result = locate_flight(record, samples, radio=radio_model(world))

Links carry real MAVLink 2 bytes: UDP, TCP, or :class:`MemoryLink` to an
in-process peer on a :class:`VirtualClock`. Errors derive from
:class:`GcsError`; each carries the process exit code the CLI uses.

The names load on first use (PEP 562), so ``import gcs`` (and ``gcs --help``)
loads no MAVLink dialect, numpy or solver.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from gcs.abort import AbortFailedError as AbortFailedError
    from gcs.abort import AbortResult as AbortResult
    from gcs.abort import HeldReturn as HeldReturn
    from gcs.abort import VehicleAbort as VehicleAbort
    from gcs.abort import abort_fleet as abort_fleet
    from gcs.abort import return_home as return_home
    from gcs.ardupilot_sitl import ArduPilotSitl as ArduPilotSitl
    from gcs.ardupilot_sitl import SitlConfig as SitlConfig
    from gcs.embedded_run import run_mission as run_mission
    from gcs.energy_calibration import calibrate_flights as calibrate_flights
    from gcs.errors import FlightFailedError as FlightFailedError
    from gcs.errors import GcsError as GcsError
    from gcs.errors import LinkError as LinkError
    from gcs.errors import LinkTimeoutError as LinkTimeoutError
    from gcs.errors import MissionFailedError as MissionFailedError
    from gcs.errors import MissionMismatchError as MissionMismatchError
    from gcs.errors import MissionRejectedError as MissionRejectedError
    from gcs.errors import UsageError as UsageError
    from gcs.errors import VehicleMismatchError as VehicleMismatchError
    from gcs.export import reexport as reexport
    from gcs.export import render_record as render_record
    from gcs.export import write_outputs as write_outputs
    from gcs.fleet_flight import FlightOptions as FlightOptions
    from gcs.fleet_flight import FlightResult as FlightResult
    from gcs.fleet_flight import fly as fly
    from gcs.fleet_flight import fly_mission as fly_mission
    from gcs.fleet_flight import open_flight as open_flight
    from gcs.flight import FlightPlan as FlightPlan
    from gcs.flight import VehicleFlight as VehicleFlight
    from gcs.flight import load_flight_plan as load_flight_plan
    from gcs.journal import Sample as Sample
    from gcs.journal import read_journal as read_journal
    from gcs.link import Endpoint as Endpoint
    from gcs.link import Fleet as Fleet
    from gcs.link import MemoryLink as MemoryLink
    from gcs.link import MemoryPeer as MemoryPeer
    from gcs.link import Received as Received
    from gcs.link import TcpLink as TcpLink
    from gcs.link import UdpLink as UdpLink
    from gcs.link import VirtualClock as VirtualClock
    from gcs.link import open_links as open_links
    from gcs.link import parse_endpoints as parse_endpoints
    from gcs.link import parse_signing_key as parse_signing_key
    from gcs.localization import LocateResult as LocateResult
    from gcs.localization import locate_flight as locate_flight
    from gcs.localization import radio_model as radio_model
    from gcs.localization import samples_from_journal as samples_from_journal
    from gcs.localization import samples_from_tlog as samples_from_tlog
    from gcs.localization import write_fixes as write_fixes
    from gcs.mission_client import Clear as Clear
    from gcs.mission_client import Download as Download
    from gcs.mission_client import Timeouts as Timeouts
    from gcs.mission_client import Upload as Upload
    from gcs.mission_client import compare_missions as compare_missions
    from gcs.mission_client import run_transfers as run_transfers
    from gcs.plan_files import read_plan_file as read_plan_file
    from gcs.planning import check_feasible as check_feasible
    from gcs.planning import plan_outputs as plan_outputs
    from gcs.planning import plan_scenario as plan_scenario
    from gcs.planning import read_targets as read_targets
    from gcs.proximity import ProximityMonitor as ProximityMonitor
    from gcs.refine import locate_merged as locate_merged
    from gcs.refine import refine_scenario as refine_scenario
    from gcs.refine import select_targets as select_targets
    from gcs.session import LinkOptions as LinkOptions
    from gcs.session import check_vehicles as check_vehicles
    from gcs.session import connect as connect
    from gcs.session import upload_missions as upload_missions
    from gcs.session import upload_plan as upload_plan
    from gcs.session import verify_missions as verify_missions
    from gcs.tlog_samples import read_tlog_samples as read_tlog_samples

_EXPORTS: dict[str, str] = {
    "AbortFailedError": "gcs.abort",
    "AbortResult": "gcs.abort",
    "HeldReturn": "gcs.abort",
    "ArduPilotSitl": "gcs.ardupilot_sitl",
    "Clear": "gcs.mission_client",
    "Download": "gcs.mission_client",
    "Endpoint": "gcs.link",
    "Fleet": "gcs.link",
    "FlightFailedError": "gcs.errors",
    "FlightOptions": "gcs.fleet_flight",
    "FlightPlan": "gcs.flight",
    "FlightResult": "gcs.fleet_flight",
    "GcsError": "gcs.errors",
    "LinkError": "gcs.errors",
    "LinkOptions": "gcs.session",
    "LinkTimeoutError": "gcs.errors",
    "LocateResult": "gcs.localization",
    "MemoryLink": "gcs.link",
    "MemoryPeer": "gcs.link",
    "MissionFailedError": "gcs.errors",
    "MissionMismatchError": "gcs.errors",
    "MissionRejectedError": "gcs.errors",
    "ProximityMonitor": "gcs.proximity",
    "Received": "gcs.link",
    "Sample": "gcs.journal",
    "SitlConfig": "gcs.ardupilot_sitl",
    "TcpLink": "gcs.link",
    "Timeouts": "gcs.mission_client",
    "UdpLink": "gcs.link",
    "Upload": "gcs.mission_client",
    "UsageError": "gcs.errors",
    "VehicleAbort": "gcs.abort",
    "VehicleFlight": "gcs.flight",
    "VehicleMismatchError": "gcs.errors",
    "VirtualClock": "gcs.link",
    "abort_fleet": "gcs.abort",
    "calibrate_flights": "gcs.energy_calibration",
    "check_feasible": "gcs.planning",
    "check_vehicles": "gcs.session",
    "compare_missions": "gcs.mission_client",
    "connect": "gcs.session",
    "fly": "gcs.fleet_flight",
    "fly_mission": "gcs.fleet_flight",
    "load_flight_plan": "gcs.flight",
    "locate_flight": "gcs.localization",
    "locate_merged": "gcs.refine",
    "open_flight": "gcs.fleet_flight",
    "open_links": "gcs.link",
    "parse_endpoints": "gcs.link",
    "parse_signing_key": "gcs.link",
    "plan_outputs": "gcs.planning",
    "plan_scenario": "gcs.planning",
    "radio_model": "gcs.localization",
    "read_journal": "gcs.journal",
    "read_plan_file": "gcs.plan_files",
    "read_targets": "gcs.planning",
    "read_tlog_samples": "gcs.tlog_samples",
    "reexport": "gcs.export",
    "refine_scenario": "gcs.refine",
    "render_record": "gcs.export",
    "return_home": "gcs.abort",
    "run_mission": "gcs.embedded_run",
    "run_transfers": "gcs.mission_client",
    "samples_from_journal": "gcs.localization",
    "samples_from_tlog": "gcs.localization",
    "select_targets": "gcs.refine",
    "upload_missions": "gcs.session",
    "upload_plan": "gcs.session",
    "verify_missions": "gcs.session",
    "write_fixes": "gcs.localization",
    "write_outputs": "gcs.export",
}

__all__ = [
    "AbortFailedError",
    "AbortResult",
    "ArduPilotSitl",
    "Clear",
    "Download",
    "Endpoint",
    "Fleet",
    "FlightFailedError",
    "FlightOptions",
    "FlightPlan",
    "FlightResult",
    "GcsError",
    "HeldReturn",
    "LinkError",
    "LinkOptions",
    "LinkTimeoutError",
    "LocateResult",
    "MemoryLink",
    "MemoryPeer",
    "MissionFailedError",
    "MissionMismatchError",
    "MissionRejectedError",
    "ProximityMonitor",
    "Received",
    "Sample",
    "SitlConfig",
    "TcpLink",
    "Timeouts",
    "UdpLink",
    "Upload",
    "UsageError",
    "VehicleAbort",
    "VehicleFlight",
    "VehicleMismatchError",
    "VirtualClock",
    "abort_fleet",
    "calibrate_flights",
    "check_feasible",
    "check_vehicles",
    "compare_missions",
    "connect",
    "fly",
    "fly_mission",
    "load_flight_plan",
    "locate_flight",
    "locate_merged",
    "open_flight",
    "open_links",
    "parse_endpoints",
    "parse_signing_key",
    "plan_outputs",
    "plan_scenario",
    "radio_model",
    "read_journal",
    "read_plan_file",
    "read_targets",
    "read_tlog_samples",
    "reexport",
    "refine_scenario",
    "render_record",
    "return_home",
    "run_mission",
    "run_transfers",
    "samples_from_journal",
    "samples_from_tlog",
    "select_targets",
    "upload_missions",
    "upload_plan",
    "verify_missions",
    "write_fixes",
    "write_outputs",
]


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'gcs' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))

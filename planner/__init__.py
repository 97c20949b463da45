"""Pure planning core: scenario in, plan out. No I/O, sockets, clocks or printing.

Units are in every name (``_m``, ``_deg``, ``_j``, ``_s``, ``_dbm``); ENU
arrays are metres east/north/up of the home station.

The names below load on first use (PEP 562), so ``import planner.types`` (what
the simulator needs) does not pull in scipy and networkx.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from planner.errors import DegenerateGeometryError as DegenerateGeometryError
    from planner.errors import InfeasiblePlanError as InfeasiblePlanError
    from planner.errors import InvalidScenarioError as InvalidScenarioError
    from planner.errors import PlannerError as PlannerError
    from planner.geo import LocalFrame as LocalFrame
    from planner.io import read_scenario as read_scenario
    from planner.io import write_scenario as write_scenario
    from planner.localize import locate as locate
    from planner.mission import build_missions as build_missions
    from planner.mission import waypoint_map as waypoint_map
    from planner.planfile import PlanRecord as PlanRecord
    from planner.planfile import dump_plan as dump_plan
    from planner.planfile import dump_record as dump_record
    from planner.planfile import load_plan as load_plan
    from planner.planfile import read_plan_record as read_plan_record
    from planner.separation import Safety as Safety
    from planner.separation import SafetyParams as SafetyParams
    from planner.separation import deconflict as deconflict
    from planner.solve import GroupSearch as GroupSearch
    from planner.solve import check_geometry as check_geometry
    from planner.solve import check_reachable as check_reachable
    from planner.solve import over_budget as over_budget
    from planner.solve import plan as plan
    from planner.solve import plan_from_tours as plan_from_tours
    from planner.solve import search_feasible_groups as search_feasible_groups
    from planner.solve import smallest_feasible_groups as smallest_feasible_groups
    from planner.stop import Deadline as Deadline
    from planner.stop import time_limit_stop as time_limit_stop
    from planner.types import EnergyModel as EnergyModel
    from planner.types import GeoPoint as GeoPoint
    from planner.types import MeasurementWaypoint as MeasurementWaypoint
    from planner.types import Mission as Mission
    from planner.types import MissionItem as MissionItem
    from planner.types import Plan as Plan
    from planner.types import PlanParams as PlanParams
    from planner.types import Scenario as Scenario
    from planner.types import Target as Target

_EXPORTS: dict[str, str] = {
    "plan_from_tours": "planner.solve",
    "Safety": "planner.separation",
    "SafetyParams": "planner.separation",
    "deconflict": "planner.separation",
    "locate": "planner.localize",
    "waypoint_map": "planner.mission",
    "build_missions": "planner.mission",
    "DegenerateGeometryError": "planner.errors",
    "EnergyModel": "planner.types",
    "GeoPoint": "planner.types",
    "InfeasiblePlanError": "planner.errors",
    "InvalidScenarioError": "planner.errors",
    "LocalFrame": "planner.geo",
    "Mission": "planner.types",
    "MissionItem": "planner.types",
    "Plan": "planner.types",
    "PlanParams": "planner.types",
    "PlannerError": "planner.errors",
    "Scenario": "planner.types",
    "Target": "planner.types",
    "check_geometry": "planner.solve",
    "check_reachable": "planner.solve",
    "dump_plan": "planner.planfile",
    "load_plan": "planner.planfile",
    "PlanRecord": "planner.planfile",
    "dump_record": "planner.planfile",
    "read_plan_record": "planner.planfile",
    "MeasurementWaypoint": "planner.types",
    "over_budget": "planner.solve",
    "plan": "planner.solve",
    "read_scenario": "planner.io",
    "smallest_feasible_groups": "planner.solve",
    "search_feasible_groups": "planner.solve",
    "GroupSearch": "planner.solve",
    "Deadline": "planner.stop",
    "time_limit_stop": "planner.stop",
    "write_scenario": "planner.io",
}

__all__ = [
    "Deadline",
    "DegenerateGeometryError",
    "EnergyModel",
    "GeoPoint",
    "GroupSearch",
    "InfeasiblePlanError",
    "InvalidScenarioError",
    "LocalFrame",
    "MeasurementWaypoint",
    "Mission",
    "MissionItem",
    "Plan",
    "PlanParams",
    "PlanRecord",
    "PlannerError",
    "Safety",
    "SafetyParams",
    "Scenario",
    "Target",
    "build_missions",
    "check_geometry",
    "check_reachable",
    "deconflict",
    "dump_plan",
    "dump_record",
    "load_plan",
    "locate",
    "over_budget",
    "plan",
    "plan_from_tours",
    "read_plan_record",
    "read_scenario",
    "search_feasible_groups",
    "smallest_feasible_groups",
    "time_limit_stop",
    "waypoint_map",
    "write_scenario",
]


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'planner' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))

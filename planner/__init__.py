"""Pure planning core: scenario in, plan out. No I/O, sockets, clocks or printing.

Units are in every name (``_m``, ``_deg``, ``_j``, ``_s``, ``_dbm``); ENU
arrays are metres east/north/up of the home station.
"""

from planner.errors import (
    DegenerateGeometryError as DegenerateGeometryError,
)
from planner.errors import (
    InfeasiblePlanError as InfeasiblePlanError,
)
from planner.errors import (
    InvalidScenarioError as InvalidScenarioError,
)
from planner.errors import (
    PlannerError as PlannerError,
)
from planner.geo import LocalFrame as LocalFrame
from planner.io import read_scenario as read_scenario
from planner.io import write_scenario as write_scenario
from planner.planfile import dump_plan as dump_plan
from planner.planfile import load_plan as load_plan
from planner.solve import check_reachable as check_reachable
from planner.solve import over_budget as over_budget
from planner.solve import plan as plan
from planner.solve import smallest_feasible_groups as smallest_feasible_groups
from planner.types import EnergyModel as EnergyModel
from planner.types import GeoPoint as GeoPoint
from planner.types import Mission as Mission
from planner.types import MissionItem as MissionItem
from planner.types import Plan as Plan
from planner.types import PlanParams as PlanParams
from planner.types import Scenario as Scenario
from planner.types import Target as Target

__all__ = [
    "DegenerateGeometryError",
    "EnergyModel",
    "GeoPoint",
    "InfeasiblePlanError",
    "InvalidScenarioError",
    "LocalFrame",
    "Mission",
    "MissionItem",
    "Plan",
    "PlanParams",
    "PlannerError",
    "Scenario",
    "Target",
    "check_reachable",
    "dump_plan",
    "load_plan",
    "over_budget",
    "plan",
    "read_scenario",
    "smallest_feasible_groups",
    "write_scenario",
]

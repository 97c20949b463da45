"""Shared fixtures: tiny named scenarios and paths (PyVRP style)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from hypothesis import HealthCheck, settings

from planner.io import read_scenario
from planner.types import Scenario

ROOT = Path(__file__).resolve().parent.parent
DATA = ROOT / "tests" / "data"
MISSIONS = ROOT / "missions"

settings.register_profile(
    "ci",
    derandomize=True,
    deadline=None,
    max_examples=60,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.register_profile("dev", deadline=None, max_examples=60)
settings.load_profile("ci" if os.environ.get("CI") else "dev")


@pytest.fixture(scope="session")
def small() -> Scenario:
    """missions/small.csv: 8 targets on two lines, for 6 UAVs."""
    path = MISSIONS / "small.csv"
    return read_scenario(path.read_bytes(), source=str(path))


@pytest.fixture(scope="session")
def area() -> Scenario:
    """missions/area.csv: 60 clustered targets around home, for 12 UAVs."""
    path = MISSIONS / "area.csv"
    return read_scenario(path.read_bytes(), source=str(path))


@pytest.fixture(scope="session")
def with_anchors() -> Scenario:
    """missions/with-anchors.csv: 20 paper-style targets with given anchors."""
    path = MISSIONS / "with-anchors.csv"
    return read_scenario(path.read_bytes(), source=str(path))

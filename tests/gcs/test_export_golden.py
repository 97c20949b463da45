"""Golden exports of missions/small.csv (6 UAVs, seed 0), byte for byte.

The golden files were reviewed by eye once. When a deliberate change alters
them (a new planner result, a format rule), regenerate and review the diff::

    .venv/bin/python tests/gcs/test_export_golden.py
"""

from __future__ import annotations

from pathlib import Path

import pytest

from gcs.export import render_outputs
from planner.io import read_scenario
from planner.solve import plan as solve
from planner.types import Firmware, PlanParams

ROOT = Path(__file__).resolve().parents[2]
GOLDEN = ROOT / "tests" / "data" / "golden"
# golden folder -> (firmware, which of the rendered files are kept)
SETS: dict[str, tuple[Firmware, tuple[str, ...]]] = {
    "small-ardupilot": (
        "ardupilot",
        (
            *(f"vehicle-{i}.{x}" for i in range(1, 7) for x in ("plan", "waypoints")),
            "routes.geojson",
        ),
    ),
    "small-px4": ("px4", ("vehicle-1.plan", "vehicle-1.waypoints")),
}


def render(firmware: Firmware) -> dict[str, bytes]:
    path = ROOT / "missions" / "small.csv"
    scenario = read_scenario(path.read_bytes(), source="missions/small.csv")
    # The paper's method: the format goldens must not move when fair is tuned.
    plan = solve(scenario, PlanParams(n_uavs=6, method="tdca"), seed=0)
    return render_outputs(
        plan, firmware=firmware, kinds=("plan", "waypoints", "geojson")
    )


@pytest.mark.parametrize("folder", sorted(SETS))
def test_exports_match_the_golden_files(folder: str) -> None:
    firmware, names = SETS[folder]
    files = render(firmware)
    assert sorted(p.name for p in (GOLDEN / folder).iterdir()) == sorted(names)
    for name in names:
        want = (GOLDEN / folder / name).read_bytes()
        assert files[name] == want, (
            f"{folder}/{name} differs from the golden file; if the change is "
            "deliberate, run `python tests/gcs/test_export_golden.py` and review"
        )


if __name__ == "__main__":
    for folder, (firmware, names) in SETS.items():
        files = render(firmware)
        (GOLDEN / folder).mkdir(parents=True, exist_ok=True)
        for name in names:
            (GOLDEN / folder / name).write_bytes(files[name])
            print(f"wrote {GOLDEN / folder / name}")

"""Reading ``OUT/plan.json`` from disk: the one place every command does it.

:func:`read_plan_file` reads the file and parses it with
:func:`planner.planfile.read_plan_record`; every error becomes a
:class:`~gcs.errors.UsageError` (exit 2) that names the file, and the JSON path
or what to do.
"""

from __future__ import annotations

from pathlib import Path

from gcs.errors import UsageError
from gcs.inputs import read_input_text
from planner.errors import InvalidScenarioError
from planner.planfile import PlanRecord, read_plan_record

__all__ = ["PLAN_FILE", "plan_path", "read_plan_file"]

PLAN_FILE = "plan.json"


def plan_path(out: Path) -> Path:
    """``OUT/plan.json`` for a folder (or one that does not exist yet); a file as is."""
    is_file = out.is_file() or (out.suffix == ".json" and not out.is_dir())
    return out if is_file else out / PLAN_FILE


def read_plan_file(out: Path) -> PlanRecord:
    """The :class:`PlanRecord` in ``out`` (a folder holding plan.json, or the file).

    Raises
    ------
    UsageError
        No such file (with the ``gcs plan`` command that writes it), not UTF-8,
        unreadable, or invalid (the message names the JSON path).
    """
    path = plan_path(out)
    text = read_input_text(
        path, missing_hint=f"; run 'gcs plan CSV --out {path.parent}' first"
    )
    try:
        return read_plan_record(text, source=str(path))
    except InvalidScenarioError as err:
        raise UsageError(str(err)) from None

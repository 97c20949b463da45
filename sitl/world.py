"""The ``--world`` file: ground truth for the RSSI payload.

The schema and its reader are :mod:`planner.worldfile`, the one the gcs
uses too (documented in ``docs/sitl.md``); this module reads the file and
turns the reader's errors into the simulator's :class:`WorldFileError`
(``FILE: field: what is wrong``).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from planner import worldfile
from planner.errors import InvalidScenarioError
from planner.jsontext import decode_json
from planner.types import World
from sitl.errors import WorldFileError

__all__ = ["load_world", "parse_world"]


def load_world(path: str | Path) -> World:
    """Read and validate a world file.

    Raises
    ------
    WorldFileError
        If the file cannot be read, is not JSON, or breaks the schema; the
        message names the file and the field.
    """
    source = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as err:
        raise WorldFileError(source, "(file)", f"cannot read: {err.strerror}") from err
    except UnicodeDecodeError as err:
        raise WorldFileError(source, "(file)", "not UTF-8 text") from err
    try:
        data = decode_json(text)
    except json.JSONDecodeError as err:
        raise WorldFileError(
            source, "(json)", f"not JSON at line {err.lineno} column {err.colno}"
        ) from err
    return parse_world(data, source=source)


def parse_world(data: Any, *, source: str = "<world>") -> World:
    """Validate decoded JSON ``data`` (:func:`planner.worldfile.parse_world`)."""
    try:
        return worldfile.parse_world(data, source=source)
    except InvalidScenarioError as err:
        raise WorldFileError(source, err.field or "(world)", err.message) from err

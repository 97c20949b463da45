"""Fuzzed input files through the readers the CLI uses (issue 16).

Malformed targets CSVs (``gcs plan``: :func:`gcs.planning.read_targets`, then
the checks made before planning) and mission files (``gcs import``:
:func:`gcs.commands.import_.read_mission_file`, the vehicle's mission and the
``--show`` table) either parse or raise the packages' own errors
(:class:`planner.errors.PlannerError`, :class:`gcs.errors.GcsError`) with a
message; never another exception (numpy warnings are errors in this suite),
never a hang (each test is a few seconds, under a timeout).
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from gcs.commands.import_ import format_items, read_mission_file
from gcs.errors import GcsError
from gcs.planning import read_targets
from planner.errors import PlannerError
from planner.solve import check_geometry, check_reachable
from planner.types import PlanParams
from tests.conftest import MISSIONS

FUZZ = settings(
    max_examples=150,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
)
pytestmark = pytest.mark.timeout(60)

# Characters hostile files carry: controls, bidi, separators, NUL, BOM, quotes.
HOSTILE_CHARS = st.sampled_from(
    ["\x00", "\t", "\r", "\n", "\x0b", "\x0c", "\x1c", "\x7f", "\x85", "\u2028",
     "\u202e", "\u2066", "\ufeff", "\ud7ff", "#", ",", '"', "{", "[", "\\", " "]
)  # fmt: skip
TEXT = st.text(st.one_of(HOSTILE_CHARS, st.characters(codec="utf-8")), max_size=12)
NUMBER_TEXT = st.one_of(
    st.sampled_from(
        ["nan", "NaN", "-nan", "inf", "-inf", "Infinity", "1e300", "-1e300",
         "1e309", "1e-320", "0", "-0", "", " ", "4e1", "0x10", "1_0", "٣"]
    ),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(-(2**70), 2**70).map(str),
    st.floats(-90, 90).map(lambda v: f"{v:.6f}"),
    TEXT,
)  # fmt: skip
LINE_END = st.sampled_from(["\n", "\r\n", "\r", "\x0b", "\x1c", "\u2028", "\x85"])


def _refused_with_a_message(run: Callable[[], object]) -> None:
    """``run`` returns, or raises our own error with a non-empty message."""
    try:
        run()
    except (PlannerError, GcsError) as err:
        kind, message = type(err).__name__, str(err)
    else:
        return
    assert message.strip(), f"{kind} without a message"


@pytest.fixture(scope="module")
def folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("fuzz")


# -- targets CSV ----------------------------------------------------------------


@st.composite
def csv_rows(draw: st.DrawFn) -> str:
    kind = draw(st.sampled_from(["home", "target", "anchor", "Target", "x", ""]))
    name = draw(st.one_of(st.sampled_from(["T1", "T2", "base", " T1 "]), TEXT))
    numbers = draw(st.lists(NUMBER_TEXT, min_size=0, max_size=5))
    row = ",".join([kind, name, *numbers])
    if draw(st.booleans()):
        row += " # " + draw(TEXT)
    return row


@st.composite
def plausible_rows(draw: st.DrawFn) -> list[str]:
    """A home, one to three targets and maybe their anchors (some far, some
    on a line or at one point), so the checks after the reader run too."""
    lat, lon = draw(st.floats(-89, 89)), draw(st.floats(-179, 179))
    rows = [f"home,base,{lat:.6f},{lon:.6f},{draw(st.integers(-5, 3000))}"]
    spread = draw(st.sampled_from([0.0, 1e-5, 0.002, 0.02]))  # one point .. 2 km
    for k in range(draw(st.integers(1, 3))):
        tlat = lat + draw(st.floats(-0.2, 0.2))
        tlon = lon + draw(st.floats(-0.2, 0.2))
        rows.append(f"target,T{k},{tlat:.6f},{tlon:.6f},{draw(st.integers(0, 300))}")
        if draw(st.booleans()):
            for _ in range(3):
                alat = tlat + draw(st.floats(-spread, spread))
                alon = tlon + draw(st.sampled_from([0.0, spread, -spread]))
                rows.append(f"anchor,T{k},{alat:.6f},{alon:.6f},0")
    return rows


@st.composite
def csv_files(draw: st.DrawFn) -> bytes:
    if draw(st.integers(0, 9)) == 0:
        return draw(st.binary(max_size=200))
    header = draw(
        st.sampled_from(
            ["kind,name,lat,lon,alt"] * 6 + ["KIND,Name,lat,lon,alt", "a,b"]
        )
    )
    rows = draw(plausible_rows()) if draw(st.integers(0, 3)) else []
    for _ in range(draw(st.integers(0, 2) if rows else st.integers(1, 8))):
        rows.insert(draw(st.integers(0, len(rows))), draw(csv_rows()))
    end = draw(st.sampled_from(["\n"] * 4 + ["\r\n", "\r"]) | LINE_END)
    text = draw(st.sampled_from(["", "\ufeff"])) + end.join([header, *rows])
    data = text.encode("utf-8", "surrogatepass")
    if draw(st.integers(0, 5)) == 0:  # truncated, or an invalid byte inside
        cut = draw(st.integers(0, len(data)))
        data = data[:cut] + draw(st.sampled_from([b"", b"\xff", b"\xc3", b"\x00"]))
    return data


@FUZZ
@given(data=csv_files())
def test_fuzzed_targets_csv_parses_or_is_refused_with_a_message(
    folder: Path, data: bytes
) -> None:
    path = folder / "targets.csv"
    path.write_bytes(data)
    params = PlanParams(n_uavs=3)

    def run() -> None:
        scenario = read_targets(path)
        check_geometry(scenario, params, source=str(path))
        check_reachable(scenario, params, source=str(path))

    _refused_with_a_message(run)


# -- .plan ----------------------------------------------------------------------

JSON_VALUES = st.recursive(
    st.one_of(
        st.none(),
        st.booleans(),
        st.integers(-(2**70), 2**70),
        st.floats(allow_nan=True, allow_infinity=True),
        st.sampled_from([1e300, -1e300, 65536, 4294967296, 2**53 + 1]),
        TEXT,
    ),
    lambda inner: (
        st.lists(inner, max_size=8) | st.dictionaries(TEXT, inner, max_size=4)
    ),
    max_leaves=12,
)
TEMPLATE = json.loads(
    (Path(__file__).resolve().parents[1] / "data" / "real"
     / "qgc_test_ArduPilotSITL-ArduCopter.plan").read_text()
)  # fmt: skip


def _paths(node: Any, at: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    """Every key path inside ``node`` (the template's shape)."""
    out = [at]
    if isinstance(node, dict):
        for k, v in node.items():
            out += _paths(v, (*at, k))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            out += _paths(v, (*at, i))
    return out


TEMPLATE_PATHS = _paths(TEMPLATE)[1:]


@st.composite
def plan_texts(draw: st.DrawFn) -> str:
    doc = json.loads(json.dumps(TEMPLATE))
    for _ in range(draw(st.integers(1, 4))):
        path = draw(st.sampled_from(TEMPLATE_PATHS))
        parent: Any = doc
        try:
            for key in path[:-1]:
                parent = parent[key]
            if draw(st.integers(0, 4)) == 0 and isinstance(parent, dict):
                parent.pop(path[-1], None)
            else:
                parent[path[-1]] = draw(JSON_VALUES)
        except (KeyError, IndexError, TypeError):
            continue  # an earlier mutation replaced this branch
    text = json.dumps(doc, indent=draw(st.sampled_from([None, 1, 4])))
    how = draw(st.integers(0, 5))
    if how == 0:  # truncated
        text = text[: draw(st.integers(0, len(text)))]
    elif how == 1:  # a hostile character somewhere
        at = draw(st.integers(0, len(text)))
        text = text[:at] + draw(HOSTILE_CHARS) + text[at:]
    elif how == 2:  # deeply nested
        depth = draw(st.integers(1, 5000))
        text = '{"fileType": "Plan", "x": ' + "[" * depth + "]" * depth + "}"
    return text


@st.composite
def wpl_texts(draw: st.DrawFn) -> str:
    header = draw(
        st.sampled_from(
            ["QGC WPL 110", "QGC WPL 120", "QGC WPL 130", "QGC  WPL\t110", "", "QGC"]
        )
    )
    rows = []
    for seq in range(draw(st.integers(0, 6))):
        fields = [str(seq), "0", "3", "16", "0", "0", "0", "0", "47.39", "8.54",
                  "20", "1"]  # fmt: skip
        for _ in range(draw(st.integers(0, 3))):
            fields[draw(st.integers(0, 11))] = draw(NUMBER_TEXT)
        if draw(st.integers(0, 6)) == 0:
            del fields[draw(st.integers(0, 11)) :]
        rows.append(draw(st.sampled_from(["\t", " ", "  \t"])).join(fields))
    return draw(LINE_END).join([header, *rows])


def _import(path: Path) -> None:
    """What ``gcs import FILE --show`` does with the file."""
    parsed = read_mission_file(path)
    for firmware in ("ardupilot", "px4", None):
        mission = parsed.to_mission(sysid=1, firmware=firmware)
        assert format_items(mission)


@FUZZ
@given(text=plan_texts())
def test_fuzzed_plan_files_parse_or_are_refused_with_a_message(
    folder: Path, text: str
) -> None:
    path = folder / "vehicle-1.plan"
    path.write_bytes(text.encode("utf-8", "surrogatepass"))
    _refused_with_a_message(lambda: _import(path))


@FUZZ
@given(text=wpl_texts())
def test_fuzzed_waypoints_files_parse_or_are_refused_with_a_message(
    folder: Path, text: str
) -> None:
    path = folder / "vehicle-1.waypoints"
    path.write_bytes(text.encode("utf-8", "surrogatepass"))
    _refused_with_a_message(lambda: _import(path))


@FUZZ
@given(data=st.binary(max_size=300))
def test_random_bytes_as_a_mission_file(folder: Path, data: bytes) -> None:
    path = folder / "random.waypoints"
    path.write_bytes(data)
    _refused_with_a_message(lambda: _import(path))


def test_the_generators_reach_the_parsers_success_paths(folder: Path) -> None:
    """The strategies start from files that parse (else the fuzz tests little)."""
    path = folder / "template.plan"
    path.write_text(json.dumps(TEMPLATE))
    _import(path)
    scenario = read_targets(MISSIONS / "with-anchors.csv")
    check_geometry(scenario, PlanParams(n_uavs=3))
    assert math.isfinite(scenario.home.lat_deg)

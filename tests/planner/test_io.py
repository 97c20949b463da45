"""Reading and writing the targets CSV."""

from __future__ import annotations

import pytest

from planner.errors import InvalidScenarioError
from planner.io import read_scenario, write_scenario
from planner.scenario_gen import paper_scenario
from planner.types import GeoPoint


def test_comments_bom_crlf_inline_comments_and_default_alt() -> None:
    text = (
        "\ufeff# a comment\r\n"
        "kind,name,lat,lon,alt\r\n"
        "\r\n"
        "home,base,47.397742,8.545594,488.0\r\n"
        "target,T01,47.4012,8.5521,  # alt left empty\r\n"
        "target, T02 ,47.4020,8.5530,5\r\n"
        "anchor,T02,47.4021,8.5529,\r\n"
        "anchor,T02,47.4019,8.5531,0\r\n"
        "anchor,T02,47.4020,8.5528,0   # optional anchor rows\r\n"
        "target,T03,47.4030,8.5540"
    )
    sc = read_scenario(text.encode("utf-8"), source="x.csv")
    assert sc.home == GeoPoint(lat_deg=47.397742, lon_deg=8.545594, alt_m=488.0)
    assert [t.name for t in sc.targets] == ["T01", "T02", "T03"]
    assert [t.beacon for t in sc.targets] == [1, 2, 3]
    assert sc.targets[0].position.alt_m == 0.0
    assert sc.targets[1].position.alt_m == 5.0
    assert len(sc.targets[1].anchors) == 3
    assert sc.targets[1].anchor_lines == (7, 8, 9)
    assert sc.targets[0].anchors == ()
    assert sc.targets[1].line == 6


def test_home_override_replaces_and_makes_home_optional() -> None:
    data = b"kind,name,lat,lon,alt\ntarget,T01,47.4,8.5,0\n"
    override = GeoPoint(lat_deg=47.39, lon_deg=8.49, alt_m=400.0)
    assert read_scenario(data, home=override).home == override
    with pytest.raises(InvalidScenarioError, match="no home row"):
        read_scenario(data)


def test_error_carries_location() -> None:
    with pytest.raises(InvalidScenarioError) as info:
        read_scenario(
            b"kind,name,lat,lon,alt\nhome,h,47,8,0\ntarget,T,x,8,0\n", source="f.csv"
        )
    err = info.value
    assert (err.source, err.line, err.col) == ("f.csv", 3, 10)
    assert str(err).startswith("f.csv:3:10: latitude 'x' is not a number; ")


def test_write_then_read_is_the_same_scenario() -> None:
    sc = paper_scenario(15, seed=4)
    back = read_scenario(write_scenario(sc, comment="two\nlines").encode("utf-8"))
    assert back == sc


@pytest.mark.parametrize(
    ("alt", "col"), [("1e300", 27), ("-1e300", 27), ("10000.5", 27), ("-1001", 27)]
)
def test_implausible_altitude_names_the_alt_column(alt: str, col: int) -> None:
    """Finite but absurd altitudes stop at the reader, before any arithmetic."""
    data = (
        "kind,name,lat,lon,alt\nhome,base,47.397742,8.545594,488.0\n"
        f"target,T01,47.4012,8.5521,{alt}\n"
    ).encode()
    with pytest.raises(InvalidScenarioError) as info:
        read_scenario(data, source="f.csv")
    assert (info.value.line, info.value.col) == (3, col)
    assert f"altitude {alt} is outside -1000..10000 m" in str(info.value)


def test_altitude_bounds_are_inclusive() -> None:
    data = (
        b"kind,name,lat,lon,alt\nhome,base,47.397742,8.545594,-1000\n"
        b"target,T01,47.4012,8.5521,10000\n"
    )
    sc = read_scenario(data)
    assert (sc.home.alt_m, sc.targets[0].position.alt_m) == (-1000.0, 10000.0)


# -- names: one rule for every reader (planner.types.name_problem) -------------

_ROWS = "kind,name,lat,lon,alt\nhome,base,47.397742,8.545594,488.0\n"


@pytest.mark.parametrize(
    ("field", "col", "code"),
    [
        ("T\x001", 9, "U+0000"),  # NUL
        ("T\u202e01", 9, "U+202E"),  # right-to-left override
        ("\u2066T1", 8, "U+2066"),  # left-to-right isolate
        ("T1\x1c", 10, "U+001C"),  # str.strip() and splitlines() would eat it
        ("T\x851", 9, "U+0085"),  # NEL, a C1 control and a splitlines() break
        ("T\u20281", 9, "U+2028"),  # line separator
        ("T\x0c1", 9, "U+000C"),  # form feed
        ("T\t1", 9, "U+0009"),  # a tab inside the name (around it is padding)
        ("T\x7f", 9, "U+007F"),  # DEL
        (" \tT\x00", 11, "U+0000"),  # padded: the column is the character's
    ],
)
def test_a_name_with_a_control_or_bidi_character_names_its_column(
    field: str, col: int, code: str
) -> None:
    data = f"{_ROWS}target,{field},47.4012,8.5521,0\n".encode()
    with pytest.raises(InvalidScenarioError) as info:
        read_scenario(data, source="f.csv")
    assert (info.value.line, info.value.col) == (3, col)
    assert f"holds {code}, " in str(info.value)
    assert str(info.value).endswith(": retype the name")


@pytest.mark.parametrize("kind", ["home", "anchor"])
def test_the_name_rule_holds_on_every_row(kind: str) -> None:
    row = f"{kind},T\u202e1,47.4012,8.5521,0"
    data = f"kind,name,lat,lon,alt\n{row}\n".encode()
    with pytest.raises(InvalidScenarioError, match="U\\+202E") as info:
        read_scenario(data, source="f.csv")
    assert (info.value.line, info.value.col) == (2, len(kind) + 3)


def test_printable_unicode_names_and_cr_line_ends_are_fine() -> None:
    text = _ROWS + "target,Zürich-Nord,47.4012,8.5521,0\ntarget,目标 2,47.402,8.553,0\n"
    sc = read_scenario(text.replace("\n", "\r").encode(), source="f.csv")
    assert [t.name for t in sc.targets] == ["Zürich-Nord", "目标 2"]
    assert [t.line for t in sc.targets] == [3, 4]


def test_value_types_refuse_such_names_wherever_they_come_from() -> None:
    """plan.json and world.json build Targets and Beacons: the same rule."""
    from planner.types import Beacon, Target

    home = GeoPoint(lat_deg=47.4, lon_deg=8.5)
    with pytest.raises(InvalidScenarioError, match="U\\+202E, a bidirectional"):
        Target(name="T\u202e1", beacon=1, position=home)
    with pytest.raises(InvalidScenarioError, match="U\\+0000, a control character"):
        Beacon(number=1, name="B\x00", position=home)

"""``gcs fly``'s separation flag and its Ctrl-C hint; ``gcs rtl``'s flags."""

from __future__ import annotations

from pathlib import Path

import pytest

from gcs.cli import build_parser, main
from gcs.commands.fly import flight_options, rtl_hint
from gcs.commands.rtl import parse_sysids
from gcs.errors import UsageError


def test_min_separation_flag_is_checked_and_defaults_to_the_plan() -> None:
    parser = build_parser(["fly"])
    args = parser.parse_args(["fly", "out", "--min-separation-m", "25"])
    assert flight_options(args).min_separation_m == 25.0
    assert flight_options(parser.parse_args(["fly", "out"])).min_separation_m is None
    bad = parser.parse_args(["fly", "out", "--min-separation-m", "0"])
    with pytest.raises(UsageError, match=r"--min-separation-m must be a number > 0"):
        flight_options(bad)


def test_the_ctrl_c_hint_names_the_link_but_never_the_key() -> None:
    parser = build_parser(["fly"])
    args = parser.parse_args(
        [
            "fly",
            "my out",
            "--vehicles",
            "udp:127.0.0.1:14560-14565",
            "--signing-key",
            "ab" * 32,
        ]
    )
    hint = rtl_hint(args)
    assert (
        "gcs rtl 'my out' --vehicles udp:127.0.0.1:14560-14565 --signing-key HEX"
        in hint
    )
    assert "gcs fly 'my out' --resume --vehicles" in hint
    assert "ab" * 32 not in hint


def test_sysids_are_the_plans() -> None:
    assert parse_sysids(None, (1, 2, 3)) == (1, 2, 3)
    assert parse_sysids("3, 1,3", (1, 2, 3)) == (3, 1)
    with pytest.raises(UsageError, match="'x' is not a sysid"):
        parse_sysids("1,x", (1, 2, 3))


def test_rtl_and_fly_help_document_the_abort(
    capsys: pytest.CaptureFixture[str],
) -> None:
    for command in ("rtl", "fly"):
        with pytest.raises(SystemExit):
            main([command, "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "--land" in text
    assert "--sysids" in text
    assert "--rtl-on-interrupt" in text
    assert "Ctrl-C leaves the vehicles flying their missions" in text


def test_rtl_without_a_plan_is_bad_input(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["rtl", str(tmp_path)]) == 2
    assert "plan.json" in capsys.readouterr().err


def test_start_late_without_resume_is_bad_input(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["fly", str(tmp_path), "--start-late"]) == 2
    assert "--start-late needs --resume" in capsys.readouterr().err

"""Flag parsing (in-process) and the ``gcs sitl`` command line."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import pytest

from sitl.cli import build_parser, config_from_args
from sitl.errors import SitlUsageError, WorldFileError


def parse(*argv: str) -> argparse.Namespace:
    return build_parser().parse_args(list(argv))


def test_defaults() -> None:
    cfg = config_from_args(parse())
    assert cfg.base_port == 14560
    assert cfg.host == "127.0.0.1"
    assert cfg.speedup == 20.0
    assert cfg.gcs is None
    assert [v.sysid for v in cfg.vehicles] == [1]
    assert not cfg.faults.inbound.active


def test_everything() -> None:
    key = "00" * 32
    cfg = config_from_args(
        parse(
            "--vehicles",
            "12",
            "--gcs",
            "udp:127.0.0.1:14550",
            "--autopilot",
            "px4",
            "--loss",
            "in:20,out:10",
            "--duplicate",
            "5",
            "--latency-ms",
            "30",
            "--kill-vehicle",
            "3@10",
            "--reboot-vehicle",
            "2@5.5",
            "--signing-key",
            key,
            "--home",
            "47.1,8.2,400",
            "--speed",
            "12",
        )
    )
    assert len(cfg.vehicles) == 12
    assert cfg.vehicles[11].sysid == 12
    assert cfg.vehicles[0].autopilot == "px4"
    assert cfg.gcs == ("127.0.0.1", 14550)
    assert cfg.faults.inbound.loss_pct == 20
    assert cfg.faults.outbound.loss_pct == 10
    assert cfg.faults.outbound.duplicate_pct == 5
    assert cfg.kill_at_s == ((3, 10.0),)
    assert cfg.reboot_at_s == ((2, 5.5),)
    assert cfg.signing_key == bytes(32)
    assert cfg.vehicles[0].home.alt_m == 400.0
    assert cfg.vehicles[0].flight.cruise_speed_m_s == 12


@pytest.mark.parametrize(
    "argv",
    [
        ("--gcs", "tcp:1.2.3.4:5"),
        ("--loss", "lots"),
        ("--loss", "150"),
        ("--signing-key", "abcd"),
        ("--kill-vehicle", "9@1"),
        ("--reboot-vehicle", "1-2"),
        ("--home", "north"),
        ("--vehicles", "0"),
        ("--speed", "-1"),
        ("--speedup", "0"),
        ("--base-port", "65535", "--vehicles", "2"),
    ],
)
def test_bad_flags(argv: tuple[str, ...]) -> None:
    with pytest.raises(SitlUsageError):
        config_from_args(parse(*argv))


@pytest.mark.parametrize(
    ("argv", "says"),
    [
        (("--speed", "0"), "--speed must be a finite number > 0"),
        (
            ("--rtl-loiter-s", "-1"),
            "--rtl-loiter-s must be a number >= 0 (inf: without end)",
        ),
        (("--disarm-delay", "-1"), "--disarm-delay must be a finite number >= 0"),
        (("--battery-j", "0"), "--battery-j must be > 0"),
        (("--hover-j-per-s", "-3"), "--hover-j-per-s must be a finite number >= 0"),
    ],
)
def test_a_refused_flight_or_battery_value_names_its_flag(
    argv: tuple[str, ...], says: str
) -> None:
    with pytest.raises(SitlUsageError) as refused:
        config_from_args(parse(*argv))
    assert str(refused.value) == says


def test_disarm_delay_is_off_by_default_and_set_by_its_flag() -> None:
    assert config_from_args(parse()).vehicles[0].flight.disarm_delay_s == 0
    cfg = config_from_args(parse("--disarm-delay", "10"))
    assert cfg.vehicles[0].flight.disarm_delay_s == 10


def test_bad_world(tmp_path: Path) -> None:
    with pytest.raises(WorldFileError):
        config_from_args(parse("--world", str(tmp_path / "nope.json")))


def test_gcs_sitl_forwards_flags_without_importing_sitl() -> None:
    from gcs.commands import sitl as cmd

    p = argparse.ArgumentParser()
    cmd.register(p.add_subparsers(dest="command"))
    args = p.parse_args(
        [
            "sitl",
            "--vehicles",
            "12",
            "--world",
            "w.json",
            "--kill-vehicle",
            "2@3",
            "--kill-vehicle",
            "4@5",
            "--loss",
            "in:1,out:2",
            "--boot-s",
            "0",
        ]
    )
    argv = cmd.sitl_argv(args)
    assert argv[:3] == [sys.executable, "-m", "sitl"]
    assert argv[3:] == [
        "--vehicles",
        "12",
        "--world",
        "w.json",
        "--boot-s",
        "0.0",
        "--loss",
        "in:1,out:2",
        "--kill-vehicle",
        "2@3",
        "--kill-vehicle",
        "4@5",
    ]
    assert args.func is cmd.run
    # every gcs flag exists in the simulator's own parser
    sim_flags = {a for action in build_parser()._actions for a in action.option_strings}
    gcs_flags = {
        a
        for action in p._subparsers._group_actions[0].choices["sitl"]._actions  # type: ignore[union-attr]
        for a in action.option_strings
    }
    assert gcs_flags <= sim_flags
    # ... and every simulator flag can be given to gcs sitl
    assert sim_flags - gcs_flags == set()


def test_world_launch_points_are_each_vehicles_home(tmp_path: Path) -> None:
    """world.json's launch points (issue 13): each vehicle boots at its own,
    so its HOME_POSITION differs; a vehicle not listed boots at the home;
    --home puts every vehicle on one point."""
    from planner.types import GeoPoint, Scenario, Target
    from planner.world import world_from_scenario
    from planner.worldfile import dump_world

    home = GeoPoint(lat_deg=47.397742, lon_deg=8.545594, alt_m=488.0)
    sc = Scenario(home=home, targets=(Target(name="T", beacon=1, position=home),))
    launch = {
        1: GeoPoint(lat_deg=47.39775, lon_deg=8.54555, alt_m=0.0),
        2: GeoPoint(lat_deg=47.39780, lon_deg=8.54565, alt_m=1.5),
    }
    path = tmp_path / "world.json"
    path.write_text(dump_world(world_from_scenario(sc, launch_points=launch)))
    cfg = config_from_args(parse("--vehicles", "3", "--world", str(path)))
    homes = [v.home for v in cfg.vehicles]
    assert homes[0] == GeoPoint(lat_deg=47.39775, lon_deg=8.54555, alt_m=488.0)
    assert homes[1] == GeoPoint(lat_deg=47.39780, lon_deg=8.54565, alt_m=489.5)
    assert homes[2] == home
    one = config_from_args(
        parse("--vehicles", "3", "--world", str(path), "--home", "47.3,8.5,400")
    )
    assert len({v.home for v in one.vehicles}) == 1

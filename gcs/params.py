"""Mission parameters from settings and ``--config mission.toml`` (same names).

:data:`SETTINGS` names every mission parameter (the flag names without the
dashes: ``uavs``, ``e-mo``, ...; the command-line flags are built from it in
:mod:`gcs.commands.options`). Precedence (:func:`resolve_params`): a setting
given (on the command line), then the config file, then the paper's Table 2
defaults (:class:`planner.types.PlanParams`). TOML keys are those names
(``uavs = 12``, ``e-eta = 300000`` or ``e_eta = 300000``); an unknown key is
an error naming the file and line.
"""

from __future__ import annotations

import json
import math
import time
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from planner.errors import InvalidScenarioError
from planner.stop import TimeLimit
from planner.stop import time_limit_stop as planner_time_limit_stop
from planner.types import (
    ANCHOR_MODES,
    CYCLE_ROUNDS,
    CYCLES_PER_S,
    METHODS,
    EnergyModel,
    GeoPoint,
    PlanParams,
    default_rounds,
)

__all__ = [
    "SETTINGS",
    "config_text",
    "parse_home",
    "read_config",
    "resolve_params",
    "time_limit_stop",
]

_DEFAULT = PlanParams()

SETTINGS: Mapping[str, tuple[type, str]] = {
    "uavs": (int, f"number of UAVs, a multiple of 3 (default {_DEFAULT.n_uavs})"),
    "seed": (int, "random seed for anchor placement and random allocation (default 0)"),
    "method": (str, f"planner: {' | '.join(METHODS)} (default {_DEFAULT.method})"),
    "altitude": (
        float,
        f"flight altitude above home, m (default {_DEFAULT.altitude_m:g})",
    ),
    "e-mo": (
        float,
        f"e_mo, energy per horizontal metre, J/m (default {_DEFAULT.energy.move_j_per_m})",
    ),
    "e-p": (
        float,
        f"e_p, energy per measurement, J (default {_DEFAULT.energy.measure_j})",
    ),
    "e-eta": (
        float,
        f"e_eta, battery energy per UAV, J (default {_DEFAULT.energy.budget_j:g})",
    ),
    "vertical-j-per-m": (
        float,
        "energy per metre climbed or descended, J/m, charged once per sortie as "
        "2 x altitude (takeoff and the descent home; default "
        f"{_DEFAULT.energy.vertical_j_per_m:g}, the paper's model; "
        "'gcs calibrate' fits it)",
    ),
    "anchor-radius": (
        float,
        f"radius of planner-placed measurement positions around a target, m "
        f"(default {_DEFAULT.anchor_radius_m:g})",
    ),
    "anchors": (
        str,
        f"placement for targets without anchor rows: {' | '.join(ANCHOR_MODES)} "
        f"(default {_DEFAULT.anchor_mode}: triangle on the circle; random = paper's "
        "uniform in the disk)",
    ),
    "speed": (
        float,
        f"cruise speed for flight-time estimates, m/s (default {_DEFAULT.speed_m_s:g})",
    ),
    "climb-speed": (
        float,
        f"vertical speed up for flight-time estimates and the separation "
        f"timeline, m/s (default {_DEFAULT.climb_m_s:g}, the embedded simulator's; "
        "ArduCopter climbs at WPNAV_SPEED_UP, 2.5 m/s by default)",
    ),
    "descent-speed": (
        float,
        f"vertical speed down (the landing), m/s (default {_DEFAULT.descent_m_s:g}, "
        "the embedded simulator's; ArduCopter: WPNAV_SPEED_DN, 1.5 m/s by default)",
    ),
    "land-speed": (
        float,
        f"landing speed below --land-alt-low, m/s (default {_DEFAULT.land_speed_m_s:g}, "
        "ArduCopter's LAND_SPEED and the embedded simulator's)",
    ),
    "land-alt-low": (
        float,
        f"height where a landing slows to --land-speed, m (default "
        f"{_DEFAULT.land_alt_low_m:g}, ArduCopter's LAND_ALT_LOW)",
    ),
    "rtl-loiter-s": (
        float,
        f"hover over the launch point before landing, s (default "
        f"{_DEFAULT.rtl_loiter_s:g}, ArduCopter's RTL_LOIT_TIME)",
    ),
    "hover-s": (float, f"hover time per measurement, s (default {_DEFAULT.hover_s:g})"),
    "time-limit": (
        float,
        f"the plan's wall-time cap in seconds (default {_DEFAULT.time_limit_s:g}): fair's "
        "start, search, allocation and lower bounds fit in it, except what no step can cut "
        "(the MST and the routes: about 1 s of CPU at 10 000 targets); tdca, tdca-rand, aga "
        "and aco plans are not cut (only their lower bounds are); the search for a group "
        "count that fits gets it again, and the takeoff stagger gets it as CPU time (at "
        "least 60 s); a plan cut short by it may differ between machines",
    ),
    "iterations": (
        int,
        "fair: ruin-and-recreate rounds, the reproducible budget, in annealing cycles "
        f"of {CYCLE_ROUNDS} (default {CYCLES_PER_S} cycles per second of --time-limit, "
        f"at least 2: {default_rounds(_DEFAULT.time_limit_s)} at the default "
        f"{_DEFAULT.time_limit_s:g} s, so a longer limit searches longer)",
    ),
}
"""Mission parameter name (a flag without its dashes, a mission.toml key) ->
(type, help); ``home`` (``LAT,LON[,ALT]``) is one more, a string."""


def parse_home(text: str) -> GeoPoint:
    """``LAT,LON[,ALT]`` -> GeoPoint (ALT metres AMSL)."""
    parts = [p.strip() for p in text.split(",")]
    try:
        if len(parts) not in (2, 3):
            raise ValueError
        values = [float(p) for p in parts]
        return GeoPoint(
            lat_deg=values[0],
            lon_deg=values[1],
            alt_m=values[2] if len(values) == 3 else 0.0,
        )
    except (ValueError, InvalidScenarioError) as err:
        detail = f" ({err})" if isinstance(err, InvalidScenarioError) else ""
        raise InvalidScenarioError(
            f"--home {text!r} is not LAT,LON[,ALT] in decimal degrees and metres{detail}"
        ) from None


def _load_config(path: Path) -> dict[str, Any]:
    source = str(path)
    try:
        raw = path.read_bytes()
    except OSError as err:
        raise InvalidScenarioError(
            f"cannot read the config ({err.strerror})", source=source
        ) from None
    try:
        doc = tomllib.loads(raw.decode("utf-8"))
    except UnicodeDecodeError:
        raise InvalidScenarioError(
            "not UTF-8 text; save it as UTF-8", source=source
        ) from None
    except tomllib.TOMLDecodeError as err:
        # tomllib puts "(at line L, column C)" in its message.
        raise InvalidScenarioError(f"not valid TOML: {err}", source=source) from None
    except RecursionError:  # arrays nested deeper than the parser's stack
        raise InvalidScenarioError(
            "not valid TOML: nested too deeply", source=source
        ) from None
    text = raw.decode("utf-8").splitlines()
    out: dict[str, Any] = {}
    for key, value in doc.items():
        name = key.replace("_", "-")
        line = next(
            (i for i, t in enumerate(text, 1) if t.strip().startswith(key)), None
        )
        if name not in SETTINGS and name != "home":
            known = ", ".join(sorted([*SETTINGS, "home"]))
            raise InvalidScenarioError(
                f"unknown setting {key!r}; known: {known}", source=source, line=line
            )
        kind = SETTINGS[name][0] if name in SETTINGS else str
        ok = isinstance(value, kind) and not isinstance(value, bool)
        if kind is float and isinstance(value, int) and not isinstance(value, bool):
            value, ok = float(value), True
        if not ok:
            raise InvalidScenarioError(
                f"{key} = {value!r} should be {'a number' if kind is not str else 'a string'}",
                source=source,
                line=line,
            )
        out[name] = value
    return out


def read_config(path: Path) -> dict[str, Any]:
    """The settings of a ``mission.toml``, by flag name (``e-mo``, ``home``...).

    Raises
    ------
    InvalidScenarioError
        Unreadable, not UTF-8 TOML, an unknown key or a value of the wrong
        type (the message names the file and line).
    """
    return _load_config(path)


def config_text(settings: Mapping[str, float | int | str], *, header: str = "") -> str:
    """``mission.toml`` text that ``--config`` reads back to ``settings``.

    Keys are flag names (``e-mo``, ``vertical-j-per-m``), checked against the
    flags, in the given order; ``header`` lines become ``#`` comments. Floats
    are written with ``repr`` (shortest round trip), so they read back exact.
    """
    lines = [f"# {h}".rstrip() for h in header.splitlines()]
    for key, value in settings.items():
        if key not in SETTINGS and key != "home":
            raise ValueError(f"{key!r} is not a mission parameter")
        kind = SETTINGS[key][0] if key in SETTINGS else str
        if kind is float and isinstance(value, (int, float)):
            number = float(value)
            if not math.isfinite(number):
                raise ValueError(f"{key} = {number!r} is not finite")
            text = repr(number)
        elif kind is int and isinstance(value, int) and not isinstance(value, bool):
            text = str(value)
        elif kind is str and isinstance(value, str):
            text = json.dumps(value)  # a JSON string is a TOML basic string
        else:
            raise ValueError(f"{key} = {value!r} is not a {kind.__name__}")
        lines.append(f"{key} = {text}")
    return "\n".join(lines) + "\n"


def resolve_params(
    settings: Mapping[str, float | int | str | None],
    *,
    config: Path | None = None,
) -> tuple[PlanParams, int, GeoPoint | None]:
    """Merge ``settings``, the ``config`` file and the defaults into
    ``(params, seed, home override)``.

    ``settings`` are by :data:`SETTINGS` name (``e-mo``, ``home``...); a
    missing or None one comes from ``config`` (:func:`read_config`), then
    from :class:`planner.types.PlanParams`' defaults (seed 0, no home).

    Raises
    ------
    InvalidScenarioError
        A bad config file, ``home`` or seed, or parameters that
        :class:`planner.types.PlanParams` refuses.
    """
    from_file = _load_config(config) if config is not None else {}

    def pick(name: str, default: Any) -> Any:
        value = settings.get(name)
        if value is not None:
            return value
        return from_file.get(name, default)

    home_text = pick("home", None)
    home = parse_home(home_text) if home_text is not None else None
    seed = int(pick("seed", 0))
    if seed < 0:
        raise InvalidScenarioError(f"--seed {seed} must be >= 0")
    method = pick("method", _DEFAULT.method)
    anchors = pick("anchors", _DEFAULT.anchor_mode)
    iterations = pick("iterations", None)
    params = PlanParams(
        n_uavs=int(pick("uavs", _DEFAULT.n_uavs)),
        altitude_m=float(pick("altitude", _DEFAULT.altitude_m)),
        energy=EnergyModel(
            move_j_per_m=float(pick("e-mo", _DEFAULT.energy.move_j_per_m)),
            measure_j=float(pick("e-p", _DEFAULT.energy.measure_j)),
            budget_j=float(pick("e-eta", _DEFAULT.energy.budget_j)),
            vertical_j_per_m=float(
                pick("vertical-j-per-m", _DEFAULT.energy.vertical_j_per_m)
            ),
        ),
        anchor_radius_m=float(pick("anchor-radius", _DEFAULT.anchor_radius_m)),
        anchor_mode=anchors,
        method=method,
        speed_m_s=float(pick("speed", _DEFAULT.speed_m_s)),
        climb_m_s=float(pick("climb-speed", _DEFAULT.climb_m_s)),
        descent_m_s=float(pick("descent-speed", _DEFAULT.descent_m_s)),
        land_speed_m_s=float(pick("land-speed", _DEFAULT.land_speed_m_s)),
        land_alt_low_m=float(pick("land-alt-low", _DEFAULT.land_alt_low_m)),
        rtl_loiter_s=float(pick("rtl-loiter-s", _DEFAULT.rtl_loiter_s)),
        hover_s=float(pick("hover-s", _DEFAULT.hover_s)),
        iterations=None if iterations is None else int(iterations),
        time_limit_s=float(pick("time-limit", _DEFAULT.time_limit_s)),
    )
    return params, seed, home


def time_limit_stop(params: PlanParams) -> TimeLimit:
    """:func:`planner.stop.time_limit_stop` on the wall clock (``time.monotonic``).

    The clock lives here, at the edge; the planner only calls it. The limit
    runs from this call, so build it right before ``plan()``.
    """
    return planner_time_limit_stop(params, time.monotonic)

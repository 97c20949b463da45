"""The vehicle parameters a plan's timeline rests on, per autopilot.

The missions set no speed and no landing, so a vehicle flies the plan's
timeline (its takeoff stagger, measurement times and separation) only if its
own parameters say what the plan assumes: its speeds, its climbs, its
landing and its RTL. :func:`timeline_params` lists them for one vehicle,
``gcs fly`` checks them in preflight (:class:`gcs.flight.VehicleFlight`)
and report.md lists them for the fleet (:func:`fleet_timeline_params`).
Pure: no MAVLink.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Literal

from planner.timing import Timing

__all__ = ["ExpectedParam", "fleet_timeline_params", "timeline_params"]


@dataclass(frozen=True, slots=True, kw_only=True)
class ExpectedParam:
    """A vehicle parameter the plan's timeline rests on: ``name`` should read
    ``value`` (in the vehicle's units; ``bound`` "at_least" or "at_most": no
    less, or no more); ``to_plan`` turns it into the plan's units (``unit``),
    ``flag`` (when one does) re-plans with another value. With ``zero_ok`` (a
    parameter's name) 0 is accepted too: the vehicle then flies by that one,
    which is checked on its own. ``hint``: another way to set it right."""

    name: str
    value: float
    to_plan: float
    unit: str
    flag: str = ""
    bound: Literal["equal", "at_least", "at_most"] = "equal"
    zero_ok: str = ""
    hint: str = ""

    def problem(self, got: float) -> str | None:
        """Why ``got`` breaks the plan (None: it holds, equal within 2 %)."""
        if self.zero_ok and got == 0:
            return None
        if self.bound == "equal":
            if math.isclose(got, self.value, rel_tol=0.02, abs_tol=1e-6):
                return None
        elif self.bound == "at_least":
            if got >= self.value - 1e-6:
                return None
        elif got <= self.value + 1e-6:
            return None
        have, want = got * self.to_plan, self.value * self.to_plan
        needs = {
            "equal": "assumes",
            "at_least": "needs at least",
            "at_most": "needs at most",
        }[self.bound]
        more = {"equal": "", "at_least": " or more", "at_most": " or less"}[self.bound]
        fixes = [f"set {self.name} {self.value:g}{more}"]
        if self.flag:
            fixes.insert(0, f"re-plan with {self.flag} {have:g}")
        if self.zero_ok:
            fixes.append(f"set it 0 (it then flies by {self.zero_ok})")
        if self.hint:
            fixes.append(self.hint)
        return (
            f"{self.name} is {got:g} ({have:g} {self.unit}), the plan's timeline "
            f"{needs} {self.value:g} ({want:g} {self.unit}): {', or '.join(fixes)}"
        )


_AP_TIMELINE: tuple[tuple[str, str, float, str, str, bool], ...] = (
    # name, Timing field, vehicle units per plan unit, plan unit, flag,
    # part of the landing model
    ("WPNAV_SPEED", "speed_m_s", 100.0, "m/s", "--speed", False),
    ("WPNAV_SPEED_UP", "climb_m_s", 100.0, "m/s", "--climb-speed", False),
    ("WPNAV_SPEED_DN", "descent_m_s", 100.0, "m/s", "--descent-speed", False),
    ("LAND_SPEED", "land_speed_m_s", 100.0, "m/s", "--land-speed", True),
    ("LAND_ALT_LOW", "land_alt_low_m", 100.0, "m", "--land-alt-low", True),
    ("RTL_LOIT_TIME", "rtl_loiter_s", 1000.0, "s", "--rtl-loiter-s", True),
)
_PX4_TIMELINE: tuple[tuple[str, str, float, str, str, bool], ...] = (
    ("MPC_XY_CRUISE", "speed_m_s", 1.0, "m/s", "--speed", False),
    # a takeoff climbs at MPC_TKO_SPEED below MPC_LAND_ALT1, then at
    # MPC_Z_V_AUTO_UP (FlightTaskAuto): one climb speed needs both
    ("MPC_TKO_SPEED", "climb_m_s", 1.0, "m/s", "--climb-speed", False),
    ("MPC_Z_V_AUTO_UP", "climb_m_s", 1.0, "m/s", "--climb-speed", False),
    ("MPC_Z_V_AUTO_DN", "descent_m_s", 1.0, "m/s", "--descent-speed", False),
    ("MPC_LAND_SPEED", "land_speed_m_s", 1.0, "m/s", "--land-speed", True),
    # the landing slows between MPC_LAND_ALT1 and MPC_LAND_ALT2, linearly;
    # the plan's two speeds are PX4's with both at the plan's height
    ("MPC_LAND_ALT1", "land_alt_low_m", 1.0, "m", "--land-alt-low", True),
    ("MPC_LAND_ALT2", "land_alt_low_m", 1.0, "m", "--land-alt-low", True),
    ("RTL_LAND_DELAY", "rtl_loiter_s", 1.0, "s", "--rtl-loiter-s", True),
)


def timeline_params(
    timing: Timing, firmware: str, *, cruise_alt_m: float | None = None
) -> tuple[ExpectedParam, ...]:
    """The parameters that make a vehicle fly the plan's timeline: its
    horizontal speed (a plan's missions set none), climbs, landing and RTL.

    ArduCopter: WPNAV_SPEED, WPNAV_SPEED_UP, WPNAV_SPEED_DN, LAND_SPEED
    (cm/s), LAND_ALT_LOW (cm), RTL_LOIT_TIME (ms); RTL_SPEED the plan's speed
    or 0 (WPNAV_SPEED), RTL_ALT_FINAL and RTL_CLIMB_MIN 0 (it lands, and goes
    home at the height it flies). PX4 (m/s, m, s): MPC_XY_CRUISE,
    MPC_TKO_SPEED and MPC_Z_V_AUTO_UP, MPC_Z_V_AUTO_DN, MPC_LAND_SPEED,
    MPC_LAND_ALT1 and MPC_LAND_ALT2, RTL_LAND_DELAY; MPC_Z_VEL_MAX_UP and
    MPC_Z_VEL_MAX_DN no slower (they cap the others). With ``cruise_alt_m``
    (the vehicle's cruise height above its launch point) the RTL's return
    height is checked too: ArduCopter's RTL_ALT and PX4's RTL_RETURN_ALT no
    higher (the vehicle would climb before going home), and PX4's
    RTL_DESCEND_ALT no lower when the plan loiters over home (PX4 descends to
    it before its RTL_LAND_DELAY). A plan without the landing model (written
    before it) is checked on its speeds only.
    """
    px4 = firmware == "px4"
    landing = timing.land_alt_low_m > 0
    out = [
        ExpectedParam(
            name=name,
            value=scale * float(getattr(timing, attr)),
            to_plan=1.0 / scale,
            unit=unit,
            flag=flag,
        )
        for name, attr, scale, unit, flag, of_landing in (
            _PX4_TIMELINE if px4 else _AP_TIMELINE
        )
        if landing or not of_landing
    ]
    if px4:
        for name, attr in (
            ("MPC_Z_VEL_MAX_UP", "climb_m_s"),
            ("MPC_Z_VEL_MAX_DN", "descent_m_s"),
        ):
            value = float(getattr(timing, attr))
            out.append(
                ExpectedParam(
                    name=name, value=value, to_plan=1.0, unit="m/s", bound="at_least"
                )
            )
        if cruise_alt_m is not None:
            out.append(
                ExpectedParam(
                    name="RTL_RETURN_ALT",
                    value=cruise_alt_m,
                    to_plan=1.0,
                    unit="m",
                    bound="at_most",
                )
            )
            if landing and timing.rtl_loiter_s > 0:
                out.append(
                    ExpectedParam(
                        name="RTL_DESCEND_ALT",
                        value=cruise_alt_m,
                        to_plan=1.0,
                        unit="m",
                        bound="at_least",
                        hint="re-plan with --rtl-loiter-s 0 (and set RTL_LAND_DELAY 0)",
                    )
                )
        return tuple(out)
    speed_cm_s = 100.0 * timing.speed_m_s
    out.append(
        ExpectedParam(
            name="RTL_SPEED",
            value=speed_cm_s,
            to_plan=0.01,
            unit="m/s",
            flag="--speed",
            zero_ok="WPNAV_SPEED",
        )
    )
    if landing:
        for name in ("RTL_ALT_FINAL", "RTL_CLIMB_MIN"):
            out.append(ExpectedParam(name=name, value=0.0, to_plan=0.01, unit="m"))
    if cruise_alt_m is not None:
        out.append(
            ExpectedParam(
                name="RTL_ALT",
                value=round(100.0 * cruise_alt_m, 6),
                to_plan=0.01,
                unit="m",
                bound="at_most",
            )
        )
    return tuple(out)


def fleet_timeline_params(
    timing: Timing, firmware: str, cruise_alt_m: Mapping[int, float]
) -> tuple[ExpectedParam, ...]:
    """:func:`timeline_params` that hold for every vehicle: per name the
    tightest bound over their cruise heights (``sysid -> m``; empty: none)."""
    out: dict[str, ExpectedParam] = {
        p.name: p for p in timeline_params(timing, firmware)
    }
    for alt in cruise_alt_m.values():
        for p in timeline_params(timing, firmware, cruise_alt_m=alt):
            have = out.get(p.name)
            if have is None or (
                (p.bound == "at_most" and p.value < have.value)
                or (p.bound == "at_least" and p.value > have.value)
            ):
                out[p.name] = p
    return tuple(out.values())

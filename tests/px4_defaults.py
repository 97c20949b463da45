"""PX4's own defaults for the flight parameters the simulator's PX4 flies by
(read in its parameter definitions: FlightTaskAuto's, the navigator's and
commander's; the simulator's own defaults fly the plan's timeline instead)."""

from __future__ import annotations

PX4_DEFAULTS: dict[str, float] = {
    "MPC_XY_CRUISE": 5.0,
    "MPC_TKO_SPEED": 1.5,
    "MPC_Z_V_AUTO_UP": 3.0,
    "MPC_Z_VEL_MAX_UP": 3.0,
    "MPC_Z_V_AUTO_DN": 1.5,
    "MPC_Z_VEL_MAX_DN": 1.5,
    "MPC_LAND_SPEED": 0.7,
    "MPC_LAND_ALT1": 10.0,
    "MPC_LAND_ALT2": 5.0,
    "RTL_RETURN_ALT": 60.0,
    "RTL_DESCEND_ALT": 30.0,
    "RTL_LAND_DELAY": 0.0,
    "RTL_CONE_ANG": 45.0,
    "RTL_MIN_DIST": 10.0,
    "NAV_ACC_RAD": 10.0,
    "COM_DISARM_PRFLT": 10.0,
    "COM_DISARM_LAND": 2.0,
}

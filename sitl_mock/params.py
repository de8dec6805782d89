"""The mock autopilot's parameters: names, types, ranges and a validated store.

This module owns the parameter table that the MAVLink parameter protocol
(PARAM_REQUEST_LIST / PARAM_REQUEST_READ / PARAM_SET -> PARAM_VALUE) serves:
the PX4 names the mock actually uses (offboard-loss failsafe, controller
gains, geofence, external vision, takeoff altitude, land detector) and the
simulator's slung-load parameters, named as ArduPilot SITL names them
(SIM_SLUP_LINELEN, SIM_SLUP_WEIGHT). A value is accepted only with the right
MAVLink type, finite and inside its range; anything else is rejected with a
reason and the store is unchanged.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass

MAV_PARAM_TYPE_INT32 = 6
MAV_PARAM_TYPE_REAL32 = 9


@dataclass(frozen=True, slots=True)
class ParamSpec:
    """One parameter: its name (<= 16 chars), MAVLink type, default and closed range."""

    name: str
    param_type: int
    default: float
    min_value: float
    max_value: float
    description: str

    @property
    def is_int(self) -> bool:
        """True for an INT32 parameter (integer values only)."""
        return self.param_type == MAV_PARAM_TYPE_INT32


def _f(name: str, default: float, lo: float, hi: float, doc: str) -> ParamSpec:
    return ParamSpec(name, MAV_PARAM_TYPE_REAL32, default, lo, hi, doc)


def _i(name: str, default: int, lo: int, hi: int, doc: str) -> ParamSpec:
    return ParamSpec(name, MAV_PARAM_TYPE_INT32, float(default), float(lo), float(hi), doc)


PARAM_SPECS: tuple[ParamSpec, ...] = (
    _f("COM_OF_LOSS_T", 1.0, 0.0, 60.0, "offboard setpoint loss timeout [s]"),
    _i("COM_OBL_RC_ACT", 0, 0, 7, "offboard loss action: 0 pos 1 alt 2 man 3 RTL 4 land 5 hold 6 term 7 disarm"),
    _f("COM_FAIL_ACT_T", 5.0, 0.0, 25.0, "hold grace before a failsafe action [s]"),
    _f("COM_DISARM_LAND", 2.0, -1.0, 20.0, "auto-disarm after landing [s] (<0: never)"),
    _i("SYS_HAS_GPS", 1, 0, 1, "0: no GNSS, position only from external vision (arming needs it)"),
    _f("MPC_XY_P", 0.95, 0.0, 10.0, "horizontal position gain [1/s]"),
    _f("MPC_Z_P", 1.0, 0.0, 10.0, "vertical position gain [1/s]"),
    _f("MPC_XY_VEL_P_ACC", 1.8, 0.0, 20.0, "horizontal velocity P [m/s^2 per m/s]"),
    _f("MPC_XY_VEL_I_ACC", 0.4, 0.0, 60.0, "horizontal velocity I [m/s^2 per m]"),
    _f("MPC_XY_VEL_D_ACC", 0.2, 0.0, 5.0, "horizontal velocity D [m/s^2 per m/s^2]"),
    _f("MPC_Z_VEL_P_ACC", 4.0, 0.0, 30.0, "vertical velocity P [m/s^2 per m/s]"),
    _f("MPC_Z_VEL_I_ACC", 2.0, 0.0, 30.0, "vertical velocity I [m/s^2 per m]"),
    _f("MPC_Z_VEL_D_ACC", 0.0, 0.0, 5.0, "vertical velocity D [m/s^2 per m/s^2]"),
    _f("MPC_TILTMAX_AIR", 45.0, 1.0, 89.0, "maximum tilt [deg]"),
    _f("MPC_THR_MIN", 0.05, 0.0, 0.5, "minimum collective thrust in flight [0..1]"),
    _f("MPC_THR_MAX", 1.0, 0.1, 1.0, "maximum collective thrust [0..1]"),
    _f("MPC_THR_XY_MARG", 0.3, 0.0, 0.5, "thrust margin kept for horizontal control [0..1]"),
    _f("MPC_THR_HOVER", 0.5, 0.05, 0.95, "hover thrust, the estimator's start value [0..1]"),
    _f("MPC_XY_VEL_MAX", 12.0, 0.01, 50.0, "maximum horizontal speed [m/s]"),
    _f("MPC_Z_VEL_MAX_UP", 3.0, 0.01, 20.0, "maximum climb rate [m/s]"),
    _f("MPC_Z_VEL_MAX_DN", 1.5, 0.01, 20.0, "maximum descent rate [m/s]"),
    _f("MPC_XY_CRUISE", 5.0, 0.1, 20.0, "horizontal cruise speed in AUTO modes [m/s]"),
    _f("MPC_TKO_SPEED", 1.5, 1.0, 5.0, "takeoff climb rate [m/s]"),
    _f("MPC_LAND_SPEED", 0.7, 0.6, 2.0, "landing descent rate [m/s]"),
    _f("MIS_TAKEOFF_ALT", 2.5, 0.0, 100.0, "default takeoff altitude above home [m]"),
    _f("RTL_RETURN_ALT", 0.0, 0.0, 150.0, "mock RTL: climb to this altitude first [m] (0: stay)"),
    _i("GF_ACTION", 2, 0, 5, "geofence action: 0 none 1 warn 2 hold 3 RTL 4 term 5 land"),
    _f("GF_BOX_N_MIN", -10.0, -1000.0, 0.0, "geofence box, north minimum [m, local NED]"),
    _f("GF_BOX_N_MAX", 10.0, 0.0, 1000.0, "geofence box, north maximum [m, local NED]"),
    _f("GF_BOX_E_MIN", -10.0, -1000.0, 0.0, "geofence box, east minimum [m, local NED]"),
    _f("GF_BOX_E_MAX", 10.0, 0.0, 1000.0, "geofence box, east maximum [m, local NED]"),
    _f("GF_MAX_VER_DIST", 10.0, 0.0, 1000.0, "geofence ceiling above home [m] (0: none)"),
    _i("EKF2_EV_CTRL", 15, 0, 15, "external vision fusion bits: 1 hpos 2 vpos 4 vel 8 yaw"),
    _f("SIM_SLUP_LINELEN", 0.5, 0.01, 50.0, "sim: slung-load cable length [m]"),
    _f("SIM_SLUP_WEIGHT", 0.062, 0.001, 100.0, "sim: slung-load mass [kg]"),
)

SPEC_BY_NAME: dict[str, ParamSpec] = {spec.name: spec for spec in PARAM_SPECS}


@dataclass(frozen=True, slots=True)
class ParamSetResult:
    """Outcome of a set: accepted (with the stored value) or rejected (with a reason)."""

    accepted: bool
    name: str
    value: float
    reason: str = ""


class ParamStore:
    """The vehicle's parameter values, validated on every write.

    ``on_change(name, value)`` listeners run after an accepted change, so the
    vehicle can push a new gain into its controller or a new cable length into
    its physics.
    """

    def __init__(self, overrides: Mapping[str, float] | None = None) -> None:
        self._values: dict[str, float] = {s.name: s.default for s in PARAM_SPECS}
        self._listeners: list[Callable[[str, float], None]] = []
        for name, value in (overrides or {}).items():
            spec = SPEC_BY_NAME.get(name)
            if spec is None:
                raise KeyError(f"unknown parameter {name!r}")
            result = self.set(name, value, spec.param_type)
            if not result.accepted:
                raise ValueError(f"parameter {name}: {result.reason}")

    def __len__(self) -> int:
        return len(self._values)

    def __iter__(self) -> Iterator[str]:
        return iter(s.name for s in PARAM_SPECS)

    def __contains__(self, name: object) -> bool:
        return name in self._values

    def get(self, name: str, default: float | None = None) -> float | None:
        """The value of ``name``, or ``default`` for an unknown name."""
        return self._values.get(name, default)

    def __getitem__(self, name: str) -> float:
        return self._values[name]

    def get_int(self, name: str) -> int:
        """An INT32 parameter's value as an int."""
        return int(self._values[name])

    def index_of(self, name: str) -> int:
        """The parameter's index in PARAM_VALUE (its place in PARAM_SPECS)."""
        return next(i for i, s in enumerate(PARAM_SPECS) if s.name == name)

    def by_index(self, index: int) -> ParamSpec | None:
        """The spec at a PARAM_REQUEST_READ index, or None out of range."""
        return PARAM_SPECS[index] if 0 <= index < len(PARAM_SPECS) else None

    def add_listener(self, listener: Callable[[str, float], None]) -> None:
        """Call ``listener(name, value)`` after each accepted change."""
        self._listeners.append(listener)

    def set(self, name: str, value: float, param_type: int) -> ParamSetResult:
        """Validate and store; the result says why a value was refused."""
        spec = SPEC_BY_NAME.get(name)
        if spec is None:
            return ParamSetResult(False, name, math.nan, "unknown parameter")
        current = self._values[name]
        if param_type != spec.param_type:
            return ParamSetResult(False, name, current, f"wrong type {param_type} (expects {spec.param_type})")
        if not math.isfinite(value):
            return ParamSetResult(False, name, current, "not finite")
        if spec.is_int and value != int(value):
            return ParamSetResult(False, name, current, "not an integer")
        if not spec.min_value <= value <= spec.max_value:
            return ParamSetResult(
                False, name, current, f"out of range [{spec.min_value:g}, {spec.max_value:g}]"
            )
        changed = value != current
        self._values[name] = float(value)
        if changed:
            for listener in self._listeners:
                listener(name, float(value))
        return ParamSetResult(True, name, float(value))

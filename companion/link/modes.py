"""Pure MAVLink encodings: flight modes per autopilot, setpoint type masks, parameter values.

PX4 packs its modes in HEARTBEAT ``custom_mode`` as ``main << 16 | sub << 24``
(OFFBOARD main 6; POSCTL main 3; AUTO main 4 with sub TAKEOFF 2, LOITER 3, RTL 5,
LAND 6) and takes DO_SET_MODE(base=CUSTOM_MODE_ENABLED, main, sub). ArduPilot Copter
uses plain mode numbers (GUIDED 4, LOITER 5, RTL 6, LAND 9, BRAKE 17) in DO_SET_MODE's
second parameter. Note that ArduPilot GUIDED position targets never time out
(``GUID_TIMEOUT`` covers velocity, acceleration and attitude only).
"""

from __future__ import annotations

import struct

from companion.link.base import AutopilotKind, FlightMode

MAV_AUTOPILOT_ARDUPILOTMEGA = 3
MAV_AUTOPILOT_INVALID = 8
MAV_AUTOPILOT_PX4 = 12
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1
MAV_MODE_FLAG_SAFETY_ARMED = 128

PX4_MAIN_MANUAL = 1
PX4_MAIN_ALTCTL = 2
PX4_MAIN_POSCTL = 3
PX4_MAIN_AUTO = 4
PX4_MAIN_ACRO = 5
PX4_MAIN_OFFBOARD = 6
PX4_MAIN_STABILIZED = 7
PX4_SUB_AUTO_TAKEOFF = 2
PX4_SUB_AUTO_LOITER = 3
PX4_SUB_AUTO_RTL = 5
PX4_SUB_AUTO_LAND = 6

APM_COPTER_STABILIZE = 0
APM_COPTER_ACRO = 1
APM_COPTER_ALT_HOLD = 2
APM_COPTER_GUIDED = 4
APM_COPTER_LOITER = 5
APM_COPTER_RTL = 6
APM_COPTER_LAND = 9
APM_COPTER_BRAKE = 17

_PX4_COMMAND: dict[FlightMode, tuple[int, int]] = {
    FlightMode.OFFBOARD: (PX4_MAIN_OFFBOARD, 0),
    FlightMode.POSITION: (PX4_MAIN_POSCTL, 0),
    FlightMode.HOLD: (PX4_MAIN_AUTO, PX4_SUB_AUTO_LOITER),
    FlightMode.TAKEOFF: (PX4_MAIN_AUTO, PX4_SUB_AUTO_TAKEOFF),
    FlightMode.LAND: (PX4_MAIN_AUTO, PX4_SUB_AUTO_LAND),
    FlightMode.RETURN: (PX4_MAIN_AUTO, PX4_SUB_AUTO_RTL),
}

_APM_COMMAND: dict[FlightMode, int] = {
    FlightMode.OFFBOARD: APM_COPTER_GUIDED,
    FlightMode.TAKEOFF: APM_COPTER_GUIDED,
    FlightMode.POSITION: APM_COPTER_LOITER,
    FlightMode.HOLD: APM_COPTER_BRAKE,
    FlightMode.LAND: APM_COPTER_LAND,
    FlightMode.RETURN: APM_COPTER_RTL,
}

_APM_DECODE: dict[int, FlightMode] = {
    APM_COPTER_STABILIZE: FlightMode.MANUAL,
    APM_COPTER_ACRO: FlightMode.MANUAL,
    APM_COPTER_ALT_HOLD: FlightMode.MANUAL,
    APM_COPTER_GUIDED: FlightMode.OFFBOARD,
    APM_COPTER_LOITER: FlightMode.POSITION,
    APM_COPTER_RTL: FlightMode.RETURN,
    APM_COPTER_LAND: FlightMode.LAND,
    APM_COPTER_BRAKE: FlightMode.HOLD,
}


def autopilot_kind(autopilot_field: int) -> AutopilotKind:
    """The mode scheme for HEARTBEAT.autopilot (MAV_AUTOPILOT)."""
    if autopilot_field == MAV_AUTOPILOT_PX4:
        return AutopilotKind.PX4
    if autopilot_field == MAV_AUTOPILOT_ARDUPILOTMEGA:
        return AutopilotKind.ARDUPILOT
    if autopilot_field == MAV_AUTOPILOT_INVALID:
        return AutopilotKind.UNKNOWN
    return AutopilotKind.GENERIC


def px4_custom_mode(main: int, sub: int = 0) -> int:
    """PX4's HEARTBEAT custom_mode for a main/sub mode pair."""
    return (main & 0xFF) << 16 | (sub & 0xFF) << 24


def decode_mode(kind: AutopilotKind, base_mode: int, custom_mode: int) -> FlightMode:
    """The :class:`FlightMode` a HEARTBEAT reports."""
    if not base_mode & MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
        return FlightMode.UNKNOWN
    if kind is AutopilotKind.PX4:
        main = (custom_mode >> 16) & 0xFF
        sub = (custom_mode >> 24) & 0xFF
        if main == PX4_MAIN_OFFBOARD:
            return FlightMode.OFFBOARD
        if main == PX4_MAIN_POSCTL:
            return FlightMode.POSITION
        if main in (PX4_MAIN_MANUAL, PX4_MAIN_ALTCTL, PX4_MAIN_ACRO, PX4_MAIN_STABILIZED):
            return FlightMode.MANUAL
        if main == PX4_MAIN_AUTO:
            return {
                PX4_SUB_AUTO_TAKEOFF: FlightMode.TAKEOFF,
                PX4_SUB_AUTO_LOITER: FlightMode.HOLD,
                PX4_SUB_AUTO_RTL: FlightMode.RETURN,
                PX4_SUB_AUTO_LAND: FlightMode.LAND,
            }.get(sub, FlightMode.OTHER)
        return FlightMode.OTHER
    if kind is AutopilotKind.ARDUPILOT:
        return _APM_DECODE.get(custom_mode, FlightMode.OTHER)
    return FlightMode.UNKNOWN


def set_mode_params(kind: AutopilotKind, mode: FlightMode) -> tuple[float, float, float]:
    """MAV_CMD_DO_SET_MODE parameters 1..3 for ``mode`` on this autopilot."""
    if kind is AutopilotKind.PX4:
        if mode not in _PX4_COMMAND:
            raise ValueError(f"PX4 has no commandable mode for {mode.name}")
        main, sub = _PX4_COMMAND[mode]
        return float(MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(main), float(sub)
    if kind is AutopilotKind.ARDUPILOT:
        if mode not in _APM_COMMAND:
            raise ValueError(f"ArduPilot Copter has no commandable mode for {mode.name}")
        return float(MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(_APM_COMMAND[mode]), 0.0
    raise ValueError(
        f"cannot set modes on an autopilot of kind {kind.value!r} (need PX4 or ArduPilot)"
    )


# POSITION_TARGET_TYPEMASK bits (SET_POSITION_TARGET_LOCAL_NED)
POS_IGNORE = 0b111
VEL_IGNORE = 0b111 << 3
ACC_IGNORE = 0b111 << 6
YAW_IGNORE = 1 << 10
YAW_RATE_IGNORE = 1 << 11

# ATTITUDE_TARGET_TYPEMASK bits (SET_ATTITUDE_TARGET)
BODY_RATES_IGNORE = 0b111
ATTITUDE_IGNORE = 1 << 7


def position_target_type_mask(has_pos: bool, has_vel: bool, has_acc: bool, has_yaw: bool) -> int:
    """The type_mask for the given fields, PX4-accepted combinations only.

    PX4 multicopters accept position; velocity; acceleration; position + velocity
    feed-forward; position + velocity + acceleration feed-forward. Yaw rate is always
    ignored; yaw is used when given. MAVSDK's ``set_position_ned`` gives 2552.
    """
    combo = (has_pos, has_vel, has_acc)
    accepted = {
        (True, False, False),
        (False, True, False),
        (False, False, True),
        (True, True, False),
        (True, True, True),
    }
    if combo not in accepted:
        given = [
            n for n, h in zip(("position", "velocity", "acceleration"), combo, strict=True) if h
        ]
        raise ValueError(
            f"setpoint with {' + '.join(given) or 'nothing'} is not a combination PX4 accepts "
            "(position; velocity; acceleration; position+velocity; position+velocity+acceleration)"
        )
    mask = YAW_RATE_IGNORE
    if not has_pos:
        mask |= POS_IGNORE
    if not has_vel:
        mask |= VEL_IGNORE
    if not has_acc:
        mask |= ACC_IGNORE
    if not has_yaw:
        mask |= YAW_IGNORE
    return mask


def attitude_target_type_mask(has_q: bool, has_rates: bool) -> int:
    """The type_mask for SET_ATTITUDE_TARGET (MAVSDK's ``set_attitude`` gives 7)."""
    if not (has_q or has_rates):
        raise ValueError("an attitude setpoint needs a quaternion, body rates, or both")
    mask = 0
    if not has_q:
        mask |= ATTITUDE_IGNORE
    if not has_rates:
        mask |= BODY_RATES_IGNORE
    return mask


MAV_PARAM_TYPE_UINT8 = 1
MAV_PARAM_TYPE_INT8 = 2
MAV_PARAM_TYPE_UINT16 = 3
MAV_PARAM_TYPE_INT16 = 4
MAV_PARAM_TYPE_UINT32 = 5
MAV_PARAM_TYPE_INT32 = 6
MAV_PARAM_TYPE_REAL32 = 9
_INT_TYPES = {
    MAV_PARAM_TYPE_UINT8: "<B",
    MAV_PARAM_TYPE_INT8: "<b",
    MAV_PARAM_TYPE_UINT16: "<H",
    MAV_PARAM_TYPE_INT16: "<h",
    MAV_PARAM_TYPE_UINT32: "<I",
    MAV_PARAM_TYPE_INT32: "<i",
}


def decode_param_value(kind: AutopilotKind, param_type: int, wire_value: float) -> float:
    """A PARAM_VALUE's value as a number.

    PX4 sends integer parameters byte-wise (the int's bits in the float field);
    ArduPilot casts them to float.
    """
    if kind is AutopilotKind.PX4 and param_type in _INT_TYPES:
        raw = struct.pack("<f", wire_value)
        fmt = _INT_TYPES[param_type]
        size = struct.calcsize(fmt)
        return float(struct.unpack(fmt, raw[:size])[0])
    return float(wire_value)


def encode_param_value(kind: AutopilotKind, param_type: int, value: float) -> float:
    """The PARAM_SET float for ``value`` (inverse of :func:`decode_param_value`)."""
    if kind is AutopilotKind.PX4 and param_type in _INT_TYPES:
        fmt = _INT_TYPES[param_type]
        packed = struct.pack(fmt, round(value))
        return float(struct.unpack("<f", packed.ljust(4, b"\0"))[0])
    return float(value)

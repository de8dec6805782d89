"""Telemetry the mock vehicle streams: message builders and a rate scheduler.

This module owns what goes out unasked: one pure builder per message
(HEARTBEAT, ATTITUDE, ATTITUDE_QUATERNION, LOCAL_POSITION_NED, ODOMETRY,
SYS_STATUS, EXTENDED_SYS_STATE, HOME_POSITION, GLOBAL_POSITION_INT,
SYSTEM_TIME, AUTOPILOT_VERSION, PROTOCOL_VERSION) from a :class:`Snapshot` of
the vehicle, and :class:`TelemetryScheduler`, which keeps each stream's
interval in simulation time and obeys SET_MESSAGE_INTERVAL (-1 off, 0 the
default, > 0 an interval in microseconds). The home is fixed at PX4 SITL's
default location; global positions follow from the local NED position with a
flat-Earth approximation around it.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

import numpy as np

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mavlink

from sitl_mock.geometry import q_conj, q_rotate, q_to_euler
from sitl_mock.modes import MAIN_ALTCTL, MAIN_AUTO, MAIN_MANUAL, MAIN_OFFBOARD, MAIN_POSCTL, Mode
from sitl_mock.protocol_version import MAVLink_protocol_version_message

HOME_LAT_DEG = 47.397742
HOME_LON_DEG = 8.545594
HOME_ALT_AMSL_M = 488.0
EARTH_RADIUS_M = 6_378_137.0
UNIX_EPOCH_AT_BOOT_US = 1_767_225_600_000_000
"""SYSTEM_TIME at simulation time 0 (2026-01-01T00:00:00Z): deterministic, never the wall clock."""

FLIGHT_SW_VERSION = (1 << 24) | (15 << 16) | (0 << 8) | 255
"""Reported as PX4 v1.15.0 release (major.minor.patch.type, type 255 = release)."""

CAPABILITIES = (
    mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
    | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
    | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
    | mavlink.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
    | mavlink.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    | mavlink.MAV_PROTOCOL_CAPABILITY_FLIGHT_TERMINATION
    | mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
)

_SENSORS = (
    mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO
    | mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | mavlink.MAV_SYS_STATUS_SENSOR_3D_MAG
    | mavlink.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | mavlink.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
    | mavlink.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
    | mavlink.MAV_SYS_STATUS_SENSOR_YAW_POSITION
    | mavlink.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
    | mavlink.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
    | mavlink.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    | mavlink.MAV_SYS_STATUS_AHRS
    | mavlink.MAV_SYS_STATUS_SENSOR_BATTERY
)


@dataclass(frozen=True, slots=True)
class Snapshot:
    """What telemetry reports at one instant (built by the vehicle from physics + autopilot)."""

    t_s: float
    pos_ned_m: tuple[float, float, float]
    vel_ned_m_s: tuple[float, float, float]
    q_wxyz: tuple[float, float, float, float]
    rates_frd_rad_s: tuple[float, float, float]
    mode: Mode
    is_armed: bool
    system_status: int
    landed_state: int
    has_gps: bool
    has_vision: bool
    is_armable: bool
    home_ned_m: tuple[float, float, float]

    @property
    def time_boot_ms(self) -> int:
        """Milliseconds since boot (simulation time)."""
        return int(self.t_s * 1000.0)


def base_mode(mode: Mode, is_armed: bool) -> int:
    """HEARTBEAT.base_mode as PX4 fills it (``get_mavlink_mode_state``)."""
    flags = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    if is_armed:
        flags |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    main = mode.value[0]
    if main in (MAIN_MANUAL, MAIN_ALTCTL, MAIN_POSCTL):
        flags |= mavlink.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED | mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED
    if main == MAIN_POSCTL:
        flags |= mavlink.MAV_MODE_FLAG_GUIDED_ENABLED
    if main in (MAIN_AUTO, MAIN_OFFBOARD):
        flags |= (
            mavlink.MAV_MODE_FLAG_AUTO_ENABLED
            | mavlink.MAV_MODE_FLAG_GUIDED_ENABLED
            | mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED
        )
    return int(flags)


def heartbeat(s: Snapshot) -> mavlink.MAVLink_message:
    """HEARTBEAT: PX4 quadrotor, honest base_mode, PX4 custom_mode, system_status."""
    return mavlink.MAVLink_heartbeat_message(
        mavlink.MAV_TYPE_QUADROTOR,
        mavlink.MAV_AUTOPILOT_PX4,
        base_mode(s.mode, s.is_armed),
        s.mode.custom_mode,
        s.system_status,
        3,
    )


def attitude(s: Snapshot) -> mavlink.MAVLink_message:
    """ATTITUDE: ZYX Euler angles [rad] and body rates [rad/s]."""
    roll, pitch, yaw = q_to_euler(s.q_wxyz)
    p, q, r = s.rates_frd_rad_s
    return mavlink.MAVLink_attitude_message(s.time_boot_ms, roll, pitch, yaw, p, q, r)


def attitude_quaternion(s: Snapshot) -> mavlink.MAVLink_message:
    """ATTITUDE_QUATERNION: (w, x, y, z) body FRD -> NED, body rates."""
    w, x, y, z = s.q_wxyz
    p, q, r = s.rates_frd_rad_s
    return mavlink.MAVLink_attitude_quaternion_message(s.time_boot_ms, w, x, y, z, p, q, r)


def local_position_ned(s: Snapshot) -> mavlink.MAVLink_message:
    """LOCAL_POSITION_NED [m, m/s]."""
    return mavlink.MAVLink_local_position_ned_message(s.time_boot_ms, *s.pos_ned_m, *s.vel_ned_m_s)


def odometry(s: Snapshot) -> mavlink.MAVLink_message:
    """ODOMETRY: pose in LOCAL_NED, velocity in BODY_FRD (as PX4 sends it), covariances unknown."""
    v_body = q_rotate(q_conj(s.q_wxyz), s.vel_ned_m_s)
    nan21 = [math.nan] * 21
    return mavlink.MAVLink_odometry_message(
        int(s.t_s * 1e6),
        mavlink.MAV_FRAME_LOCAL_NED,
        mavlink.MAV_FRAME_BODY_FRD,
        *s.pos_ned_m,
        list(s.q_wxyz),
        *v_body,
        *s.rates_frd_rad_s,
        nan21,
        nan21,
        0,
        mavlink.MAV_ESTIMATOR_TYPE_VISION if s.has_vision else mavlink.MAV_ESTIMATOR_TYPE_NAIVE,
        100,
    )


def sys_status(s: Snapshot) -> mavlink.MAVLink_message:
    """SYS_STATUS: sensors present/enabled/healthy (GNSS, vision, pre-arm), a full 4S battery."""
    present = _SENSORS | mavlink.MAV_SYS_STATUS_PREARM_CHECK
    if s.has_gps:
        present |= mavlink.MAV_SYS_STATUS_SENSOR_GPS
    if s.has_vision:
        present |= mavlink.MAV_SYS_STATUS_SENSOR_VISION_POSITION
    health = present if s.is_armable or s.is_armed else present & ~mavlink.MAV_SYS_STATUS_PREARM_CHECK
    return mavlink.MAVLink_sys_status_message(present, present, health, 100, 16_200, 500, 100, 0, 0, 0, 0, 0, 0)


def extended_sys_state(s: Snapshot) -> mavlink.MAVLink_message:
    """EXTENDED_SYS_STATE: not a VTOL; MAV_LANDED_STATE from the land detector."""
    return mavlink.MAVLink_extended_sys_state_message(mavlink.MAV_VTOL_STATE_UNDEFINED, s.landed_state)


def ned_to_global(pos_ned_m: tuple[float, float, float]) -> tuple[float, float, float]:
    """(lat_deg, lon_deg, alt_amsl_m) of a local NED position (origin: the fixed home)."""
    n, e, d = pos_ned_m
    lat = HOME_LAT_DEG + math.degrees(n / EARTH_RADIUS_M)
    lon = HOME_LON_DEG + math.degrees(e / (EARTH_RADIUS_M * math.cos(math.radians(HOME_LAT_DEG))))
    return lat, lon, HOME_ALT_AMSL_M - d


def home_position(s: Snapshot) -> mavlink.MAVLink_message:
    """HOME_POSITION: the fixed home (global and local)."""
    lat, lon, alt = ned_to_global(s.home_ned_m)
    return mavlink.MAVLink_home_position_message(
        int(lat * 1e7), int(lon * 1e7), int(alt * 1000), *s.home_ned_m, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0,
        int(s.t_s * 1e6),
    )


def global_position_int(s: Snapshot) -> mavlink.MAVLink_message:
    """GLOBAL_POSITION_INT: degE7, mm, cm/s, heading cdeg."""
    lat, lon, alt = ned_to_global(s.pos_ned_m)
    rel_alt_m = s.home_ned_m[2] - s.pos_ned_m[2]
    yaw_deg = math.degrees(q_to_euler(s.q_wxyz)[2]) % 360.0
    vn, ve, vd = (round(v * 100.0) for v in s.vel_ned_m_s)
    return mavlink.MAVLink_global_position_int_message(
        s.time_boot_ms, int(lat * 1e7), int(lon * 1e7), int(alt * 1000), int(rel_alt_m * 1000),
        vn, ve, vd, int(yaw_deg * 100) % 36000,
    )


def system_time(s: Snapshot) -> mavlink.MAVLink_message:
    """SYSTEM_TIME: a fixed epoch plus simulation time."""
    return mavlink.MAVLink_system_time_message(UNIX_EPOCH_AT_BOOT_US + int(s.t_s * 1e6), s.time_boot_ms)


def autopilot_version(uid: int) -> mavlink.MAVLink_message:
    """AUTOPILOT_VERSION: PX4 v1.15 capabilities, including MAVLink 2 and offboard setpoints."""
    zeros8 = [0] * 8
    return mavlink.MAVLink_autopilot_version_message(
        CAPABILITIES, FLIGHT_SW_VERSION, 0, 0, 0, zeros8, zeros8, zeros8, 0, 0, uid, [0] * 18
    )


def protocol_version() -> mavlink.MAVLink_message:
    """PROTOCOL_VERSION: MAVLink 2.0 (min 1.0, max 2.0)."""
    return MAVLink_protocol_version_message(200, 100, 200, [0] * 8, [0] * 8)


STREAM_BUILDERS = {
    mavlink.MAVLINK_MSG_ID_HEARTBEAT: heartbeat,
    mavlink.MAVLINK_MSG_ID_ATTITUDE: attitude,
    mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: attitude_quaternion,
    mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: local_position_ned,
    mavlink.MAVLINK_MSG_ID_ODOMETRY: odometry,
    mavlink.MAVLINK_MSG_ID_SYS_STATUS: sys_status,
    mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: extended_sys_state,
    mavlink.MAVLINK_MSG_ID_HOME_POSITION: home_position,
    mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: global_position_int,
    mavlink.MAVLINK_MSG_ID_SYSTEM_TIME: system_time,
}

DEFAULT_RATES_HZ: dict[int, float] = {
    mavlink.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
    mavlink.MAVLINK_MSG_ID_ATTITUDE: 20.0,
    mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 20.0,
    mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 30.0,
    mavlink.MAVLINK_MSG_ID_ODOMETRY: 10.0,
    mavlink.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0,
    mavlink.MAVLINK_MSG_ID_HOME_POSITION: 0.5,
    mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 10.0,
    mavlink.MAVLINK_MSG_ID_SYSTEM_TIME: 1.0,
}
MAX_RATE_HZ = 250.0


class TelemetryScheduler:
    """Per-stream intervals on the simulation clock; ``due(t)`` lists streams to send now."""

    def __init__(self, rates_hz: dict[int, float] | None = None) -> None:
        self._interval_s: dict[int, float] = {}
        self._next_s: dict[int, float] = {}
        self._earliest_s = math.inf
        """The earliest deadline of all streams: before it no stream is due (most frames)."""
        for msg_id, rate in (rates_hz or DEFAULT_RATES_HZ).items():
            self._set_rate(msg_id, rate)

    def _set_rate(self, msg_id: int, rate_hz: float) -> None:
        if rate_hz <= 0.0:
            self._interval_s.pop(msg_id, None)
            self._next_s.pop(msg_id, None)
            self._earliest_s = min(self._next_s.values(), default=math.inf)
            return
        self._interval_s[msg_id] = 1.0 / min(rate_hz, MAX_RATE_HZ)
        self._next_s[msg_id] = 0.0  # a new interval starts with the next frame
        self._earliest_s = 0.0

    def interval_us(self, msg_id: int) -> int:
        """MESSAGE_INTERVAL.interval_us: -1 off, else the interval in microseconds."""
        interval = self._interval_s.get(msg_id)
        return -1 if interval is None else round(interval * 1e6)

    def set_interval(self, msg_id: int, interval_us: float) -> bool:
        """SET_MESSAGE_INTERVAL semantics; False for a message this vehicle cannot stream."""
        if msg_id not in STREAM_BUILDERS or not math.isfinite(interval_us):
            return False
        if interval_us == 0:
            self._set_rate(msg_id, DEFAULT_RATES_HZ.get(msg_id, 0.0))
        elif interval_us < 0:
            self._set_rate(msg_id, 0.0)
        else:
            self._set_rate(msg_id, 1e6 / interval_us)
        return True

    def due(self, t_s: float) -> list[int]:
        """Streams whose deadline has passed; their deadlines move on by whole intervals."""
        if t_s + 1e-9 < self._earliest_s:
            return []
        out = []
        for msg_id, next_s in self._next_s.items():
            if t_s + 1e-9 >= next_s:
                out.append(msg_id)
                interval = self._interval_s[msg_id]
                k = max(1, math.floor((t_s - next_s) / interval) + 1)
                self._next_s[msg_id] = next_s + k * interval
        self._earliest_s = min(self._next_s.values(), default=math.inf)
        return out


def as_tuple3(v: np.ndarray) -> tuple[float, float, float]:
    """A (3,) array to a float tuple."""
    a, b, c = v.tolist()
    return (float(a), float(b), float(c))

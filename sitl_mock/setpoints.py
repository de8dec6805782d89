"""Offboard setpoints off the wire: validation, type_mask decoding, stream rate.

This module owns the pure translation of SET_POSITION_TARGET_LOCAL_NED and
SET_ATTITUDE_TARGET into the controller's inputs (:class:`sitl_mock.control.Setpoint`
and :class:`sitl_mock.control.AttitudeCommand`), with PX4's multicopter rules:
frame MAV_FRAME_LOCAL_NED; each of position, velocity and acceleration given
on all three axes or on none; the combinations position, velocity,
acceleration, position + velocity, position + velocity + acceleration; yaw or
yaw rate optional; attitude targets as a unit quaternion with a normalized
thrust in [0, 1]. Anything else is a :class:`Rejection` with a reason.
:class:`StreamMeter` measures the setpoint stream as PX4 judges it (> 2 Hz).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Any

import numpy as np

from sitl_mock.control import Setpoint
from sitl_mock.physics import AttitudeCommand

MAV_FRAME_LOCAL_NED = 1

MASK_X, MASK_Y, MASK_Z = 1, 2, 4
MASK_VX, MASK_VY, MASK_VZ = 8, 16, 32
MASK_AX, MASK_AY, MASK_AZ = 64, 128, 256
MASK_FORCE = 512
MASK_YAW = 1024
MASK_YAW_RATE = 2048

ATT_MASK_BODY_RATES = 1 | 2 | 4
ATT_MASK_THRUST_BODY = 32
ATT_MASK_THROTTLE = 64
ATT_MASK_ATTITUDE = 128

_ALLOWED_GROUPS = {
    (True, False, False),
    (False, True, False),
    (False, False, True),
    (True, True, False),
    (True, True, True),
}


@dataclass(frozen=True, slots=True)
class Rejection:
    """A setpoint the autopilot refuses, with the reason (counted, logged)."""

    reason: str


@dataclass(frozen=True, slots=True)
class OffboardTarget:
    """A decoded offboard setpoint: exactly one of ``setpoint`` / ``attitude``.

    ``yaw_rate_rad_s`` is set when the position target commands a yaw rate
    instead of a yaw; ``time_boot_ms`` is the sender's stamp (the lockstep
    contract: the mocap frame it answers).
    """

    setpoint: Setpoint | None
    attitude: AttitudeCommand | None
    yaw_rate_rad_s: float | None
    time_boot_ms: int


def _group(mask: int, bits: tuple[int, int, int], values: tuple[float, float, float]) -> np.ndarray | Rejection | None:
    ignored = [bool(mask & b) for b in bits]
    if all(ignored):
        return None
    if any(ignored):
        return Rejection("partial axis mask")
    arr = np.array(values, dtype=np.float64)
    if not np.all(np.isfinite(arr)):
        return Rejection("non-finite value")
    return arr


def decode_position_target(msg: Any) -> OffboardTarget | Rejection:
    """Decode SET_POSITION_TARGET_LOCAL_NED (PX4's multicopter subset)."""
    if msg.coordinate_frame != MAV_FRAME_LOCAL_NED:
        return Rejection(f"unsupported frame {msg.coordinate_frame}")
    mask = int(msg.type_mask)
    if mask & MASK_FORCE:
        return Rejection("force setpoints unsupported")
    pos = _group(mask, (MASK_X, MASK_Y, MASK_Z), (msg.x, msg.y, msg.z))
    vel = _group(mask, (MASK_VX, MASK_VY, MASK_VZ), (msg.vx, msg.vy, msg.vz))
    acc = _group(mask, (MASK_AX, MASK_AY, MASK_AZ), (msg.afx, msg.afy, msg.afz))
    for part in (pos, vel, acc):
        if isinstance(part, Rejection):
            return part
    assert not isinstance(pos, Rejection) and not isinstance(vel, Rejection)
    assert not isinstance(acc, Rejection)
    if (pos is not None, vel is not None, acc is not None) not in _ALLOWED_GROUPS:
        return Rejection("unsupported position/velocity/acceleration combination")
    yaw: float | None = None
    yaw_rate: float | None = None
    if not mask & MASK_YAW:
        if not math.isfinite(msg.yaw):
            return Rejection("non-finite yaw")
        yaw = float(msg.yaw)
    elif not mask & MASK_YAW_RATE:
        if not math.isfinite(msg.yaw_rate):
            return Rejection("non-finite yaw rate")
        yaw_rate = float(msg.yaw_rate)
    sp = Setpoint(pos_ned_m=pos, vel_ned_m_s=vel, acc_ned_m_s2=acc, yaw_rad=yaw)
    return OffboardTarget(sp, None, yaw_rate, int(msg.time_boot_ms))


def decode_attitude_target(msg: Any) -> OffboardTarget | Rejection:
    """Decode SET_ATTITUDE_TARGET: quaternion + normalized thrust (body rates ignored)."""
    mask = int(msg.type_mask)
    if mask & ATT_MASK_ATTITUDE:
        return Rejection("body-rate-only attitude targets unsupported")
    if mask & ATT_MASK_THROTTLE:
        return Rejection("attitude target without thrust unsupported")
    if mask & ATT_MASK_THRUST_BODY:
        return Rejection("thrust_body unsupported (use normalized thrust)")
    q = np.array(msg.q, dtype=np.float64)
    thrust = float(msg.thrust)
    if not (np.all(np.isfinite(q)) and math.isfinite(thrust)):
        return Rejection("non-finite attitude target")
    norm = float(np.linalg.norm(q))
    if abs(norm - 1.0) > 1e-2:
        return Rejection(f"quaternion norm {norm:.3f} is not 1")
    if not 0.0 <= thrust <= 1.0:
        return Rejection(f"thrust {thrust:.3f} outside [0, 1]")
    att = AttitudeCommand(q_wxyz=q / norm, thrust_nd=thrust)
    return OffboardTarget(None, att, None, int(msg.time_boot_ms))


class StreamMeter:
    """Arrival times of one stream (setpoints, vision): freshness and rate.

    ``is_streaming(now_s, min_rate_hz)`` is PX4's "setpoints already streaming":
    the newest sample is younger than one period at ``min_rate_hz`` and, once
    two samples exist, the newest interval is shorter than that period.
    """

    def __init__(self, window_s: float = 1.0, max_samples: int = 1024) -> None:
        self._window_s = window_s
        self._times: deque[float] = deque(maxlen=max_samples)
        self.count = 0

    def add(self, t_s: float) -> None:
        """Record one arrival at time ``t_s``."""
        self._times.append(t_s)
        self.count += 1

    @property
    def last_s(self) -> float | None:
        """Time of the newest arrival, or None."""
        return self._times[-1] if self._times else None

    def age_s(self, now_s: float) -> float:
        """Seconds since the newest arrival (inf if none)."""
        return now_s - self._times[-1] if self._times else math.inf

    def rate_hz(self, now_s: float) -> float:
        """Arrivals per second over the trailing window ending at ``now_s``."""
        start = now_s - self._window_s
        n = sum(1 for t in self._times if start < t <= now_s)
        return n / self._window_s

    def is_streaming(self, now_s: float, min_rate_hz: float) -> bool:
        """True when the stream runs faster than ``min_rate_hz`` right now."""
        period_s = 1.0 / min_rate_hz
        if self.age_s(now_s) >= period_s:
            return False
        return len(self._times) < 2 or self._times[-1] - self._times[-2] < period_s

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


_Vec3 = tuple[float, float, float]
_isfinite = math.isfinite


def _group(mask: int, bits: tuple[int, int, int], x: float, y: float, z: float) -> _Vec3 | Rejection | None:
    """One of position / velocity / acceleration: all three axes, none, or a rejection.

    Plain float checks on the three scalars (no numpy array for three numbers):
    the values, the accepted set and the rejections are those of the array form.
    """
    b0, b1, b2 = bits
    i0, i1, i2 = mask & b0, mask & b1, mask & b2
    if i0 and i1 and i2:
        return None
    if i0 or i1 or i2:
        return Rejection("partial axis mask")
    fx, fy, fz = float(x), float(y), float(z)
    if not (_isfinite(fx) and _isfinite(fy) and _isfinite(fz)):
        return Rejection("non-finite value")
    return (fx, fy, fz)


_POS_BITS = (MASK_X, MASK_Y, MASK_Z)
_VEL_BITS = (MASK_VX, MASK_VY, MASK_VZ)
_ACC_BITS = (MASK_AX, MASK_AY, MASK_AZ)


def decode_position_target(msg: Any) -> OffboardTarget | Rejection:
    """Decode SET_POSITION_TARGET_LOCAL_NED (PX4's multicopter subset)."""
    if msg.coordinate_frame != MAV_FRAME_LOCAL_NED:
        return Rejection(f"unsupported frame {msg.coordinate_frame}")
    mask = int(msg.type_mask)
    if mask & MASK_FORCE:
        return Rejection("force setpoints unsupported")
    pos = _group(mask, _POS_BITS, msg.x, msg.y, msg.z)
    if isinstance(pos, Rejection):
        return pos
    vel = _group(mask, _VEL_BITS, msg.vx, msg.vy, msg.vz)
    if isinstance(vel, Rejection):
        return vel
    acc = _group(mask, _ACC_BITS, msg.afx, msg.afy, msg.afz)
    if isinstance(acc, Rejection):
        return acc
    if (pos is not None, vel is not None, acc is not None) not in _ALLOWED_GROUPS:
        return Rejection("unsupported position/velocity/acceleration combination")
    yaw: float | None = None
    yaw_rate: float | None = None
    if not mask & MASK_YAW:
        if not _isfinite(msg.yaw):
            return Rejection("non-finite yaw")
        yaw = float(msg.yaw)
    elif not mask & MASK_YAW_RATE:
        if not _isfinite(msg.yaw_rate):
            return Rejection("non-finite yaw rate")
        yaw_rate = float(msg.yaw_rate)
    sp = Setpoint.from_triples(pos, vel, acc, yaw)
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
        self._is_ordered = True
        """Arrivals added in time order (the simulation clock): :meth:`rate_hz` counts from the newest."""
        self.count = 0

    def add(self, t_s: float) -> None:
        """Record one arrival at time ``t_s``."""
        times = self._times
        if times and t_s < times[-1]:
            self._is_ordered = False
        times.append(t_s)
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
        if not self._is_ordered:
            n = sum(1 for t in self._times if start < t <= now_s)
            return n / self._window_s
        # In time order the window's samples are the newest ones: count back from the end
        # (a window's worth, not the whole history); the same count as the full scan.
        n = 0
        for t in reversed(self._times):
            if t <= start:
                break
            if t <= now_s:
                n += 1
        return n / self._window_s

    def is_streaming(self, now_s: float, min_rate_hz: float) -> bool:
        """True when the stream runs faster than ``min_rate_hz`` right now."""
        period_s = 1.0 / min_rate_hz
        if self.age_s(now_s) >= period_s:
            return False
        return len(self._times) < 2 or self._times[-1] - self._times[-2] < period_s

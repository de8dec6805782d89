"""Setpoint and external-vision senders: validate, encode, ``sendto``; no await.

Shared by the pymavlink link; the type masks come from :mod:`companion.link.modes`
(PX4-accepted combinations only). Every sender returns whether the frame left (False
when the vehicle's address is unknown yet); bad input (NaN, wrong shapes, thrust
outside [0, 1], a non-unit quaternion) raises :class:`ValueError` before anything is
encoded.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

from companion.link import modes
from companion.link.base import Vec

MAV_FRAME_LOCAL_NED = 1
MAV_FRAME_BODY_FRD = 12
MAV_FRAME_LOCAL_FRD = 20
MAV_ESTIMATOR_TYPE_VISION = 1
_NAN = float("nan")
_UNKNOWN_COVARIANCE_21 = [_NAN] + [0.0] * 20
_QUATERNION_NORM_TOL = 1e-2


def _vector(name: str, value: Vec | Sequence[float], size: int) -> tuple[float, ...]:
    try:
        out = tuple(float(v) for v in value)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be {size} numbers, got {value!r}") from exc
    if len(out) != size:
        raise ValueError(f"{name} must have {size} elements, got {len(out)}")
    if not all(math.isfinite(v) for v in out):
        raise ValueError(f"{name} must be finite, got {out}")
    return out


def _quaternion(q_wxyz: Vec | Sequence[float]) -> tuple[float, ...]:
    q = _vector("q_wxyz", q_wxyz, 4)
    norm = math.sqrt(sum(v * v for v in q))
    if abs(norm - 1.0) > _QUATERNION_NORM_TOL:
        raise ValueError(f"q_wxyz must be a unit quaternion, norm is {norm:.4f}")
    return tuple(v / norm for v in q)


def _boot_ms(time_boot_ms: int) -> int:
    value = int(time_boot_ms)
    if not 0 <= value <= 0xFFFFFFFF:
        raise ValueError(f"time_boot_ms must fit uint32, got {time_boot_ms!r}")
    return value


class SetpointEncoder:
    """Encodes setpoints with ``mav`` and hands them to ``send(msg) -> bool``."""

    def __init__(self, mav: Any, send: Callable[[Any], bool]) -> None:
        self._mav = mav
        self._send_msg = send

    def _target(self) -> tuple[int, int]:
        return 1, 1

    def send_position_target_local_ned(
        self,
        time_boot_ms: int,
        pos_ned_m: Vec | Sequence[float] | None = None,
        vel_ned_m_s: Vec | Sequence[float] | None = None,
        acc_ned_m_s2: Vec | Sequence[float] | None = None,
        yaw_rad: float | None = None,
    ) -> bool:
        """SET_POSITION_TARGET_LOCAL_NED (MAV_FRAME_LOCAL_NED) with the fields given.

        Accepted: position; velocity; acceleration; position + velocity; position +
        velocity + acceleration (the last two as feed-forward). ``yaw_rad`` None
        ignores yaw; yaw rate is always ignored.
        """
        mask = modes.position_target_type_mask(
            pos_ned_m is not None,
            vel_ned_m_s is not None,
            acc_ned_m_s2 is not None,
            yaw_rad is not None,
        )
        pos = _vector("pos_ned_m", pos_ned_m, 3) if pos_ned_m is not None else (0.0, 0.0, 0.0)
        vel = _vector("vel_ned_m_s", vel_ned_m_s, 3) if vel_ned_m_s is not None else (0.0, 0.0, 0.0)
        acc = (
            _vector("acc_ned_m_s2", acc_ned_m_s2, 3)
            if acc_ned_m_s2 is not None
            else (0.0, 0.0, 0.0)
        )
        yaw = 0.0
        if yaw_rad is not None:
            yaw = float(yaw_rad)
            if not math.isfinite(yaw):
                raise ValueError(f"yaw_rad must be finite, got {yaw_rad!r}")
        msg = self._mav.set_position_target_local_ned_encode(
            _boot_ms(time_boot_ms),
            *self._target(),
            MAV_FRAME_LOCAL_NED,
            mask,
            *pos,
            *vel,
            *acc,
            yaw,
            0.0,
        )
        return self._send_msg(msg)

    def send_attitude_target(
        self,
        time_boot_ms: int,
        q_wxyz: Vec | Sequence[float] | None,
        thrust_nd: float,
        body_rates: Vec | Sequence[float] | None = None,
    ) -> bool:
        """SET_ATTITUDE_TARGET: quaternion and/or body rates (rad/s) with thrust in [0, 1]."""
        mask = modes.attitude_target_type_mask(q_wxyz is not None, body_rates is not None)
        q = _quaternion(q_wxyz) if q_wxyz is not None else (1.0, 0.0, 0.0, 0.0)
        rates = _vector("body_rates", body_rates, 3) if body_rates is not None else (0.0, 0.0, 0.0)
        thrust = float(thrust_nd)
        if not (math.isfinite(thrust) and 0.0 <= thrust <= 1.0):
            raise ValueError(f"thrust_nd must be in [0, 1], got {thrust_nd!r}")
        msg = self._mav.set_attitude_target_encode(
            _boot_ms(time_boot_ms), *self._target(), mask, list(q), *rates, thrust
        )
        return self._send_msg(msg)

    def send_vision_position_estimate(
        self, usec: int, pos_ned_m: Vec | Sequence[float], rpy_rad: Vec | Sequence[float]
    ) -> bool:
        """VISION_POSITION_ESTIMATE (covariance unknown: NaN first element)."""
        pos = _vector("pos_ned_m", pos_ned_m, 3)
        rpy = _vector("rpy_rad", rpy_rad, 3)
        msg = self._mav.vision_position_estimate_encode(
            int(usec), *pos, *rpy, _UNKNOWN_COVARIANCE_21, 0
        )
        return self._send_msg(msg)

    def send_odometry(
        self,
        usec: int,
        pos_ned_m: Vec | Sequence[float],
        q_wxyz: Vec | Sequence[float],
        vel_ned_m_s: Vec | Sequence[float] | None = None,
        reset_counter: int = 0,
    ) -> bool:
        """ODOMETRY in MAV_FRAME_LOCAL_FRD, as PX4 EKF2 takes external vision.

        Without a velocity the child frame is MAV_FRAME_BODY_FRD and the velocity NaN
        (unknown); a given velocity is in the local frame (child MAV_FRAME_LOCAL_FRD).
        Estimator type VISION (PX4 routes MOCAP-typed odometry away from EKF2).
        """
        pos = _vector("pos_ned_m", pos_ned_m, 3)
        q = _quaternion(q_wxyz)
        if vel_ned_m_s is None:
            vel: tuple[float, ...] = (_NAN, _NAN, _NAN)
            child = MAV_FRAME_BODY_FRD
        else:
            vel = _vector("vel_ned_m_s", vel_ned_m_s, 3)
            child = MAV_FRAME_LOCAL_FRD
        msg = self._mav.odometry_encode(
            int(usec),
            MAV_FRAME_LOCAL_FRD,
            child,
            *pos,
            list(q),
            *vel,
            _NAN,
            _NAN,
            _NAN,
            _UNKNOWN_COVARIANCE_21,
            _UNKNOWN_COVARIANCE_21,
            int(reset_counter) & 0xFF,
            MAV_ESTIMATOR_TYPE_VISION,
            0,
        )
        return self._send_msg(msg)

"""What the autopilot's own modes fly: takeoff, hold, land, return, and the RC-less modes.

This module owns the setpoints the AUTO modes (and POSCTL / ALTCTL with
centred sticks, the mock having no RC) hand to the cascaded controller. Each
mode latches an anchor when it is entered (position and yaw) and moves a
target along a ramp at PX4's speeds (MPC_TKO_SPEED, MPC_LAND_SPEED,
MPC_XY_CRUISE), so the controller never sees a step larger than its loop can
follow. Pure functions of the anchor, the time in the mode and the parameters.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sitl_mock.control import Setpoint

LAND_RAMP_BELOW_GROUND_M = 0.3
"""How far below the home plane the landing target keeps descending (pushes onto the ground)."""
TAKEOFF_ACCEPT_M = 0.1
"""Takeoff is complete within this altitude error once the climb ramp has ended."""


def yaw_from_q(q_wxyz: np.ndarray) -> float:
    """Yaw [rad] (ZYX Euler, NED) of a unit quaternion ``(w, x, y, z)``."""
    w, x, y, z = (float(v) for v in q_wxyz)
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


@dataclass(frozen=True, slots=True)
class Anchor:
    """Where and when a mode was entered: position [m, NED], yaw [rad], time [s]."""

    pos_ned_m: np.ndarray
    yaw_rad: float
    t_s: float


def hold_setpoint(anchor: Anchor) -> Setpoint:
    """AUTO.LOITER / POSCTL: hold the anchor position and yaw."""
    return Setpoint(
        pos_ned_m=anchor.pos_ned_m.copy(),
        vel_ned_m_s=np.zeros(3),
        acc_ned_m_s2=None,
        yaw_rad=anchor.yaw_rad,
    )


def altitude_hold_setpoint(anchor: Anchor, z_ned_m: float, z_gain_1_s: float, vz_max_m_s: float) -> Setpoint:
    """ALTCTL with centred sticks: no horizontal velocity, hold the anchor altitude."""
    vz = float(np.clip(z_gain_1_s * (anchor.pos_ned_m[2] - z_ned_m), -vz_max_m_s, vz_max_m_s))
    return Setpoint(pos_ned_m=None, vel_ned_m_s=np.array([0.0, 0.0, vz]), acc_ned_m_s2=None, yaw_rad=anchor.yaw_rad)


def takeoff_setpoint(anchor: Anchor, target_z_ned_m: float, speed_m_s: float, t_s: float) -> Setpoint:
    """AUTO.TAKEOFF: climb over the anchor at ``speed_m_s`` to ``target_z_ned_m``."""
    climbed_m = speed_m_s * max(0.0, t_s - anchor.t_s)
    z = max(target_z_ned_m, float(anchor.pos_ned_m[2]) - climbed_m)
    vz = -speed_m_s if z > target_z_ned_m else 0.0
    pos = np.array([anchor.pos_ned_m[0], anchor.pos_ned_m[1], z])
    return Setpoint(pos_ned_m=pos, vel_ned_m_s=np.array([0.0, 0.0, vz]), acc_ned_m_s2=None, yaw_rad=anchor.yaw_rad)


def takeoff_done(anchor: Anchor, target_z_ned_m: float, z_ned_m: float, speed_m_s: float, t_s: float) -> bool:
    """True once the ramp has reached the target and the vehicle is within TAKEOFF_ACCEPT_M of it."""
    ramp_done = float(anchor.pos_ned_m[2]) - speed_m_s * (t_s - anchor.t_s) <= target_z_ned_m
    return ramp_done and abs(z_ned_m - target_z_ned_m) < TAKEOFF_ACCEPT_M


def land_setpoint(anchor: Anchor, ground_z_ned_m: float, speed_m_s: float, t_s: float) -> Setpoint:
    """AUTO.LAND: hold the anchor's north/east, descend at ``speed_m_s`` until on the ground."""
    floor = ground_z_ned_m + LAND_RAMP_BELOW_GROUND_M
    z = min(floor, float(anchor.pos_ned_m[2]) + speed_m_s * max(0.0, t_s - anchor.t_s))
    vz = speed_m_s if z < floor else 0.0
    pos = np.array([anchor.pos_ned_m[0], anchor.pos_ned_m[1], z])
    return Setpoint(pos_ned_m=pos, vel_ned_m_s=np.array([0.0, 0.0, vz]), acc_ned_m_s2=None, yaw_rad=anchor.yaw_rad)


def rtl_setpoint(anchor: Anchor, home_ned_m: np.ndarray, return_alt_m: float, speed_m_s: float, t_s: float) -> Setpoint:
    """AUTO.RTL: at max(current, RTL_RETURN_ALT) altitude, fly straight to above home."""
    z = min(float(anchor.pos_ned_m[2]), float(home_ned_m[2]) - return_alt_m)
    start = np.array([anchor.pos_ned_m[0], anchor.pos_ned_m[1], z])
    goal = np.array([home_ned_m[0], home_ned_m[1], z])
    dist_m = float(np.linalg.norm(goal - start))
    travelled_m = speed_m_s * max(0.0, t_s - anchor.t_s)
    if dist_m <= travelled_m or dist_m < 1e-9:
        return Setpoint(pos_ned_m=goal, vel_ned_m_s=np.zeros(3), acc_ned_m_s2=None, yaw_rad=anchor.yaw_rad)
    direction = (goal - start) / dist_m
    pos = start + direction * travelled_m
    return Setpoint(pos_ned_m=pos, vel_ned_m_s=direction * speed_m_s, acc_ned_m_s2=None, yaw_rad=anchor.yaw_rad)


def rtl_arrived(home_ned_m: np.ndarray, pos_ned_m: np.ndarray, vel_ned_m_s: np.ndarray) -> bool:
    """True within 0.3 m (horizontally) of home and slower than 0.3 m/s."""
    return bool(
        np.linalg.norm(pos_ned_m[:2] - home_ned_m[:2]) < 0.3 and np.linalg.norm(vel_ned_m_s) < 0.3
    )

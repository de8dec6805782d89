"""Setpoint generation: pure functions from commands and estimates to MAVLink setpoints.

Two modes (``policy.mode``):

* ``trajectory``: SET_POSITION_TARGET_LOCAL_NED with a consistent position,
  velocity and acceleration. A :class:`Reference` (position and velocity, NED)
  is integrated exactly under a piecewise-constant acceleration, so the three
  fields always agree; during the swing the acceleration is the policy's
  command along the swing axis (``a = g u_nd``, or for a force-action policy the
  driver-load model's ``x''`` under ``F = m g u_nd`` at the current swing state,
  equations ``eq:qq1``/``eq:qq2``) and the reference holds the other axes.
* ``attitude``: SET_ATTITUDE_TARGET, the thrust vector ``F e_a + (M + m)(a_hold
  - g e_z)`` (the horizontal force plus hover, a PD hold on the other axes) as a
  quaternion and a normalized thrust.

Every setpoint passes :func:`limit_tilt_accel` (trajectory: horizontal acceleration
at most ``g tan(tilt_max)``; attitude: the thrust direction within ``tilt_max``
of vertical) and :func:`clamp_to_geofence` (position inside the fence minus a
margin, no velocity or acceleration pushing outwards at the boundary) before it
leaves. :func:`hold_setpoint` is the explicit hold the supervisor commands on
stale inputs and breaches: a position-only target, which the autopilot holds and
which keeps its offboard-loss failsafe meaningful (the stream stops if the
companion stops).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from policies.models import G_M_S2

Array = NDArray[np.float64]
E_Z = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True, slots=True)
class PositionTarget:
    """SET_POSITION_TARGET_LOCAL_NED content. ``None`` fields are ignored (type_mask)."""

    pos_ned_m: Array | None
    vel_ned_m_s: Array | None
    acc_ned_m_s2: Array | None
    yaw_rad: float
    is_hold: bool = False


@dataclass(frozen=True, slots=True)
class AttitudeTarget:
    """SET_ATTITUDE_TARGET content: body FRD to NED attitude and thrust in [0, 1]."""

    q_wxyz: Array
    thrust_nd: float


Setpoint = PositionTarget | AttitudeTarget


@dataclass(frozen=True, slots=True)
class Reference:
    """The trajectory the autopilot is asked to follow, at time ``t_s``."""

    pos_ned_m: Array
    vel_ned_m_s: Array
    t_s: float


@dataclass(frozen=True, slots=True)
class Limits:
    """Safety limits applied to every setpoint."""

    fence_min_ned_m: Array
    fence_max_ned_m: Array
    margin_m: float
    tilt_max_rad: float
    g_m_s2: float = G_M_S2


@dataclass(frozen=True, slots=True)
class TransferGains:
    """Second-order reference towards a point, with optional swing damping."""

    omega_rad_s: float = 1.6
    """Natural frequency of the reference's approach."""
    zeta: float = 1.0
    """Its damping ratio."""
    max_speed_m_s: float = 1.0
    max_acc_m_s2: float = 2.0
    swing_damping: float = 0.5
    """Damping ratio added to the pendulum (``a = -2 zeta omega_l l theta'``); 0 = none."""
    omega_per_swing: float = 0.35
    """With swing damping, the natural frequency is at most this fraction of the pendulum's
    ``sqrt(g/l)``: a reference that pulls back near the pendulum's own frequency cancels
    the damping (at 2 m and 1.6 rad/s the swing decayed with a damping ratio of 0.03, not
    0.5). The same fraction for every l keeps the manoeuvre homogeneous."""


def transfer_gains_for(gains: TransferGains, cable_length_m: float, g_m_s2: float = G_M_S2) -> TransferGains:
    """``gains`` with the natural frequency capped at ``omega_per_swing * sqrt(g/l)``."""
    if gains.swing_damping <= 0.0 or not (math.isfinite(cable_length_m) and cable_length_m > 0.0):
        return gains
    cap = gains.omega_per_swing * math.sqrt(g_m_s2 / cable_length_m)
    return gains if gains.omega_rad_s <= cap else replace(gains, omega_rad_s=cap)


# --------------------------------------------------------------------------- reference


def reference_step(ref: Reference, acc_ned_m_s2: Array, t_s: float) -> Reference:
    """Integrate the reference exactly to ``t_s`` under the constant acceleration."""
    dt = t_s - ref.t_s
    if not dt > 0.0:
        return Reference(ref.pos_ned_m, ref.vel_ned_m_s, t_s)
    pos = ref.pos_ned_m + ref.vel_ned_m_s * dt + 0.5 * acc_ned_m_s2 * dt * dt
    return Reference(pos, ref.vel_ned_m_s + acc_ned_m_s2 * dt, t_s)


def driver_load_accel(
    force_n: float,
    theta_rad: float,
    theta_rate_rad_s: float,
    M_kg: float,
    m_kg: float,
    l_m: float,
    g_m_s2: float = G_M_S2,
) -> float:
    """Drone acceleration ``x''`` of ``eq:qq1``/``eq:qq2`` under the horizontal force ``F``.

    ``x'' = (F - m l sin(theta) theta'^2 - m g sin(theta) cos(theta)) / (M + m sin^2 theta)``,
    the same solution :func:`policies.models.driver_load_rhs` integrates.
    """
    s, c = math.sin(theta_rad), math.cos(theta_rad)
    return (force_n - m_kg * l_m * s * theta_rate_rad_s**2 - m_kg * g_m_s2 * s * c) / (
        M_kg + m_kg * s * s
    )


def swing_damping_accel(
    swing_rate_rad_s: Array,
    axis_ned: Array,
    cable_length_m: float,
    damping: float,
    g_m_s2: float = G_M_S2,
) -> Array:
    """Horizontal acceleration that adds ``damping`` to both swing axes.

    From ``eq:qq2`` linearized, ``theta'' = (a - g theta)/l``: ``a = -2 zeta
    sqrt(g l) theta'`` gives ``theta'' + 2 zeta omega theta' + omega^2 theta = 0``
    with ``omega = sqrt(g/l)``. Along ``e_a`` for theta_along, ``e_c`` for theta_across.
    """
    k = -2.0 * damping * math.sqrt(g_m_s2 * cable_length_m)
    e_c = np.array([-axis_ned[1], axis_ned[0], 0.0])
    out: Array = k * (swing_rate_rad_s[0] * axis_ned + swing_rate_rad_s[1] * e_c)
    return out


def transfer_accel(
    ref: Reference,
    target_ned_m: Array,
    gains: TransferGains,
    damping_accel_ned_m_s2: Array | None = None,
) -> Array:
    """Acceleration of a critically damped reference towards ``target_ned_m``.

    The PD term is limited so that the approach speed stays below ``max_speed_m_s``
    (a velocity-limited second-order reference) and the total below ``max_acc_m_s2``.
    """
    w, z = gains.omega_rad_s, gains.zeta
    err = target_ned_m - ref.pos_ned_m
    # desired velocity towards the target, speed-limited, then a velocity loop
    v_des = (w / (2.0 * z)) * err
    speed = float(np.linalg.norm(v_des))
    if speed > gains.max_speed_m_s:
        v_des *= gains.max_speed_m_s / speed
    acc = 2.0 * z * w * (v_des - ref.vel_ned_m_s)
    if damping_accel_ned_m_s2 is not None:
        acc = acc + damping_accel_ned_m_s2
    norm = float(np.linalg.norm(acc))
    if norm > gains.max_acc_m_s2:
        acc *= gains.max_acc_m_s2 / norm
    return acc


def swing_reference_accel(
    accel_along_m_s2: float,
    axis_ned: Array,
    ref: Reference,
    hold_ned_m: Array,
    omega_rad_s: float = 2.0,
) -> Array:
    """Reference acceleration during the swing: the command along ``e_a``, a hold across and vertically.

    The hold is a critically damped pull of the reference back to ``hold_ned_m``
    on the axes orthogonal to ``e_a`` (zero while the reference is on them).
    """
    along = accel_along_m_s2 * axis_ned
    err = hold_ned_m - ref.pos_ned_m
    err_perp = err - float(np.dot(err, axis_ned)) * axis_ned
    vel_perp = ref.vel_ned_m_s - float(np.dot(ref.vel_ned_m_s, axis_ned)) * axis_ned
    return along + omega_rad_s**2 * err_perp - 2.0 * omega_rad_s * vel_perp


# --------------------------------------------------------------------------- setpoints


def hold_setpoint(pos_ned_m: Array, yaw_rad: float, limits: Limits) -> PositionTarget:
    """Explicit position hold (position only), inside the geofence."""
    lo = limits.fence_min_ned_m + limits.margin_m
    hi = limits.fence_max_ned_m - limits.margin_m
    return PositionTarget(np.clip(pos_ned_m, lo, hi), None, None, yaw_rad, is_hold=True)


def trajectory_setpoint(ref: Reference, acc_ned_m_s2: Array, yaw_rad: float) -> PositionTarget:
    """Position + velocity + acceleration of the reference (not yet limited)."""
    return PositionTarget(
        ref.pos_ned_m.copy(),
        ref.vel_ned_m_s.copy(),
        np.asarray(acc_ned_m_s2, dtype=np.float64),
        yaw_rad,
    )


def limit_tilt_accel(acc_ned_m_s2: Array, limits: Limits) -> Array:
    """Scale the horizontal acceleration to at most ``(g - a_z) tan(tilt_max)``."""
    acc = np.array(acc_ned_m_s2, dtype=np.float64)
    vertical = max(limits.g_m_s2 - acc[2], 0.1 * limits.g_m_s2)
    h_max = vertical * math.tan(limits.tilt_max_rad)
    h = math.hypot(acc[0], acc[1])
    if h > h_max:
        acc[0:2] *= h_max / h
    return acc


def clamp_to_geofence(sp: PositionTarget, limits: Limits) -> PositionTarget:
    """Position inside the fence minus the margin; at a clamped face, no outward vel/acc."""
    if sp.pos_ned_m is None:
        return sp
    lo = limits.fence_min_ned_m + limits.margin_m
    hi = limits.fence_max_ned_m - limits.margin_m
    p = sp.pos_ned_m
    if lo[0] < p[0] < hi[0] and lo[1] < p[1] < hi[1] and lo[2] < p[2] < hi[2]:
        return sp  # strictly inside: nothing to clamp
    pos = np.clip(sp.pos_ned_m, lo, hi)
    vel = None if sp.vel_ned_m_s is None else sp.vel_ned_m_s.copy()
    acc = None if sp.acc_ned_m_s2 is None else sp.acc_ned_m_s2.copy()
    at_lo = sp.pos_ned_m <= lo
    at_hi = sp.pos_ned_m >= hi
    for arr in (vel, acc):
        if arr is not None:
            arr[at_lo & (arr < 0)] = 0.0
            arr[at_hi & (arr > 0)] = 0.0
    return PositionTarget(pos, vel, acc, sp.yaw_rad, sp.is_hold)


def limit_position_target(sp: PositionTarget, limits: Limits) -> PositionTarget:
    """The geofence clamp, then the tilt limit on the acceleration: what may leave."""
    sp = clamp_to_geofence(sp, limits)
    if sp.acc_ned_m_s2 is None:
        return sp
    acc = limit_tilt_accel(sp.acc_ned_m_s2, limits)
    return PositionTarget(sp.pos_ned_m, sp.vel_ned_m_s, acc, sp.yaw_rad, sp.is_hold)


def thrust_to_attitude(thrust_ned_n: Array, yaw_rad: float) -> Array:
    """Quaternion (w, x, y, z) whose body -z axis points along ``thrust_ned_n`` at heading ``yaw_rad``."""
    f = np.asarray(thrust_ned_n, dtype=np.float64)
    z_b = -f / float(np.linalg.norm(f))
    x_c = np.array([math.cos(yaw_rad), math.sin(yaw_rad), 0.0])
    y_b = np.cross(z_b, x_c)
    y_b /= float(np.linalg.norm(y_b))
    x_b = np.cross(y_b, z_b)
    return rot_to_quat(np.column_stack([x_b, y_b, z_b]))


def rot_to_quat(r: Array) -> Array:
    """Unit quaternion (w, x, y, z), w >= 0, of a rotation matrix (Shepperd's method)."""
    tr = float(r[0, 0] + r[1, 1] + r[2, 2])
    if tr > 0.0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q = np.array(
            [0.25 * s, (r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s]
        )
    elif r[0, 0] > r[1, 1] and r[0, 0] > r[2, 2]:
        s = 2.0 * math.sqrt(1.0 + r[0, 0] - r[1, 1] - r[2, 2])
        q = np.array(
            [(r[2, 1] - r[1, 2]) / s, 0.25 * s, (r[0, 1] + r[1, 0]) / s, (r[0, 2] + r[2, 0]) / s]
        )
    elif r[1, 1] > r[2, 2]:
        s = 2.0 * math.sqrt(1.0 + r[1, 1] - r[0, 0] - r[2, 2])
        q = np.array(
            [(r[0, 2] - r[2, 0]) / s, (r[0, 1] + r[1, 0]) / s, 0.25 * s, (r[1, 2] + r[2, 1]) / s]
        )
    else:
        s = 2.0 * math.sqrt(1.0 + r[2, 2] - r[0, 0] - r[1, 1])
        q = np.array(
            [(r[1, 0] - r[0, 1]) / s, (r[0, 2] + r[2, 0]) / s, (r[1, 2] + r[2, 1]) / s, 0.25 * s]
        )
    q /= float(np.linalg.norm(q))
    return -q if q[0] < 0 else q


@dataclass(frozen=True, slots=True)
class AttitudeParams:
    """Masses and gains of the attitude mode."""

    M_kg: float
    m_kg: float
    hover_thrust_nd: float
    hold_omega_rad_s: float = 2.0
    g_m_s2: float = G_M_S2


def attitude_setpoint(
    horizontal_force_along_n: float,
    axis_ned: Array,
    ref: Reference,
    drone_pos_ned_m: Array,
    drone_vel_ned_m_s: Array,
    yaw_rad: float,
    params: AttitudeParams,
    limits: Limits,
) -> AttitudeTarget:
    """Thrust vector ``F e_a + (M + m)(a_hold - g e_z)``, tilt-limited, as attitude + thrust.

    ``a_hold`` is a critically damped PD to the reference on the axes orthogonal
    to ``e_a`` (across and vertical); along ``e_a`` the policy's force acts alone.
    The normalized thrust scales the hover value: ``hover_thrust_nd |f| / ((M + m) g)``.
    """
    w = params.hold_omega_rad_s
    mass = params.M_kg + params.m_kg
    err = ref.pos_ned_m - drone_pos_ned_m
    derr = ref.vel_ned_m_s - drone_vel_ned_m_s
    a_hold = w * w * err + 2.0 * w * derr
    a_hold -= float(np.dot(a_hold, axis_ned)) * axis_ned
    f = horizontal_force_along_n * axis_ned + mass * (a_hold - params.g_m_s2 * E_Z)
    f[2] = min(f[2], -0.1 * mass * params.g_m_s2)  # thrust always has an upward part
    h_max = -f[2] * math.tan(limits.tilt_max_rad)
    h = math.hypot(f[0], f[1])
    if h > h_max:
        f[0:2] *= h_max / h
    thrust_nd = params.hover_thrust_nd * float(np.linalg.norm(f)) / (mass * params.g_m_s2)
    return AttitudeTarget(thrust_to_attitude(f, yaw_rad), min(max(thrust_nd, 0.0), 1.0))


def geofence_breached(pos_ned_m: Array, limits: Limits) -> bool:
    """The drone is outside the fence (NaN counts as outside)."""
    p = np.asarray(pos_ned_m)
    return not bool(np.all((p >= limits.fence_min_ned_m) & (p <= limits.fence_max_ned_m)))

"""Quaternion and frame helpers on plain float tuples (the physics' inner loop).

Conventions: a quaternion is ``(w, x, y, z)`` (Hamilton, scalar first) and
rotates body FRD vectors into the world's local NED frame, as MAVLink's
ATTITUDE_QUATERNION and SET_ATTITUDE_TARGET do. The functions work on tuples
of Python floats rather than numpy arrays: for 3- and 4-vectors a float
expression is about ten times faster than a numpy call, and the physics runs
them at every sub-step. Numpy-facing wrappers sit at the bottom.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

Quat = tuple[float, float, float, float]
Vec3 = tuple[float, float, float]

IDENTITY_Q: Quat = (1.0, 0.0, 0.0, 0.0)


def q_mul(a: Quat, b: Quat) -> Quat:
    """Hamilton product ``a * b`` (apply ``b`` first, then ``a``)."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )


def q_conj(q: Quat) -> Quat:
    """Conjugate (the inverse of a unit quaternion)."""
    return (q[0], -q[1], -q[2], -q[3])


def q_normalize(q: Quat) -> Quat:
    """Unit quaternion with a non-negative scalar part; raises ValueError on a zero or non-finite one."""
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    if not (n > 1e-12 and math.isfinite(n)):
        raise ValueError(f"quaternion {q} cannot be normalized")
    s = 1.0 / n if q[0] >= 0.0 else -1.0 / n
    return (q[0] * s, q[1] * s, q[2] * s, q[3] * s)


def q_body_z_ned(q: Quat) -> Vec3:
    """The body z axis (down through the belly) expressed in NED: third column of R(q)."""
    w, x, y, z = q
    return (2.0 * (x * z + w * y), 2.0 * (y * z - w * x), 1.0 - 2.0 * (x * x + y * y))


def q_rotate(q: Quat, v: Vec3) -> Vec3:
    """Rotate the body vector ``v`` into NED: ``R(q) v``."""
    w, x, y, z = q
    vx, vy, vz = v
    # t = 2 q_vec x v; v' = v + w t + q_vec x t
    tx = 2.0 * (y * vz - z * vy)
    ty = 2.0 * (z * vx - x * vz)
    tz = 2.0 * (x * vy - y * vx)
    return (
        vx + w * tx + (y * tz - z * ty),
        vy + w * ty + (z * tx - x * tz),
        vz + w * tz + (x * ty - y * tx),
    )


def q_from_axis_angle(axis: Vec3, angle_rad: float) -> Quat:
    """Rotation of ``angle_rad`` about the unit vector ``axis``."""
    h = 0.5 * angle_rad
    s = math.sin(h)
    return (math.cos(h), axis[0] * s, axis[1] * s, axis[2] * s)


def q_from_euler(roll_rad: float, pitch_rad: float, yaw_rad: float) -> Quat:
    """ZYX (yaw, pitch, roll) Euler angles to a quaternion, the aerospace convention."""
    cr, sr = math.cos(0.5 * roll_rad), math.sin(0.5 * roll_rad)
    cp, sp = math.cos(0.5 * pitch_rad), math.sin(0.5 * pitch_rad)
    cy, sy = math.cos(0.5 * yaw_rad), math.sin(0.5 * yaw_rad)
    return (
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    )


def q_to_euler(q: Quat) -> Vec3:
    """Quaternion to ZYX Euler angles ``(roll, pitch, yaw)`` in radians."""
    w, x, y, z = q
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    sp = max(-1.0, min(1.0, 2.0 * (w * y - z * x)))
    pitch = math.asin(sp)
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return (roll, pitch, yaw)


def q_yaw(q: Quat) -> float:
    """Heading (ZYX yaw) of ``q`` in radians."""
    w, x, y, z = q
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def q_slerp(a: Quat, b: Quat, frac: float) -> Quat:
    """Spherical interpolation from ``a`` (frac 0) to ``b`` (frac 1) along the short arc.

    ``slerp(q, q_cmd, 1 - exp(-h/tau))`` is the exact step of the first-order
    attitude lag ``omega = log(q^-1 q_cmd) / tau`` held over ``h``.
    """
    bw, bx, by, bz = b
    d = a[0] * bw + a[1] * bx + a[2] * by + a[3] * bz
    if d < 0.0:
        bw, bx, by, bz, d = -bw, -bx, -by, -bz, -d
    if d > 1.0 - 1e-12:  # (nearly) equal: sin(theta) ~ 0, a normalized lerp is exact enough
        q = (
            a[0] + frac * (bw - a[0]),
            a[1] + frac * (bx - a[1]),
            a[2] + frac * (by - a[2]),
            a[3] + frac * (bz - a[3]),
        )
        return q_normalize(q)
    theta = math.acos(d)
    s = math.sin(theta)
    wa = math.sin((1.0 - frac) * theta) / s
    wb = math.sin(frac * theta) / s
    return (
        wa * a[0] + wb * bw,
        wa * a[1] + wb * bx,
        wa * a[2] + wb * by,
        wa * a[3] + wb * bz,
    )


def q_tilt_rad(q: Quat) -> float:
    """Angle between the body z axis and the world's down axis."""
    return math.acos(max(-1.0, min(1.0, q_body_z_ned(q)[2])))


def q_limit_tilt(q: Quat, max_tilt_rad: float) -> Quat:
    """Return ``q`` with its tilt reduced to ``max_tilt_rad``, heading kept.

    ``q`` is split into a tilt about a horizontal axis (the shortest rotation
    taking down to the body z axis) after a yaw about down; the tilt angle is
    clipped and the two are recombined.
    """
    bz = q_body_z_ned(q)
    tilt = math.acos(max(-1.0, min(1.0, bz[2])))
    if tilt <= max_tilt_rad:
        return q
    # axis = e_z x b_z, horizontal
    ax, ay = -bz[1], bz[0]
    n = math.hypot(ax, ay)
    if n < 1e-12:  # upside down: any horizontal axis, keep the heading as computed
        ax, ay, n = 1.0, 0.0, 1.0
    axis = (ax / n, ay / n, 0.0)
    q_tilt = q_from_axis_angle(axis, tilt)
    q_yaw_part = q_mul(q_conj(q_tilt), q)
    return q_normalize(q_mul(q_from_axis_angle(axis, max_tilt_rad), q_yaw_part))


def q_from_body_z_yaw(body_z_ned: Vec3, yaw_rad: float) -> Quat:
    """Attitude whose body z axis is ``body_z_ned`` (unit) and whose heading is ``yaw_rad``.

    The construction of PX4's ``ControlMath::bodyzToAttitude``: body y is
    perpendicular to body z and to the heading direction, body x completes the
    right-handed triad.
    """
    zx, zy, zz = body_z_ned
    # y_c: the heading's perpendicular in the horizontal plane
    ycx, ycy = -math.sin(yaw_rad), math.cos(yaw_rad)
    # body x = y_c x z
    bx = (ycy * zz, -ycx * zz, ycx * zy - ycy * zx)
    nx = math.sqrt(bx[0] ** 2 + bx[1] ** 2 + bx[2] ** 2)
    if nx < 1e-9:  # body z horizontal along the heading's perpendicular: degenerate
        bx = (0.0, 0.0, 1.0)
        nx = 1.0
    bx = (bx[0] / nx, bx[1] / nx, bx[2] / nx)
    # body y = z x x
    by = (zy * bx[2] - zz * bx[1], zz * bx[0] - zx * bx[2], zx * bx[1] - zy * bx[0])
    return q_from_rotation_matrix(
        ((bx[0], by[0], zx), (bx[1], by[1], zy), (bx[2], by[2], zz))
    )


def q_from_rotation_matrix(r: tuple[Vec3, Vec3, Vec3]) -> Quat:
    """Rotation matrix (rows) to a unit quaternion (Shepperd's method)."""
    (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = r
    tr = m00 + m11 + m22
    if tr > 0.0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q = (0.25 * s, (m21 - m12) / s, (m02 - m20) / s, (m10 - m01) / s)
    elif m00 > m11 and m00 > m22:
        s = 2.0 * math.sqrt(1.0 + m00 - m11 - m22)
        q = ((m21 - m12) / s, 0.25 * s, (m01 + m10) / s, (m02 + m20) / s)
    elif m11 > m22:
        s = 2.0 * math.sqrt(1.0 + m11 - m00 - m22)
        q = ((m02 - m20) / s, (m01 + m10) / s, 0.25 * s, (m12 + m21) / s)
    else:
        s = 2.0 * math.sqrt(1.0 + m22 - m00 - m11)
        q = ((m10 - m01) / s, (m02 + m20) / s, (m12 + m21) / s, 0.25 * s)
    return q_normalize(q)


def body_rates_from_quats(q_prev: Quat, q_new: Quat, dt_s: float) -> Vec3:
    """Mean body-frame angular rate (rad/s) that takes ``q_prev`` to ``q_new`` in ``dt_s``."""
    dw, dx, dy, dz = q_mul(q_conj(q_prev), q_new)
    if dw < 0.0:
        dw, dx, dy, dz = -dw, -dx, -dy, -dz
    s = math.sqrt(dx * dx + dy * dy + dz * dz)
    if s < 1e-12:
        return (0.0, 0.0, 0.0)
    angle = 2.0 * math.atan2(s, dw)
    k = angle / (s * dt_s)
    return (dx * k, dy * k, dz * k)


# --------------------------------------------------------------------------- numpy wrappers


def as_quat(q_wxyz: NDArray[np.float64] | tuple[float, ...] | list[float]) -> Quat:
    """A (4,) array-like to a normalized float tuple; ValueError on a bad shape or value."""
    arr = np.asarray(q_wxyz, dtype=np.float64).reshape(-1)
    if arr.shape != (4,):
        raise ValueError(f"a quaternion needs 4 components (w, x, y, z), got shape {arr.shape}")
    return q_normalize((float(arr[0]), float(arr[1]), float(arr[2]), float(arr[3])))


def as_vec3(v: NDArray[np.float64] | tuple[float, ...] | list[float], what: str) -> Vec3:
    """A (3,) array-like to a float tuple (NaN kept); ValueError on a bad shape."""
    arr = np.asarray(v, dtype=np.float64).reshape(-1)
    if arr.shape != (3,):
        raise ValueError(f"{what} needs 3 components, got shape {arr.shape}")
    return (float(arr[0]), float(arr[1]), float(arr[2]))

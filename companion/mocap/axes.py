"""Axis conversion from a mocap system's world frame to the local NED frame.

A conversion is a proper rotation ``R`` (det +1) applied to positions and to the
quaternion's vector part: ``p_ned = R p``, ``q_ned = (w, R v)``. OptiTrack's default
Y-up frame gives ``x_ned = x, y_ned = z, z_ned = -y``; a Z-up frame (x forward, y left,
z up) gives ``x_ned = x, y_ned = -y, z_ned = -z``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

Mat = NDArray[np.float64]

Y_UP_TO_NED = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
Z_UP_TO_NED = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])
NAMED_AXES = {"y_up": Y_UP_TO_NED, "z_up": Z_UP_TO_NED, "ned": np.eye(3)}


def axis_matrix(spec: str | Sequence[Sequence[float]]) -> Mat:
    """The rotation for ``"y_up"``, ``"z_up"``, ``"ned"`` or an explicit 3x3 matrix (rows)."""
    if isinstance(spec, str):
        if spec not in NAMED_AXES:
            raise ValueError(
                f"mocap axes must be one of {sorted(NAMED_AXES)} or a 3x3 matrix, got {spec!r}"
            )
        return NAMED_AXES[spec].copy()
    matrix = np.asarray(spec, dtype=np.float64)
    if matrix.shape != (3, 3) or not np.all(np.isfinite(matrix)):
        raise ValueError(f"mocap axes matrix must be 3x3 and finite, got shape {matrix.shape}")
    if not np.allclose(matrix @ matrix.T, np.eye(3), atol=1e-6) or np.linalg.det(matrix) < 0:
        raise ValueError("mocap axes matrix must be a proper rotation (orthonormal, det +1)")
    return matrix


def position_to_ned(rotation: Mat, pos_m: Sequence[float] | Mat) -> Mat:
    """``R p`` for one (3,) or many (n, 3) positions."""
    return np.asarray(pos_m, dtype=np.float64) @ rotation.T


def quaternion_xyzw_to_ned_wxyz(rotation: Mat, q_xyzw: Sequence[float]) -> Mat:
    """NatNet's (qx, qy, qz, qw) to a unit NED quaternion (w, x, y, z) with ``R`` on the vector part."""
    qx, qy, qz, qw = (float(v) for v in q_xyzw)
    vec = rotation @ np.array((qx, qy, qz))
    q = np.array((qw, vec[0], vec[1], vec[2]))
    norm = float(np.linalg.norm(q))
    if not np.isfinite(norm) or norm < 1e-9:
        return np.array((1.0, 0.0, 0.0, 0.0))
    if q[0] < 0.0:
        q = -q
    return q / norm


class PoseConverter:
    """The conversion above for one pose, in plain floats (the per-frame hot path).

    ``convert(pos_m, q_xyzw, scale)`` returns ``(pos_ned_m, q_wxyz)`` as tuples, the same
    numbers :func:`position_to_ned` and :func:`quaternion_xyzw_to_ned_wxyz` give.
    """

    __slots__ = ("_r",)

    def __init__(self, rotation: Mat) -> None:
        self._r = tuple(tuple(float(v) for v in row) for row in rotation)

    def convert(
        self, pos_m: Sequence[float], q_xyzw: Sequence[float], scale: float = 1.0
    ) -> tuple[tuple[float, float, float], tuple[float, float, float, float]]:
        (a, b, c), (d, e, f), (g, h, i) = self._r
        x, y, z = pos_m
        pos = (
            scale * (a * x + b * y + c * z),
            scale * (d * x + e * y + f * z),
            scale * (g * x + h * y + i * z),
        )
        qx, qy, qz, qw = q_xyzw
        vx, vy, vz = a * qx + b * qy + c * qz, d * qx + e * qy + f * qz, g * qx + h * qy + i * qz
        norm = math.sqrt(qw * qw + vx * vx + vy * vy + vz * vz)
        if not math.isfinite(norm) or norm < 1e-9:
            return pos, (1.0, 0.0, 0.0, 0.0)
        k = (-1.0 if qw < 0.0 else 1.0) / norm
        return pos, (k * qw, k * vx, k * vy, k * vz)

"""Axis conversion from a mocap system's world frame to the local NED frame.

A conversion is a proper rotation ``R`` (det +1) applied to positions and to the
quaternion's vector part: ``p_ned = R p``, ``q_ned = (w, R v)``. OptiTrack's default
Y-up frame gives ``x_ned = x, y_ned = z, z_ned = -y``; a Z-up frame (x forward, y left,
z up) gives ``x_ned = x, y_ned = -y, z_ned = -z``.
"""

from __future__ import annotations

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
            raise ValueError(f"mocap axes must be one of {sorted(NAMED_AXES)} or a 3x3 matrix, got {spec!r}")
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

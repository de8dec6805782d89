"""Shared helpers for the companion's tests: estimates and supervisor parameters built by hand."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pytest

from companion.estimation import Estimate
from companion.supervisor import SupervisorParams, ValidityRange


def make_estimate(
    t_s: float = 0.0,
    pos: Sequence[float] = (0.0, 0.0, -1.5),
    vel: Sequence[float] = (0.0, 0.0, 0.0),
    swing: Sequence[float] = (0.0, 0.0),
    swing_rate: Sequence[float] = (0.0, 0.0),
    cable_length_m: float = 0.5,
    cable_valid: bool = True,
    mass_ratio: float = 0.062 / 0.912,
    tilt_rad: float = 0.0,
    stale: int = 0,
    swing_valid: bool = True,
) -> Estimate:
    """An :class:`Estimate` with the given values (hanging load, level drone by default)."""
    p = np.array(pos, dtype=float)
    th = np.array(swing, dtype=float)
    n = np.array([-math.sin(th[0]), -math.sin(th[1]), math.cos(th[0]) * math.cos(th[1])])
    n /= np.linalg.norm(n)
    return Estimate(
        t_s=t_s,
        drone_pos_ned_m=p,
        drone_vel_ned_m_s=np.array(vel, dtype=float),
        drone_valid=stale <= 4,
        drone_vel_valid=stale <= 4,
        drone_q_wxyz=np.array([math.cos(tilt_rad / 2), math.sin(tilt_rad / 2), 0.0, 0.0]),
        tilt_rad=tilt_rad,
        attach_ned_m=p,
        cable_dir_ned=n,
        cable_dir_valid=stale == 0,
        swing_rad=th,
        swing_rate_rad_s=np.array(swing_rate, dtype=float),
        swing_valid=swing_valid,
        cable_length_m=cable_length_m,
        cable_length_sigma_m=0.001,
        cable_length_valid=cable_valid,
        cable_length_geometric_m=cable_length_m,
        cable_length_dynamic_m=math.nan,
        mass_ratio=mass_ratio,
        drone_stale_frames=stale,
        load_stale_frames=stale,
        load_pos_ned_m=p + cable_length_m * n,
    )


def make_supervisor_params(**overrides: object) -> SupervisorParams:
    """Supervisor parameters for the paper's set-up: start at (0, 0, -1.5) for l = 0.5 m."""
    kw: dict[str, object] = {
        "validity": ValidityRange(cable_length_m=(0.2, 2.0), mass_ratio=(0.03, 0.12)),
        "mass_ratio": 0.062 / 0.912,
        "axis_ned": np.array([1.0, 0.0, 0.0]),
        "target_load_ned_m": np.array(
            [0.5 * (1.5 + math.sqrt(0.5)), 0.0, -1.5 + 0.5 * math.sqrt(0.5)]
        ),
        "target_offset_nd": (1.5 + math.sqrt(0.5), math.sqrt(0.5)),
        "fence_min_ned_m": np.array([-3.0, -3.0, -3.0]),
        "fence_max_ned_m": np.array([3.0, 3.0, 0.5]),
        "hold_s": 1.0,
        "settle_dwell_s": 0.2,
        "stale_frames_hold": 10,
        "stale_s_land": 0.5,
    }
    kw.update(overrides)
    return SupervisorParams(**kw)  # type: ignore[arg-type]


@pytest.fixture
def sup_params() -> SupervisorParams:
    """Default supervisor parameters."""
    return make_supervisor_params()

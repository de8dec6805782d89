"""Shared helpers for the companion's tests: estimates and supervisor parameters built by hand."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import pytest

from companion.estimation import Estimate
from companion.supervisor import SupervisorParams, ValidityRange
from policies.artifacts import SCHEMA_VERSION as ARTIFACT_SCHEMA_VERSION
from policies.artifacts import PolicyManifest, save_artifact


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


def make_artifact(
    root: Path,
    name: str = "tiny_accel",
    action_form: str = "acceleration",
    homogeneous: bool = True,
    validity: dict[str, tuple[float, float]] | None = None,
    seed: int = 0,
    hidden: tuple[int, int] = (16, 12),
    action_limit_nd: float = 0.5,
    gain: float = 1.0,
) -> Path:
    """A small random actor saved with the real :func:`policies.artifacts.save_artifact`."""
    obs = (
        ("theta", "theta_rate_nd", "x_nd", "x_rate_nd")
        if homogeneous
        else ("theta", "theta_rate_rad_s", "x_m", "x_rate_m_s", "target_dx_m", "target_dz_m")
    )
    rng = np.random.default_rng(seed)
    n0, n1 = hidden
    layers = {
        "w0": rng.normal(0, 1.0 / math.sqrt(len(obs)), (len(obs), n0)),
        "b0": rng.normal(0, 0.1, n0),
        "w1": rng.normal(0, 1.0 / math.sqrt(n0), (n0, n1)),
        "b1": rng.normal(0, 0.1, n1),
        "w2": gain * rng.normal(0, 1.0 / math.sqrt(n1), (n1, 1)),
        "b2": np.zeros(1),
    }
    manifest = PolicyManifest(
        schema_version=ARTIFACT_SCHEMA_VERSION,
        name=name,
        system="slung-load",
        action_form=action_form,
        homogeneous=homogeneous,
        observation=obs,
        action_limit_nd=action_limit_nd,
        dt_tau=0.02 * math.sqrt(9.81 / 0.5),
        sample_period_s=None if homogeneous else 0.02,
        nominal={"cable_length_m": 0.5, "drone_mass_kg": 0.85, "load_mass_kg": 0.062},
        validity=validity or {"cable_length_m": (0.1, 5.0), "mass_ratio": (0.0, 0.5)},
        task={
            "step_nd": 1.5,
            "target_x_nd": 1.5 + math.sqrt(0.5),
            "target_z_nd": math.sqrt(0.5),
            "episode_tau": 20.0,
        },
        network={
            "hidden": list(hidden),
            "activation": "relu",
            "output": "tanh",
            "weights": "actor.npz",
        },
        training={"command": "tests/companion/conftest.py make_artifact", "seed": seed},
        final_evaluation={},
    )
    return save_artifact(
        root / name, manifest, {k: v.astype(np.float32) for k, v in layers.items()}
    )


# --------------------------------------------------------------------------- a first-swing test policy

FIRST_SWING_PROFILE = (0.3546527860048576, 1.948928351411487, 2.391394265213095)
"""(A, tau_1, tau_2): accelerate at A for tau_1, decelerate at -A tau_1/tau_2 for tau_2 (in g
and normalized time), which stops the drone at D = 1.5. Found by a Nelder-Mead search on the
normalized driver-load with the acceleration input (``driver_load_accel_rhs`` at l = g = 1,
zero-order hold at dt_tau): the load's first swing passes within 1e-8 l of
T = (1.5 + sin 45°, cos 45°), as the load swings 45° ahead while the drone stops."""


def first_swing_policy(
    dt_tau: float = 0.02 * math.sqrt(9.81 / 0.5),
) -> Callable[[np.ndarray], np.ndarray]:
    """A normalized acceleration policy for tests: the open-loop first-swing profile, then a
    damping feedback in z (``u = -2 zeta z2 - kp (z3 - z3_end) - kd z4``).

    Each call is one sample (the runner calls it once per sample period), so the sample
    count is the normalized time: the same profile at any cable length (Theorem 2)."""
    a1, t1, t2 = FIRST_SWING_PROFILE
    a2 = -a1 * t1 / t2
    calls = [0]

    def act(z: np.ndarray) -> np.ndarray:
        tau = calls[0] * dt_tau
        calls[0] += 1
        if tau < t1:
            return np.array([a1])
        if tau < t1 + t2:
            return np.array([a2])
        u = -1.0 * z[1] - 0.3 * (z[2] - 1.5) - 0.8 * z[3]
        return np.array([min(max(u, -0.5), 0.5)])

    return act

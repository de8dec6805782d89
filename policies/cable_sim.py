"""Simulated swings of the 3-D slung load seen by motion capture, for the cable estimators.

The truth is :func:`policies.models.slung_load_accel_rhs` (drone acceleration
as the input, RK4 with sub-steps, the cable re-projected every frame). The
drone flies a gentle horizontal figure while the load swings from an initial
angle; the mocap sees, at ``rate_hz`` with Gaussian noise on every axis, the
drone's body origin and attitude (its body z axis along the thrust, a fixed
yaw; the cable leaves the body ``attach_offset_body_m`` from the origin) and
the load's tracked point, ``marker_offset_m`` above the load's centre along the
cable. Load frames drop out at random and in one long gap; some are outliers
(a ghost marker ``outlier_jump_m`` away). :func:`run_cable_experiment` feeds
both estimators of :mod:`policies.cable` and scores them against their targets.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from policies.cable import (
    CableEstimate,
    DynamicCableConfig,
    DynamicCableEstimator,
    GeometricCableConfig,
    GeometricCableEstimator,
    quat_to_rotmat,
)
from policies.models import (
    G_M_S2,
    SlungLoadParams,
    project_cable,
    rk4_step,
    slung_load_accel_rhs,
)

Array = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class CableSwingConfig:
    """One simulated swing and its mocap."""

    length_m: float = 0.5
    """Cable length, attachment to the load's centre."""
    mocap_noise_m: float = 0.5e-3
    """Gaussian noise std per axis on every tracked position."""
    attitude_noise_rad: float = 1e-3
    rate_hz: float = 250.0
    duration_s: float = 6.0
    swing_angle_rad: float = 0.35
    """Initial angle of the cable from the vertical."""
    drone_acc_amplitude_m_s2: float = 0.5
    """Amplitude of the drone's horizontal back-and-forth."""
    drone_acc_period_s: float = 3.7
    attach_offset_body_m: tuple[float, float, float] = (0.02, -0.01, 0.06)
    marker_offset_m: float = 0.0
    """Tracked point this far above the load's centre along the cable."""
    yaw_rad: float = 0.4
    dropout_prob: float = 0.02
    gap_s: tuple[float, float] = (2.5, 2.8)
    """A long load dropout (the ~300 ms gaps seen in practice)."""
    outlier_prob: float = 0.01
    outlier_jump_m: float = 0.05
    substeps: int = 8

    def __post_init__(self) -> None:
        for name in ("length_m", "rate_hz", "duration_s"):
            v = getattr(self, name)
            if not math.isfinite(v) or v <= 0.0:
                raise ValueError(f"{name} must be a positive finite number, got {v!r}")
        if not math.isfinite(self.mocap_noise_m) or self.mocap_noise_m < 0.0:
            raise ValueError(f"mocap_noise_m must be >= 0, got {self.mocap_noise_m!r}")
        if not 0.0 <= self.marker_offset_m < self.length_m:
            raise ValueError(f"marker_offset_m must be in [0, length_m), got {self.marker_offset_m!r}")

    @property
    def swing_period_s(self) -> float:
        """Small-angle period ``2 pi sqrt(l/g)``."""
        return 2.0 * math.pi * math.sqrt(self.length_m / G_M_S2)


@dataclass(frozen=True, slots=True)
class EstimateTrace:
    """Per-frame outputs of one estimator, arrays (K,)."""

    t_s: Array
    length_m: Array
    sigma_m: Array
    confidence: Array
    is_valid: NDArray[np.bool_]

    def at(self, t_s: float) -> CableEstimate:
        """The estimate of the last frame at or before ``t_s``."""
        k = max(int(np.searchsorted(self.t_s, t_s + 1e-9)) - 1, 0)
        return CableEstimate(float(self.length_m[k]), float(self.sigma_m[k]),
                             float(self.confidence[k]), bool(self.is_valid[k]),
                             float(self.t_s[k]), k + 1)


@dataclass(frozen=True, slots=True)
class ScoreRow:
    """One line of the ``policies rls cable`` table."""

    estimator: str
    reference: str
    t_s: float
    length_m: float
    error_m: float
    sigma_m: float
    confidence: float
    is_valid: bool
    target_m: float
    is_met: bool

    @property
    def error_text(self) -> str:
        """Signed error in mm."""
        return f"{self.error_m * 1e3:+.2f} mm"

    @property
    def target_text(self) -> str:
        """The target as a bound in mm."""
        return f"<= {self.target_m * 1e3:.1f} mm"


@dataclass(frozen=True, slots=True)
class CableExperiment:
    """Traces and scores of both estimators on one simulated swing."""

    geometric: EstimateTrace
    dynamic: EstimateTrace
    rows: tuple[ScoreRow, ...]
    swing_period_s: float
    n_frames: int
    n_dropouts: int
    n_outliers_injected: int
    n_rejected_geometric: int


def _attitude(acc_ned: Array, yaw_rad: float) -> Array:
    """Quaternion wxyz whose body z (down) is along the thrust's reaction, at a fixed yaw."""
    spec = acc_ned - np.array([0.0, 0.0, G_M_S2])
    z_b = -spec / np.linalg.norm(spec)
    x_c = np.array([math.cos(yaw_rad), math.sin(yaw_rad), 0.0])
    y_b = np.cross(z_b, x_c)
    y_b /= np.linalg.norm(y_b)
    x_b = np.cross(y_b, z_b)
    r = np.stack([x_b, y_b, z_b], axis=1)
    w = math.sqrt(max(0.0, 1.0 + r[0, 0] + r[1, 1] + r[2, 2])) / 2.0
    return np.array([w, (r[2, 1] - r[1, 2]) / (4 * w), (r[0, 2] - r[2, 0]) / (4 * w),
                     (r[1, 0] - r[0, 1]) / (4 * w)])


def _small_rotation(q: Array, angle_std: float, rng: np.random.Generator) -> Array:
    if angle_std <= 0.0:
        return q
    v = rng.normal(0.0, angle_std, 3) / 2.0
    dq = np.array([1.0, v[0], v[1], v[2]])
    w0, x0, y0, z0 = q
    w1, x1, y1, z1 = dq
    out = np.array([w0 * w1 - x0 * x1 - y0 * y1 - z0 * z1, w0 * x1 + x0 * w1 + y0 * z1 - z0 * y1,
                    w0 * y1 - x0 * z1 + y0 * w1 + z0 * x1, w0 * z1 + x0 * y1 - y0 * x1 + z0 * w1])
    return np.asarray(out / np.linalg.norm(out), np.float64)


def run_cable_experiment(cfg: CableSwingConfig, rng: np.random.Generator) -> CableExperiment:
    """Simulate the swing, feed both estimators frame by frame, score them.

    Targets: geometric within 2 mm of the attachment-to-tracked-point distance
    after 1 s; dynamic within 2 % of the cable length after one swing period.
    """
    dt = 1.0 / cfg.rate_hz
    n_frames = round(cfg.duration_s * cfg.rate_hz)
    params = SlungLoadParams(l_m=cfg.length_m)
    th = cfg.swing_angle_rad
    n0 = np.array([math.sin(th) * 0.8, math.sin(th) * 0.6, math.cos(th)])
    nd0 = np.cross(n0, np.array([0.0, 0.0, 1.0])) * 0.4 * math.sqrt(G_M_S2 / cfg.length_m) * th
    x = np.concatenate([np.zeros(6), n0, nd0])[None, :]
    geo = GeometricCableEstimator(GeometricCableConfig(attach_offset_body_m=cfg.attach_offset_body_m))
    dyn = DynamicCableEstimator(DynamicCableConfig(attach_offset_body_m=cfg.attach_offset_body_m))
    out = {k: np.empty((n_frames, 4)) for k in ("geo", "dyn")}
    valid = {k: np.zeros(n_frames, dtype=bool) for k in ("geo", "dyn")}
    n_drop = n_out = 0
    sigma = cfg.mocap_noise_m
    offset = np.asarray(cfg.attach_offset_body_m)
    for k in range(n_frames):
        t = k * dt
        w = 2.0 * math.pi / cfg.drone_acc_period_s
        acc = np.array([cfg.drone_acc_amplitude_m_s2 * math.sin(w * t),
                        0.5 * cfg.drone_acc_amplitude_m_s2 * math.sin(0.7 * w * t), 0.0])
        q = _attitude(acc, cfg.yaw_rad)
        attach = x[0, 0:3]
        body_origin = attach - quat_to_rotmat(q) @ offset
        tracked = attach + (cfg.length_m - cfg.marker_offset_m) * x[0, 6:9]
        drone_m = body_origin + rng.normal(0.0, sigma, 3)
        q_m = _small_rotation(q, cfg.attitude_noise_rad, rng)
        load_m: Array | None = tracked + rng.normal(0.0, sigma, 3)
        if cfg.gap_s[0] <= t < cfg.gap_s[1] or rng.random() < cfg.dropout_prob:
            load_m = None
            n_drop += 1
        elif rng.random() < cfg.outlier_prob:
            jump = rng.normal(size=3)
            load_m = tracked + cfg.outlier_jump_m * jump / np.linalg.norm(jump)
            n_out += 1
        for name, est in (("geo", geo.update(t, drone_m, q_m, load_m)),
                          ("dyn", dyn.update(t, drone_m, q_m, load_m))):
            out[name][k] = (est.t_s, est.length_m, est.sigma_m, est.confidence)
            valid[name][k] = est.is_valid
        x = project_cable(rk4_step(slung_load_accel_rhs, x, acc[None, :], dt, params,
                                   cfg.substeps))
    traces = {name: EstimateTrace(out[name][:, 0], out[name][:, 1], out[name][:, 2],
                                  out[name][:, 3], valid[name]) for name in out}
    tracked_ref = cfg.length_m - cfg.marker_offset_m
    rows = []
    period = cfg.swing_period_s
    for name, ref_text, ref, t_check, target in (
        ("geometric", "attach -> tracked point", tracked_ref, 1.0, 2e-3),
        ("geometric", "attach -> tracked point", tracked_ref, cfg.duration_s, 2e-3),
        ("dynamic", "attach -> load centre", cfg.length_m, period, 0.02 * cfg.length_m),
        ("dynamic", "attach -> load centre", cfg.length_m, cfg.duration_s, 0.02 * cfg.length_m),
    ):
        tr = traces["geo" if name == "geometric" else "dyn"]
        e = tr.at(t_check)
        err = e.length_m - ref
        rows.append(ScoreRow(name, ref_text, e.t_s, e.length_m, err, e.sigma_m, e.confidence,
                             e.is_valid, target, bool(abs(err) <= target and e.is_valid)))
    return CableExperiment(
        geometric=traces["geo"], dynamic=traces["dyn"], rows=tuple(rows), swing_period_s=period,
        n_frames=n_frames, n_dropouts=n_drop, n_outliers_injected=n_out,
        n_rejected_geometric=geo.n_rejected,
    )

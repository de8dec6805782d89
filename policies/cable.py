"""Cable length of the slung load from motion capture: geometric and from the swing.

Two estimators with one small contract, ``update(t_s, drone_pos_ned_m,
drone_q_wxyz, load_pos_ned_m | None) -> CableEstimate``, called once per mocap
frame (``None`` when the load was not tracked in that frame):

* :class:`GeometricCableEstimator`: the distance from the cable's attachment
  point (the drone's pose plus a body-frame offset) to the load's tracked
  point, as a robust running estimate: a time window of distances, a median /
  MAD gate that rejects outliers (ghost markers, swaps), the mean of the
  inliers, its standard error as the uncertainty. It measures to the *tracked
  point*: if the markers sit above the load's centre, it is short by that much.
* :class:`DynamicCableEstimator`: the pendulum length from the swing itself,
  for when the load's point is not where its markers are. On the cable
  direction ``n`` (unit, attachment to load) the 3-D model of
  :mod:`policies.models` reads ``n'' = -(I - n n^T)(a - g e_z)/l - |n'|^2 n``,
  linear in ``1/l`` given ``n, n', n''`` and the attachment's acceleration
  ``a``; those come from a quartic least-squares fit over a window of frames
  of a fifth of the current swing period (a Savitzky-Golay differentiator on
  the actual timestamps, so dropouts and jitter are handled; a quartic keeps
  the fit's bias on ``n''`` to order ``(omega h)^4``), with ghost markers
  rejected by distance and by fit residual; an RLS with forgetting
  (:mod:`policies.rls`) fits ``1/l`` on the vector equation projected on its
  regressor. Below ``min_excitation_m_s2`` (hanging still) nothing is updated
  and the estimate is held. In the plane this is equation ``eq:qq2``,
  ``theta'' = (cos theta x'' - g sin theta)/l`` (:func:`planar_swing_regression`).
  An acceleration measured by the autopilot may be passed instead of the
  differentiated one.

Both estimators validate shapes (``ValueError``) and count, rather than raise
on, non-finite or implausible frames (a sensor path must not crash the loop).
The simulated experiment of ``policies rls cable`` is in :mod:`policies.cable_sim`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from policies.models import G_M_S2
from policies.rls import RlsState, rls_init, rls_update
from policies.smallvec import all_finite, norm
from policies.window import RobustWindow, RollingWindow, median

Array = NDArray[np.float64]

_GATE_MIN_SAMPLES = 10
"""Distances the dynamic estimator's outlier gate needs before it fits anything."""


@dataclass(frozen=True, slots=True)
class CableEstimate:
    """A cable-length estimate at time ``t_s``.

    ``length_m`` is NaN until a first estimate exists; ``sigma_m`` is the
    one-sigma statistical uncertainty (inf before any data); ``confidence`` in
    [0, 1] folds sample count, precision and staleness together; ``is_valid``
    says whether to use it at all; ``n_samples`` counts the frames that went in.
    """

    length_m: float
    sigma_m: float
    confidence: float
    is_valid: bool
    t_s: float
    n_samples: int


def quat_to_rotmat(q_wxyz: ArrayLike) -> Array:
    """Rotation matrix (body to NED) of a unit quaternion ``[w, x, y, z]``."""
    w, x, y, z = np.asarray(q_wxyz, dtype=np.float64).tolist()  # floats: numpy scalars cost more per operation
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def attachment_point_ned(
    drone_pos_ned_m: ArrayLike, drone_q_wxyz: ArrayLike, offset_body_m: ArrayLike
) -> Array:
    """``p + R(q) offset``: where the cable leaves the drone, NED metres."""
    p = np.asarray(drone_pos_ned_m, dtype=np.float64)
    return np.asarray(p + quat_to_rotmat(drone_q_wxyz) @ np.asarray(offset_body_m), np.float64)


def planar_swing_regression(
    theta_rad: float, theta_dd_rad_s2: float, x_dd_m_s2: float, g_m_s2: float = G_M_S2
) -> tuple[float, float]:
    """``(phi, y)`` with ``y = phi / l``: equation ``eq:qq2``, ``theta'' = (cos x'' - g sin)/l``."""
    return math.cos(theta_rad) * x_dd_m_s2 - g_m_s2 * math.sin(theta_rad), theta_dd_rad_s2


def slung_swing_regression(
    n: Array, n_dot: Array, n_ddot: Array, acc_ned_m_s2: Array, g_m_s2: float = G_M_S2
) -> tuple[Array, Array]:
    """``(phi, y)`` (3,) each with ``y = phi / l`` for the 3-D cable direction.

    ``phi = -(I - n n^T)(a - g e_z)``, ``y = n'' + |n'|^2 n``; ``n`` unit, NED.
    """
    spec = np.array(acc_ned_m_s2, dtype=np.float64, copy=True)
    spec[2] -= g_m_s2
    phi = -(spec - float(n @ spec) * n)
    y = n_ddot + float(n_dot @ n_dot) * n
    return np.asarray(phi, np.float64), np.asarray(y, np.float64)


def _vec(name: str, value: ArrayLike, size: int) -> Array:
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape != (size,):
        raise ValueError(f"{name} must have shape ({size},), got {arr.shape}")
    return arr


def _unit_quat(q: Array) -> Array | None:
    size = norm(q)
    if not math.isfinite(size) or abs(size - 1.0) > 0.05:
        return None
    return q / size


def _is_outlier(window: RobustWindow, dist: float, k: float, min_samples: int) -> bool:
    """A distance farther than ``k`` robust sigmas from the window's median (once it has
    ``min_samples``; before that everything is accepted and filtered at estimate time)."""
    if len(window) < min_samples:
        return False
    med, spread = window.stats()
    return abs(dist - med) > k * spread


class _FrameCounter:
    """Shared input checking and counters of both estimators."""

    def __init__(self) -> None:
        self.n_frames = 0
        self.n_dropouts = 0
        self.n_rejected = 0
        self._t_last: float | None = None

    def check(
        self, t_s: float, drone_pos: ArrayLike, drone_q: ArrayLike, load_pos: ArrayLike | None
    ) -> tuple[Array, Array, Array] | None:
        """Validate one frame; None (counted) if it carries no usable load observation."""
        p = _vec("drone_pos_ned_m", drone_pos, 3)
        q = _vec("drone_q_wxyz", drone_q, 4)
        load = None if load_pos is None else _vec("load_pos_ned_m", load_pos, 3)
        t = float(t_s)
        self.n_frames += 1
        if not math.isfinite(t) or (self._t_last is not None and t <= self._t_last):
            self.n_rejected += 1  # not finite, or not after the previous frame
            return None
        self._t_last = t
        qn = _unit_quat(q)
        if qn is None or not all_finite(p):
            self.n_rejected += 1
            return None
        if load is None or not all_finite(load):
            self.n_dropouts += 1
            return None
        return p, qn, load


@dataclass(frozen=True, slots=True)
class GeometricCableConfig:
    """Tuning of :class:`GeometricCableEstimator`."""

    attach_offset_body_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Attachment point in the drone's body frame (FRD), from the tracked body origin."""
    window_s: float = 2.0
    """Running window of distances."""
    max_samples: int = 1000
    outlier_k: float = 4.0
    """Reject a distance farther than k robust sigmas from the window's median."""
    min_spread_m: float = 0.5e-3
    """Floor of the robust sigma (noise-free data must not reject everything)."""
    min_samples: int = 25
    """Inliers needed for a valid estimate (0.1 s at 250 Hz)."""
    max_age_s: float = 0.5
    """A valid estimate needs an inlier at most this old."""
    sigma_valid_m: float = 2e-3
    """A valid estimate has at most this uncertainty."""


class GeometricCableEstimator:
    """Robust running distance from the attachment point to the load's tracked point."""

    def __init__(self, config: GeometricCableConfig | None = None) -> None:
        self.config = config or GeometricCableConfig()
        self._frames = _FrameCounter()
        self._t = RollingWindow(maxlen=self.config.max_samples)
        self._d = RobustWindow(self.config.max_samples, self.config.min_spread_m)
        self._n_inliers_total = 0
        self._last = CableEstimate(math.nan, math.inf, 0.0, False, math.nan, 0)

    @property
    def n_dropouts(self) -> int:
        """Frames without a load observation."""
        return self._frames.n_dropouts

    @property
    def n_rejected(self) -> int:
        """Frames rejected as malformed, out of order, or outliers."""
        return self._frames.n_rejected

    def update(
        self,
        t_s: float,
        drone_pos_ned_m: ArrayLike,
        drone_q_wxyz: ArrayLike,
        load_pos_ned_m: ArrayLike | None,
    ) -> CableEstimate:
        """Take one mocap frame and return the current estimate."""
        frame = self._frames.check(t_s, drone_pos_ned_m, drone_q_wxyz, load_pos_ned_m)
        t = float(t_s)
        if frame is not None:
            p, q, load = frame
            attach = attachment_point_ned(p, q, self.config.attach_offset_body_m)
            dist = norm(load - attach)  # inf only when the coordinates overflow: rejected
            if not math.isfinite(dist) or _is_outlier(self._d, dist, self.config.outlier_k, self.config.min_samples):
                self._frames.n_rejected += 1
            else:
                self._t.append(t)
                self._d.append(dist)
                self._n_inliers_total += 1
        return self._estimate(t) if math.isfinite(t) else self._last

    def _estimate(self, t: float) -> CableEstimate:
        cfg = self.config
        if self._t:
            before = len(self._t)
            self._t.drop_older(None, t - cfg.window_s)
            self._d.drop_front(before - len(self._t))
        if not self._d:
            est = CableEstimate(self._last.length_m, self._last.sigma_m, 0.0, False, t,
                                self._n_inliers_total)
            self._last = est
            return est
        d = self._d.values
        med, spread = self._d.stats()
        inl = d[np.abs(d - med) <= cfg.outlier_k * spread]
        n = int(inl.size)
        length = float(inl.sum()) / n
        dev = inl - length
        std = math.sqrt(float(dev @ dev) / (n - 1)) if n > 1 else spread
        sigma = max(std, cfg.min_spread_m * 0.1) / math.sqrt(n)
        age = t - float(self._t.values[-1])
        fresh = max(0.0, 1.0 - age / cfg.max_age_s)
        count = min(1.0, n / (4.0 * cfg.min_samples))
        precision = 1.0 / (1.0 + (sigma / cfg.sigma_valid_m) ** 2)
        valid = n >= cfg.min_samples and age <= cfg.max_age_s and sigma <= cfg.sigma_valid_m
        est = CableEstimate(length, sigma, fresh * count * precision, valid, t,
                            self._n_inliers_total)
        self._last = est
        return est


@dataclass(frozen=True, slots=True)
class DynamicCableConfig:
    """Tuning of :class:`DynamicCableEstimator`."""

    attach_offset_body_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    fit_window_periods: float = 0.2
    """Span of the local polynomial fit (its centre is where the derivatives are taken) as a
    fraction of the swing period at the current estimate: the fit's bias on n'' depends on
    the span in periods, its noise on the frames it holds."""
    fit_window_bounds_s: tuple[float, float] = (0.1, 0.5)
    poly_order: int = 4
    max_gap_s: float = 0.05
    """A longer gap between usable frames restarts the fit window."""
    forgetting: float = 0.999
    """RLS forgetting per fitted frame (0.999 at 250 Hz: a memory of about 4 s)."""
    l_prior_m: float = 1.0
    prior_rel_std: float = 1.0
    """Prior std of 1/l relative to 1/l_prior (also the RLS covariance bound)."""
    min_excitation_m_s2: float = 0.5
    """No update while |(I - n n^T)(a - g e_z)| (g sin(swing angle) at hover) is below this."""
    l_bounds_m: tuple[float, float] = (0.05, 50.0)
    sigma_valid_rel: float = 0.02
    """A valid estimate has a relative uncertainty at most this."""
    min_updates: int = 50
    max_age_s: float = 10.0
    """A valid estimate had an update at most this long ago. The length is a constant and
    the swing is only excited by manoeuvres, so a quiet hover keeps it valid for a while;
    the confidence falls linearly over this age."""
    sigma_scale: float = 1.5
    """Calibration of the reported sigma over the white-residual RLS formula (the
    residuals of overlapping fits are correlated; measured coverage in the tests)."""
    outlier_k: float = 4.0
    """Reject a frame whose attachment-to-load distance is farther than k robust sigmas
    from the median of the last ``gate_samples`` distances (a rigid cable keeps it)."""
    gate_samples: int = 250
    min_spread_m: float = 1e-3
    g_m_s2: float = G_M_S2


class DynamicCableEstimator:
    """Pendulum length from the swing: RLS of ``1/l`` on the cable-direction dynamics."""

    def __init__(self, config: DynamicCableConfig | None = None) -> None:
        self.config = cfg = config or DynamicCableConfig()
        if cfg.poly_order < 2:
            raise ValueError(f"poly_order must be >= 2 (a second derivative), got {cfg.poly_order}")
        if not 0.0 < cfg.forgetting <= 1.0:
            raise ValueError(f"forgetting must be in (0, 1], got {cfg.forgetting!r}")
        c0 = 1.0 / cfg.l_prior_m
        self._rls: RlsState = rls_init([c0], [(cfg.prior_rel_std * c0) ** 2])
        self._frames = _FrameCounter()
        self._buf = RollingWindow(width=11)  # t, then the row of _push
        self._dist = RobustWindow(cfg.gate_samples, cfg.min_spread_m)
        self._acc_given = False
        self._resid_var = 0.0
        self._t_update = -math.inf
        self._last = CableEstimate(math.nan, math.inf, 0.0, False, math.nan, 0)

    @property
    def n_dropouts(self) -> int:
        """Frames without a load observation."""
        return self._frames.n_dropouts

    @property
    def n_rejected(self) -> int:
        """Frames rejected as malformed or out of order."""
        return self._frames.n_rejected

    @property
    def n_updates(self) -> int:
        """RLS updates so far (fitted frames with enough excitation)."""
        return self._rls.n_updates

    @property
    def fit_window_s(self) -> float:
        """Current span of the polynomial fit (follows the length estimate)."""
        cfg = self.config
        c = float(self._rls.theta[0])
        l_m = 1.0 / c if c > 0.0 else cfg.l_bounds_m[1]
        period_s = 2.0 * math.pi * math.sqrt(min(max(l_m, cfg.l_bounds_m[0]), cfg.l_bounds_m[1])
                                            / cfg.g_m_s2)
        lo, hi = cfg.fit_window_bounds_s
        return min(max(cfg.fit_window_periods * period_s, lo), hi)

    def update(
        self,
        t_s: float,
        drone_pos_ned_m: ArrayLike,
        drone_q_wxyz: ArrayLike,
        load_pos_ned_m: ArrayLike | None,
        drone_acc_ned_m_s2: ArrayLike | None = None,
    ) -> CableEstimate:
        """Take one mocap frame; ``drone_acc_ned_m_s2`` (e.g. from the autopilot) is optional,
        else the attachment's acceleration is differentiated from the frames too."""
        cfg = self.config
        acc = None if drone_acc_ned_m_s2 is None else _vec("drone_acc_ned_m_s2",
                                                           drone_acc_ned_m_s2, 3)
        frame = self._frames.check(t_s, drone_pos_ned_m, drone_q_wxyz, load_pos_ned_m)
        t = float(t_s)
        if frame is not None and (acc is None or all_finite(acc)):
            p, q, load = frame
            attach = attachment_point_ned(p, q, cfg.attach_offset_body_m)
            r = load - attach
            dist = norm(r)
            if dist < 1e-3 or not math.isfinite(dist) or _is_outlier(self._dist, dist, cfg.outlier_k, _GATE_MIN_SAMPLES):
                self._frames.n_rejected += 1
            else:
                self._dist.append(dist)
                row = np.empty(11, np.float64)
                row[0] = t
                row[1:4] = r / dist
                row[4:7] = attach
                row[7:10] = acc if acc is not None else 0.0
                row[10] = dist
                self._push(t, row, acc is not None)
        return self._estimate(t) if math.isfinite(t) else self._last

    def _push(self, t: float, row: Array, has_acc: bool) -> None:
        cfg = self.config
        if self._buf and (t - float(self._buf.values[-1, 0]) > cfg.max_gap_s
                          or has_acc != self._acc_given):
            self._buf.clear()
        self._acc_given = has_acc
        self._buf.append(row)
        window_s = self.fit_window_s
        self._buf.drop_older(0, t - window_s)
        if len(self._buf) < cfg.poly_order + 4 or t - float(self._buf.values[0, 0]) < 0.9 * window_s:
            return
        if len(self._dist) < _GATE_MIN_SAMPLES:
            return
        window = self._buf.values
        ts, rows = window[:, 0], window[:, 1:]
        tc = 0.5 * (float(ts[0]) + float(ts[-1]))
        # frames that entered before the gate had its statistics are checked again here (these
        # statistics, of the window with this frame, are the next frame's gate)
        med, spread = self._dist.stats()
        keep = np.abs(rows[:, 9] - med) <= cfg.outlier_k * spread
        if int(np.count_nonzero(keep)) < cfg.poly_order + 4:
            return
        ts, rows = ts[keep], rows[keep]
        tau = ts - tc
        vander = np.vander(tau, cfg.poly_order + 1, increasing=True)
        coef: Array = np.asarray(np.linalg.lstsq(vander, rows, rcond=None)[0], np.float64)
        # a ghost marker at the right distance but off the cable's line: reject and refit
        res = np.linalg.norm(vander @ coef[:, 0:3] - rows[:, 0:3], axis=1)
        floor = cfg.min_spread_m / max(med, 1e-3)
        inl = res <= cfg.outlier_k * max(1.4826 * median(res), floor)
        if not inl.all():
            if int(np.count_nonzero(inl)) < cfg.poly_order + 4:
                return
            self._frames.n_rejected += int(inl.size - np.count_nonzero(inl))
            coef = np.asarray(np.linalg.lstsq(vander[inl], rows[inl], rcond=None)[0], np.float64)
        n = coef[0, 0:3]
        n = n / norm(n)
        n_dot = coef[1, 0:3] - float(coef[1, 0:3] @ n) * n
        n_ddot = 2.0 * coef[2, 0:3]
        acc = coef[0, 6:9] if self._acc_given else 2.0 * coef[2, 3:6]
        phi, y = slung_swing_regression(n, n_dot, n_ddot, acc, cfg.g_m_s2)
        phi_norm = norm(phi)
        if phi_norm < cfg.min_excitation_m_s2:
            return
        # the vector regression y = phi c, projected on phi: the same least squares
        y_s = float(phi @ y) / phi_norm
        self._rls = rls_update(self._rls, [phi_norm], y_s, cfg.forgetting)
        e2 = (y_s - phi_norm * float(self._rls.theta[0])) ** 2  # a-posteriori residual
        k = self._rls.n_updates
        self._resid_var += (e2 - self._resid_var) / min(k, 100)
        self._t_update = t

    def _estimate(self, t: float) -> CableEstimate:
        cfg = self.config
        k = self._rls.n_updates
        if k == 0:
            est = CableEstimate(math.nan, math.inf, 0.0, False, t, 0)
            self._last = est
            return est
        c = float(self._rls.theta[0])
        lo, hi = cfg.l_bounds_m
        length = min(max(1.0 / c, lo), hi) if c > 0.0 else hi
        # the white-residual formula with forgetting, Var = s^2 P / (1 + lambda), times a
        # calibration factor for the correlation of overlapping fits (see the config)
        sigma_c = cfg.sigma_scale * math.sqrt(
            float(self._rls.cov[0, 0]) * self._resid_var / (1.0 + cfg.forgetting)
        )
        sigma = sigma_c * length * length
        rel = sigma / length
        age = t - self._t_update
        fresh = max(0.0, 1.0 - age / cfg.max_age_s)
        count = min(1.0, k / cfg.min_updates)
        precision = 1.0 / (1.0 + (rel / cfg.sigma_valid_rel) ** 2)
        valid = (k >= cfg.min_updates and rel <= cfg.sigma_valid_rel and c > 0.0
                 and lo < length < hi and age <= cfg.max_age_s)
        est = CableEstimate(length, sigma, fresh * count * precision, valid, t, k)
        self._last = est
        return est

"""The adaptive homogeneous pendulum: RLS (equation ``rls``) feeding Theorem 1 live.

The paper's experiment of Figures ``parameters`` and ``resp_var``: the pendulum
``eqab`` with unknown, step-changing length and mass is swung up by the nominal
policy ``pi_n`` through the homogenizing control ``u = (m l / g) pi_n(theta,
sqrt(l/g) theta')`` (equation ``homo_u``), evaluated on the *estimates*
``l_hat, m_hat`` that an RLS with forgetting identifies on line.

Estimation (Figure ``homo``, the adaptation loop): the encoder provides the
angle and the angular rate at ``sensor_rate_hz``; all signals are held between
samples (zero-order hold). Over one sensor period the held torque ``u`` gives
exactly::

    (w_k - w_{k-1}) / dt = c1 u_{k-1} + c2 mean(sin theta),   c1 = 1/(m l^2), c2 = g/l

so the output is ``y = theta''`` from differencing the sampled rate, the
regressors are ``phi = [u, sin theta]`` (the sine at the interval's midpoint
angle), and the post-processing is ``l = g / c2``, ``m = 1 / (c1 l^2)``.

Three choices beyond the paper make this work with a real encoder, each a
config field that can be turned off (measured effects in the issue report):

* ``regressor_filter_s``: y and both regressors pass through the same causal
  low-pass (two first-order sections, zero initial state). The regression stays
  exact (a linear time-invariant filter commutes with it) while the differenced
  rate, whose noise the plain difference amplifies by ``1/dt``, is smoothed;
  the torque's jumps at the control instants no longer meet that noise.
* ``excitation_dead_zone``: no update while the filtered ``sin theta`` is tiny
  (at the upright and the hanging equilibrium), where the data hold only noise
  and the closed-loop correlation of the balance feedback; the estimate is held
  (the covariance bound of :mod:`policies.rls` guards the rest).
* ``probe_nd``: a swing-up policy is mostly saturated, and a constant torque
  next to a slowly varying ``sin theta`` leaves ``c1`` and ``c2`` nearly
  collinear for a whole half-swing, so the forgotten pre-step data dominate the
  estimate long after a step. A small zero-mean square wave added to the
  normalized torque (with headroom under the limit, so it keeps its full swing)
  excites the weak direction. Its period is counted in control periods, so it
  scales with ``sqrt(l/g)`` like everything else in the homogenized loop. It is
  off inside the dead zone (balancing upright, or hanging at rest), where the
  estimator would not use it anyway. It is off by default: at 5 kHz the trained
  DDPG policy's own torque excites enough, and the probe's headroom costs that
  policy a whole extra swing (upright at 15 s instead of 10 s); it rescues a
  policy whose torque barely varies (tested).

The policy runs at its nominal sample period scaled to the live estimate,
``dt_tau sqrt(l_hat / g)`` (a discrete-time policy is homogeneous only then),
on the sensor clock; its normalized action is saturated at the normalized
limit before the scaling. Everything is deterministic given the injected
``numpy.random.Generator`` (encoder noise).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from policies.homogeneity import PendulumHomogeneity, wrap_angle
from policies.models import G_M_S2, PendulumParams, pendulum_rhs, rk4_step
from policies.rls import rls_init, rls_update

Array = NDArray[np.float64]
PolicyFn = Callable[[Array], ArrayLike]
"""A nominal policy ``pi_n(z) -> u_nd``: z = [theta (wrapped), sqrt(l/g) theta'] (2,)."""


@dataclass(frozen=True, slots=True)
class StepSchedule:
    """A piecewise-constant true parameter: ``initial``, then ``(t_s, value)`` steps."""

    initial: float
    steps: tuple[tuple[float, float], ...] = ()

    def value_at(self, t_s: float) -> float:
        """The value in effect at ``t_s`` (a step at ``t`` applies from ``t`` on)."""
        v = self.initial
        for t_step, value in self.steps:
            if t_s >= t_step:
                v = value
        return v

    def value_before(self, t_s: float) -> float:
        """The value just before ``t_s`` (the left limit)."""
        v = self.initial
        for t_step, value in self.steps:
            if t_s > t_step:
                v = value
        return v


@dataclass(frozen=True, slots=True)
class EncoderModel:
    """What the pendulum's encoder reports: angle and rate, quantized and noisy."""

    counts_per_rev: int = 16384
    """Angle quantization (a 4096-line quadrature encoder); 0 means an ideal angle."""
    rate_noise_std_rad_s: float = 1e-4
    """Gaussian noise on the reported rate."""
    rate_resolution_rad_s: float = 1e-5
    """Quantization step of the reported rate; 0 means none."""

    def measure(self, theta_rad: float, rate_rad_s: float, rng: np.random.Generator) -> tuple[
        float, float
    ]:
        """One sample ``(theta, theta')`` as the encoder reports it."""
        th = theta_rad
        if self.counts_per_rev > 0:
            step = 2.0 * math.pi / self.counts_per_rev
            th = math.floor(th / step) * step
        w = rate_rad_s
        if self.rate_noise_std_rad_s > 0.0:
            w += float(rng.normal(0.0, self.rate_noise_std_rad_s))
        if self.rate_resolution_rad_s > 0.0:
            w = round(w / self.rate_resolution_rad_s) * self.rate_resolution_rad_s
        return th, w


@dataclass(frozen=True, slots=True)
class AdaptivePendulumConfig:
    """The experiment of Figures ``parameters`` and ``resp_var`` (defaults are the paper's)."""

    length_m: StepSchedule = StepSchedule(7.0, ((4.0, 8.0),))
    """True length: 7 m, stepping to 8 m at t = 4 s."""
    mass_kg: StepSchedule = StepSchedule(2.0, ((2.0, 3.0),))
    """True mass: 2 kg, stepping to 3 kg at t = 2 s."""
    l0_m: float = 6.0
    """Initial length estimate."""
    m0_kg: float = 2.5
    """Initial mass estimate."""
    forgetting: float = 0.998
    """RLS forgetting factor."""
    prior_rel_std: float = 1.0
    """Prior standard deviation of c1, c2 relative to their initial values (P0 and its bound)."""
    cov_bound_scale: float = 1.0
    """The RLS covariance bound (no wind-up) as a multiple of the prior covariance."""
    sensor_rate_hz: float = 5000.0
    """Encoder sample rate, also the RLS update rate. The forgetting factor acts per
    sample: 0.998 at 5 kHz is a memory of about 0.1 s, what a step needs to be tracked
    within 1 s while a saturated swing-up policy barely varies its torque."""
    regressor_filter_s: float = 0.02
    """Time constant of the low-pass applied alike to y and phi (0: none)."""
    excitation_dead_zone: float = 0.05
    """No RLS update while |filtered sin theta| is below this: near the upright (and the
    hanging) equilibrium the gravity regressor vanishes, the data hold only noise and the
    closed-loop correlation of the balance feedback, and the estimate is held instead."""
    encoder: EncoderModel = field(default_factory=EncoderModel)
    duration_s: float = 25.0
    """Simulated time; about 22 normalized seconds at 8 m, so that the swing-up verdict
    (the last quarter) matches the 20-tau episode of the policy's own evaluation."""
    dt_tau: float = 0.05
    """Nominal policy sample period in scaled time (the pendulum environment's 0.05)."""
    action_limit_nd: float = 30.0
    """Normalized torque limit (the training limit, 30 N m at m = 1 kg, l = g)."""
    probe_nd: float = 0.0
    """Amplitude of a zero-mean square-wave probe added to the normalized torque, with its
    headroom under the limit (persistent excitation, see the module docstring); 0: off."""
    probe_half_period: int = 3
    """Control periods per half-wave of the probe (its period scales with sqrt(l/g) too)."""
    theta0_rad: float = math.pi
    """Initial angle (theta = 0 is upright; pi hangs down)."""
    rate0_rad_s: float = 0.0
    l_bounds_m: tuple[float, float] = (0.1, 100.0)
    """Range the length estimate is clipped to before the policy uses it."""
    m_bounds_kg: tuple[float, float] = (0.01, 100.0)
    """Range the mass estimate is clipped to before the policy uses it."""
    substeps: int = 1
    """RK4 sub-steps per sensor period."""
    g_m_s2: float = G_M_S2

    def __post_init__(self) -> None:
        for name in ("l0_m", "m0_kg", "prior_rel_std", "sensor_rate_hz", "duration_s",
                     "dt_tau", "action_limit_nd", "g_m_s2"):
            v = getattr(self, name)
            if not math.isfinite(v) or v <= 0.0:
                raise ValueError(f"{name} must be a positive finite number, got {v!r}")
        if not 0.0 < self.forgetting <= 1.0:
            raise ValueError(f"forgetting must be in (0, 1], got {self.forgetting!r}")
        if not 0.0 <= self.probe_nd < self.action_limit_nd:
            raise ValueError(
                f"probe_nd must be in [0, action_limit_nd), got {self.probe_nd!r}"
            )
        if self.probe_half_period < 1:
            raise ValueError(f"probe_half_period must be >= 1, got {self.probe_half_period!r}")
        for name in ("l_bounds_m", "m_bounds_kg"):
            lo, hi = getattr(self, name)
            if not 0.0 < lo < hi:
                raise ValueError(f"{name} must satisfy 0 < low < high, got {(lo, hi)!r}")

    @property
    def step_events(self) -> tuple[tuple[str, float], ...]:
        """``(parameter, t_s)`` of every true-parameter step, in time order."""
        ev = [("length", t) for t, _ in self.length_m.steps]
        ev += [("mass", t) for t, _ in self.mass_kg.steps]
        return tuple(sorted(ev, key=lambda e: e[1]))


@dataclass(frozen=True, slots=True)
class AdaptiveRun:
    """One simulated run, sampled at the sensor rate: every array has shape (K,)."""

    t_s: Array
    theta_rad: Array
    rate_rad_s: Array
    torque_nm: Array
    """Torque held from each sample to the next."""
    l_true_m: Array
    m_true_kg: Array
    l_hat_m: Array
    """Length estimate available at each sample (after that sample's RLS update)."""
    m_hat_kg: Array
    n_control_updates: int
    n_invalid_estimates: int
    """RLS samples whose coefficients gave no positive (l, m) (the previous estimate was kept)."""
    n_invalid_actions: int
    """Policy outputs that were not finite (replaced by zero torque, the safe action)."""


def parameters_from_coefficients(c: Array, g_m_s2: float = G_M_S2) -> tuple[float, float] | None:
    """Post-processing: ``l = g / c2``, ``m = 1 / (c1 l^2)``; None unless both are positive."""
    c1, c2 = float(c[0]), float(c[1])
    if not (c1 > 0.0 and c2 > 0.0 and math.isfinite(c1) and math.isfinite(c2)):
        return None
    l_m = g_m_s2 / c2
    return l_m, 1.0 / (c1 * l_m * l_m)


class _CascadeLowPass:
    """``channels`` copies of two cascaded first-order discrete low-passes, zero initial state.

    One linear time-invariant filter applied to every signal of the regression
    keeps it exact (``D[y] = c1 D[u] + c2 D[sin]``) while it smooths the
    differenced rate, whose noise the plain difference amplifies by ``1/dt``.
    """

    def __init__(self, channels: int, dt_s: float, time_constant_s: float) -> None:
        self._a = 1.0 if time_constant_s <= 0.0 else -math.expm1(-dt_s / time_constant_s)
        self._x1 = [0.0] * channels
        self._x2 = [0.0] * channels

    def push(self, channel: int, value: float) -> float:
        a = self._a
        self._x1[channel] += a * (value - self._x1[channel])
        self._x2[channel] += a * (self._x1[channel] - self._x2[channel])
        return self._x2[channel]


def _as_action(value: ArrayLike) -> float:
    arr = np.asarray(value, dtype=np.float64).reshape(-1)
    if arr.size != 1:
        raise ValueError(f"the policy must return one normalized torque, got shape {arr.shape}")
    return float(arr[0])


def run_adaptive_pendulum(
    policy: PolicyFn,
    config: AdaptivePendulumConfig,
    rng: np.random.Generator,
) -> AdaptiveRun:
    """Simulate the adaptive homogeneous pendulum in closed loop (see the module docstring).

    A policy output that is not finite is counted (``n_invalid_actions``) and replaced by
    zero torque (the safe action) rather than crashing the loop.
    """
    cfg = config
    g = cfg.g_m_s2
    dt = 1.0 / cfg.sensor_rate_hz
    n = round(cfg.duration_s * cfg.sensor_rate_hz) + 1
    c0 = np.array([1.0 / (cfg.m0_kg * cfg.l0_m**2), g / cfg.l0_m])
    cov0 = (cfg.prior_rel_std * c0) ** 2
    state = rls_init(c0, cov0, cov_max=cfg.cov_bound_scale * cov0)

    out = {k: np.empty(n) for k in ("th", "w", "u", "lt", "mt", "lh", "mh")}
    x = np.array([[cfg.theta0_rad, cfg.rate0_rad_s]])
    l_hat, m_hat = cfg.l0_m, cfg.m0_kg
    u = 0.0
    t_next_ctrl = 0.0
    n_ctrl = n_invalid = n_bad_actions = 0
    params: PendulumParams | None = None
    prev_meas: tuple[float, float] | None = None
    filt = _CascadeLowPass(3, dt, cfg.regressor_filter_s)
    is_excited = False
    lo_l, hi_l = cfg.l_bounds_m
    lo_m, hi_m = cfg.m_bounds_kg

    for k in range(n):
        t = k * dt
        th_m, w_m = cfg.encoder.measure(float(x[0, 0]), float(x[0, 1]), rng)
        if prev_meas is not None:
            # the torque u was held over the last period: y = mean theta'' over it
            y = (w_m - prev_meas[1]) / dt
            s_mid = math.sin(0.5 * (th_m + prev_meas[0]))
            y_f = filt.push(0, y)
            u_f = filt.push(1, u)
            s_f = filt.push(2, s_mid)
            is_excited = abs(s_f) >= cfg.excitation_dead_zone
            if is_excited:
                state = rls_update(state, np.array([u_f, s_f]), y_f, cfg.forgetting)
                est = parameters_from_coefficients(state.theta, g)
                if est is None:
                    n_invalid += 1
                else:
                    l_hat = min(max(est[0], lo_l), hi_l)
                    m_hat = min(max(est[1], lo_m), hi_m)
        prev_meas = (th_m, w_m)

        if t >= t_next_ctrl - 1e-9 * dt:
            hom = PendulumHomogeneity(m_kg=m_hat, l_m=l_hat, g_m_s2=g)
            z = hom.state_to_nd(np.array([float(wrap_angle(th_m)), w_m]))
            u_nd = _as_action(policy(z))
            if not math.isfinite(u_nd):
                n_bad_actions += 1
                u_nd = 0.0
            # the probe keeps its full swing under saturation: the policy gets the headroom
            room = cfg.action_limit_nd - cfg.probe_nd
            u_nd = min(max(u_nd, -room), room)
            if cfg.probe_nd > 0.0 and is_excited:  # no probing where nothing is learnt
                u_nd += cfg.probe_nd * (1.0 if (n_ctrl // cfg.probe_half_period) % 2 == 0 else -1.0)
            u = float(hom.control_from_nd(u_nd))
            t_next_ctrl += hom.sample_period_s(cfg.dt_tau)
            n_ctrl += 1

        l_true, m_true = cfg.length_m.value_at(t), cfg.mass_kg.value_at(t)
        out["th"][k], out["w"][k], out["u"][k] = x[0, 0], x[0, 1], u
        out["lt"][k], out["mt"][k], out["lh"][k], out["mh"][k] = l_true, m_true, l_hat, m_hat
        if params is None or params.l_m != l_true or params.m_kg != m_true:
            params = PendulumParams(m_kg=m_true, l_m=l_true, g_m_s2=g)
        x = rk4_step(pendulum_rhs, x, np.array([u]), dt, params, cfg.substeps)

    return AdaptiveRun(
        t_s=np.arange(n, dtype=np.float64) * dt,
        theta_rad=out["th"],
        rate_rad_s=out["w"],
        torque_nm=out["u"],
        l_true_m=out["lt"],
        m_true_kg=out["mt"],
        l_hat_m=out["lh"],
        m_hat_kg=out["mh"],
        n_control_updates=n_ctrl,
        n_invalid_estimates=n_invalid,
        n_invalid_actions=n_bad_actions,
    )


@dataclass(frozen=True, slots=True)
class StepResponse:
    """Convergence after one true-parameter step."""

    parameter: str
    """``"length"`` or ``"mass"``: the parameter that stepped."""
    t_step_s: float
    settle_s: float | None
    """Time after the step until the stepped parameter's estimate stays within the band
    (until the next step or the end of the run); None if it never does."""
    settle_both_s: float | None
    """The same, for both estimates at once."""


@dataclass(frozen=True, slots=True)
class AdaptiveSummary:
    """What ``policies rls pendulum`` reports."""

    errors_pct: dict[float, tuple[float, float]]
    """Signed relative errors (length, mass) in percent at each check time; the truth is
    the value just before any step at that time."""
    steps: tuple[StepResponse, ...]
    band_pct: float
    is_swing_up_success: bool
    upright_time_s: float | None
    """First time from which |theta| stays below the tolerance to the end; None if never."""
    final_theta_abs_max_rad: float
    """max |theta| over the judged tail of the run."""
    peak_torque_nm: float


def _settle(t: Array, err: Array, start: int, stop: int, band: float) -> float | None:
    outside = np.nonzero(err[start:stop] > band)[0]
    if outside.size == 0:
        return 0.0
    first_good = start + int(outside[-1]) + 1
    if first_good >= stop:
        return None
    return float(t[first_good] - t[start])


def summarize(
    run: AdaptiveRun,
    config: AdaptivePendulumConfig,
    check_times_s: tuple[float, ...] = (2.0, 4.0, 6.0, 10.0),
    band_pct: float = 2.0,
    upright_tol_rad: float = 0.1,
    judged_fraction: float = 0.25,
) -> AdaptiveSummary:
    """Estimation errors, settling after each step and the swing-up verdict of a run.

    The swing-up succeeds when |theta| < ``upright_tol_rad`` over the last
    ``judged_fraction`` of the run (the criterion of ``policies eval pendulum``).
    """
    t = run.t_s
    err_l = np.abs(run.l_hat_m / run.l_true_m - 1.0) * 100.0
    err_m = np.abs(run.m_hat_kg / run.m_true_kg - 1.0) * 100.0
    errors: dict[float, tuple[float, float]] = {}
    for tc in check_times_s:
        k = min(int(np.searchsorted(t, tc + 1e-9)) - 1, t.size - 1)
        l_true = config.length_m.value_before(tc)
        m_true = config.mass_kg.value_before(tc)
        errors[tc] = (
            float((run.l_hat_m[k] / l_true - 1.0) * 100.0),
            float((run.m_hat_kg[k] / m_true - 1.0) * 100.0),
        )
    events = config.step_events
    steps = []
    for i, (name, ts) in enumerate(events):
        start = int(np.searchsorted(t, ts - 1e-9))
        stop = int(np.searchsorted(t, events[i + 1][1] - 1e-9)) if i + 1 < len(events) else t.size
        own = err_l if name == "length" else err_m
        steps.append(
            StepResponse(
                parameter=name,
                t_step_s=ts,
                settle_s=_settle(t, own, start, stop, band_pct),
                settle_both_s=_settle(t, np.maximum(err_l, err_m), start, stop, band_pct),
            )
        )
    ang = np.abs(wrap_angle(run.theta_rad))
    tail = ang[int((1.0 - judged_fraction) * ang.size):]
    outside = np.nonzero(ang >= upright_tol_rad)[0]
    if outside.size == 0:
        upright: float | None = 0.0
    elif outside[-1] + 1 < ang.size:
        upright = float(t[outside[-1] + 1])
    else:
        upright = None
    return AdaptiveSummary(
        errors_pct=errors,
        steps=tuple(steps),
        band_pct=band_pct,
        is_swing_up_success=bool(np.all(tail < upright_tol_rad)),
        upright_time_s=upright,
        final_theta_abs_max_rad=float(np.max(tail)),
        peak_torque_nm=float(np.max(np.abs(run.torque_nm))),
    )

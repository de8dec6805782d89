"""Slung-load first swing on the driver-load (``eq:qq1`` / ``eq:qq2``) as a batch environment.

Task. The drone starts at rest at x = 0 with the load hanging. It must move by
the normalized step ``D`` (``D l`` metres; 1.5 = 0.75 m at l = 0.5 m) so that
the load, at its first swing, reaches the target ``T = (D + sin 45°, cos 45°)``
(units of l, from the drone's start, horizontal and downward): where the load
is when the drone has moved by D and the load swings 45° ahead. Then settle:
the drone at D, the load hanging still. Sign convention of :mod:`policies.models`:
the load is at ``(x - l sin theta, l cos theta)``, so 45° *ahead* is theta = -45°.

Variants.
* homogeneous (Theorem 2): simulated at l = 0.5 m (any l gives the same
  normalized trajectory), observation ``z = [theta, theta_rate_nd, x_nd, x_rate_nd]``
  alone, period ``dt_tau``; action the normalized force ``F/(m g)`` (mass ratio
  mu = 0.062/0.912 inside the dynamics) or the normalized acceleration ``x''/g``
  (no parameter at all). An optional first-order lag on the action, its time
  constant drawn per episode in normalized time, stands for the autopilot's
  attitude loop.
* plain: physical coordinates at l = 0.5 m; DR: l ~ U[0.3, 1.0] m per episode.
  Both run a fixed physical period (0.02 s), observe
  ``[theta, theta_rate_rad_s, x_m, x_rate_m_s, target_dx_m, target_dz_m]``
  (the target's offset from the drone's start, metres) and output ``x''/g``.

Reward (normalized units for every variant, so that returns compare). Let d be
the load's distance to T (units of l) and d_min its running minimum. The first
swing ends at the first forward-swing peak (the load has swung ahead,
theta < 0 and theta' < 0, and theta' turns >= 0), or at tau = 10.
* during the first swing: ``K (d_min_before - d_min_after)``: the return is
  ``K (d_0 - closest approach)``, exactly the evaluation's metric (the shipped
  policies). Option ``potential_reward``: ``K (d_before - d_after)`` instead,
  dense, summing to ``K (d_0 - d_end)`` with d_end the distance at the forward
  peak; one run with it (seed 0) settled better but approached worse (0.19 l
  against 0.085 l);
* after it: ``-w dt_tau (|x_nd - D| + |theta| + 0.3 |theta_rate_nd| + 0.3 |x_rate_nd|)``
  (settle at D with the load hanging);
* always: ``-c dt_tau (u / u_max)^2``.
That reward depends on the phase, which the actor does not see: it and
d_min are privileged critic features (``[first_swing_over, d_min, tau / 20]``,
plus l under DR), which keeps the critic's problem Markov.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from policies.envs.batch import F32, F64
from policies.homogeneity import ActionForm, DriverLoadHomogeneity
from policies.models import (
    G_M_S2,
    DriverLoadParams,
    driver_load_accel_rhs,
    driver_load_rhs,
    rk4_step,
)

DRONE_MASS_KG: float = 0.85
LOAD_MASS_KG: float = 0.062
MASS_RATIO: float = LOAD_MASS_KG / (DRONE_MASS_KG + LOAD_MASS_KG)
STEP_ND: float = 1.5
SWING_ANGLE_RAD: float = math.radians(45.0)
TARGET_ND: tuple[float, float] = (STEP_ND + math.sin(SWING_ANGLE_RAD), math.cos(SWING_ANGLE_RAD))
DT_TAU: float = 0.02 * math.sqrt(G_M_S2 / 0.5)
"""0.0886: the physical period is 0.02 s at l = 0.5 m (five 250 Hz mocap frames)."""
ACCEL_LIMIT_G: float = 0.5
"""Drone acceleration limit, in g (about 27° of tilt)."""
FIRST_SWING_MAX_TAU: float = 10.0

VARIANTS = ("homogeneous", "plain", "dr")


@dataclass(frozen=True, slots=True)
class SlungLoadEnvConfig:
    """Options of :class:`SlungLoadBatchEnv`."""

    n_envs: int = 32
    """Copies stepped together."""
    variant: str = "homogeneous"
    """homogeneous | plain | dr."""
    action_form: ActionForm = ActionForm.ACCELERATION
    """Normalized force F/(m g) or acceleration x''/g (plain and DR: acceleration only)."""
    cable_length_m: float = 0.5
    """Simulated length (homogeneous: irrelevant by Theorem 2; plain: the one length)."""
    length_range_m: tuple[float, float] = (0.3, 1.0)
    """DR length interval (uniform)."""
    drone_mass_kg: float = DRONE_MASS_KG
    load_mass_kg: float = LOAD_MASS_KG
    step_nd: float = STEP_ND
    """Normalized drone step D."""
    accel_limit_g: float = ACCEL_LIMIT_G
    """Acceleration limit in g; the force form's limit is accel_limit_g / mu."""
    dt_tau: float = DT_TAU
    """Homogeneous sample period in normalized time."""
    dt_s: float = 0.02
    """Plain/DR sample period in seconds."""
    horizon: int = 226
    """Steps per episode (226 x 0.0886 = 20 normalized seconds)."""
    substeps: int = 2
    """RK4 sub-steps per period."""
    lag_tau_range: tuple[float, float] = (0.0, 0.0)
    """First-order action lag, time constant ~ U[lo, hi] in normalized time (0: none)."""
    reward_k: float = 10.0
    reward_settle_w: float = 1.0
    reward_effort_c: float = 0.1
    potential_reward: bool = False
    """First-swing reward: False ``K (d_min_before - d_min_after)``, True ``K (d_before - d_after)``."""


class SlungLoadBatchEnv:
    """``n_envs`` driver-loads doing the first-swing task; see the module docstring."""

    act_dim = 1

    def __init__(self, config: SlungLoadEnvConfig = SlungLoadEnvConfig()) -> None:
        if config.variant not in VARIANTS:
            raise ValueError(f"variant must be one of {VARIANTS}, got {config.variant!r}")
        if config.variant != "homogeneous" and config.action_form is not ActionForm.ACCELERATION:
            raise ValueError("plain and DR baselines use the acceleration action form")
        if config.n_envs < 1:
            raise ValueError(f"n_envs must be >= 1, got {config.n_envs}")
        self.config = config
        self.n_envs = config.n_envs
        self.horizon = config.horizon
        self.homogeneous = config.variant == "homogeneous"
        mu = config.load_mass_kg / (config.drone_mass_kg + config.load_mass_kg)
        self.is_force = config.action_form is ActionForm.FORCE
        self.action_limit = config.accel_limit_g / mu if self.is_force else config.accel_limit_g
        if self.homogeneous:
            self.observation_names: tuple[str, ...] = ("theta", "theta_rate_nd", "x_nd",
                                                       "x_rate_nd")
        else:
            self.observation_names = ("theta", "theta_rate_rad_s", "x_m", "x_rate_m_s",
                                      "target_dx_m", "target_dz_m")
        self.actor_obs_dim = len(self.observation_names)
        self.n_priv = 4 if config.variant == "dr" else 3
        self.obs_dim = self.actor_obs_dim + self.n_priv
        n = self.n_envs
        self._x: F64 = np.zeros((n, 4))
        self._l: F64 = np.full(n, config.cable_length_m)
        self._lag_tau: F64 = np.zeros(n)
        self._u_lag: F64 = np.zeros(n)
        self._dmin: F64 = np.zeros(n)
        self._d_prev: F64 = np.zeros(n)
        self._over = np.zeros(n, dtype=bool)
        self._ahead = np.zeros(n, dtype=bool)
        self._tau: F64 = np.zeros(n)
        self._obs: F32 = np.zeros((n, self.obs_dim), dtype=np.float32)
        self._fixed_l = False
        self.t = 0

    # ------------------------------------------------------------------ helpers
    @property
    def zeta(self) -> F64:
        """sqrt(g/l) per copy (1/s)."""
        return np.sqrt(G_M_S2 / self._l)

    @property
    def dt_s(self) -> float:
        """Physical sample period (one value: under DR the period is fixed, else l is)."""
        if self.homogeneous:
            return DriverLoadHomogeneity(l_m=float(self._l[0])).sample_period_s(self.config.dt_tau)
        return self.config.dt_s

    @property
    def state(self) -> F64:
        """Physical driver-load state ``[theta, theta_dot, x, x_dot]`` (x from the start), a copy."""
        return self._x.copy()

    @property
    def cable_length_m(self) -> F64:
        """Cable length per copy."""
        return self._l.copy()

    def z(self) -> F64:
        """Normalized state of Theorem 2 (``sub1``, ``sub2``), (n_envs, 4), per-copy l."""
        zeta = self.zeta
        return np.stack([self._x[:, 0], self._x[:, 1] / zeta, self._x[:, 2] / self._l,
                         self._x[:, 3] / (zeta * self._l)], axis=1)

    def load_distance_nd(self) -> F64:
        """Load-to-target distance in units of l, (n_envs,)."""
        z = self.z()
        dx = z[:, 2] - np.sin(z[:, 0]) - (self.config.step_nd + math.sin(SWING_ANGLE_RAD))
        dz = np.cos(z[:, 0]) - math.cos(SWING_ANGLE_RAD)
        return np.asarray(np.hypot(dx, dz))

    @property
    def first_swing_over(self) -> F64:
        """Whether each copy's first swing has ended, as 0/1 floats."""
        return self._over.astype(np.float64)

    @property
    def closest_approach_nd(self) -> F64:
        """Running minimum of the load-to-target distance during the first swing (units of l)."""
        return self._dmin.copy()

    def set_cable_length(self, l_m: F64 | float) -> None:
        """Fix the cable length of every copy (evaluation); call before :meth:`reset`."""
        lengths = np.broadcast_to(np.asarray(l_m, dtype=np.float64), (self.n_envs,)).copy()
        if not np.all(np.isfinite(lengths)) or np.any(lengths <= 0.0):
            raise ValueError(f"cable lengths must be positive and finite, got {l_m!r}")
        if self.homogeneous and np.ptp(lengths) > 0.0:
            raise ValueError("the homogeneous variant runs one cable length per batch")
        self._l = lengths
        self._fixed_l = True

    def set_lag_tau(self, lag_tau: F64 | float) -> None:
        """Fix the action lag (normalized time constant) of every copy, after :meth:`reset`."""
        self._lag_tau = np.broadcast_to(np.asarray(lag_tau, dtype=np.float64),
                                        (self.n_envs,)).copy()

    # ------------------------------------------------------------------ API
    def reset(self, rng: np.random.Generator) -> F32:
        """Drone at rest at the origin, load hanging; DR draws l, the lag range draws the lag."""
        c, n = self.config, self.n_envs
        self._x = np.zeros((n, 4))
        if c.variant == "dr" and not self._fixed_l:
            self._l = rng.uniform(*c.length_range_m, n)
        elif c.variant == "plain" and not self._fixed_l:
            self._l = np.full(n, c.cable_length_m)
        lo, hi = c.lag_tau_range
        self._lag_tau = rng.uniform(lo, hi, n) if hi > 0.0 else np.zeros(n)
        self._u_lag = np.zeros(n)
        self._dmin = self.load_distance_nd()
        self._d_prev = self._dmin.copy()
        self._over = np.zeros(n, dtype=bool)
        self._ahead = np.zeros(n, dtype=bool)
        self._tau = np.zeros(n)
        self.t = 0
        return self._observe()

    def _observe(self) -> F32:
        c, o = self.config, self._obs
        if self.homogeneous:
            o[:, :4] = self.z()
        else:
            o[:, :4] = self._x
            o[:, 4] = self._l * (c.step_nd + math.sin(SWING_ANGLE_RAD))
            o[:, 5] = self._l * math.cos(SWING_ANGLE_RAD)
        k = self.actor_obs_dim
        o[:, k] = self._over
        o[:, k + 1] = self._dmin
        o[:, k + 2] = self._tau / 20.0
        if self.n_priv == 4:
            o[:, k + 3] = self._l / 0.65
        return o.copy()

    def _applied_action(self, u: F64, dt_tau: F64) -> F64:
        """ZOH-equivalent input of a first-order lag over one period (exact mean), updates it."""
        T = self._lag_tau
        has = T > 1e-9
        Ts = np.where(has, T, 1.0)
        decay = np.where(has, np.exp(-dt_tau / Ts), 0.0)
        mean_frac = np.where(has, Ts / dt_tau * (1.0 - decay), 0.0)
        applied = u + (self._u_lag - u) * mean_frac
        self._u_lag = u + (self._u_lag - u) * decay
        return np.asarray(applied)

    def step(self, action: F64 | F32) -> tuple[F32, F64]:
        """Apply the normalized action (clipped to the limit); see the module docstring."""
        c = self.config
        u = np.clip(np.asarray(action, dtype=np.float64).reshape(self.n_envs),
                    -self.action_limit, self.action_limit)
        dt_s = self.dt_s
        dt_tau = dt_s * self.zeta
        applied = self._applied_action(u, dt_tau)
        params = DriverLoadParams(M_kg=c.drone_mass_kg, m_kg=c.load_mass_kg, l_m=self._l)
        if self.is_force:
            rhs, phys = driver_load_rhs, applied * c.load_mass_kg * G_M_S2
        else:
            rhs, phys = driver_load_accel_rhs, applied * G_M_S2
        self._x = rk4_step(rhs, self._x, phys, dt_s, params, c.substeps)
        self.t += 1
        self._tau = self._tau + dt_tau
        z = self.z()
        d = self.load_distance_nd()
        in_first = ~self._over
        if c.potential_reward:
            reward = np.where(in_first, c.reward_k * (self._d_prev - d), 0.0)
        else:
            reward = np.where(in_first, c.reward_k * (self._dmin - np.minimum(self._dmin, d)),
                              0.0)
        self._d_prev = d
        self._dmin = np.where(in_first, np.minimum(self._dmin, d), self._dmin)
        settle = (np.abs(z[:, 2] - c.step_nd) + np.abs(z[:, 0]) + 0.3 * np.abs(z[:, 1])
                  + 0.3 * np.abs(z[:, 3]))
        reward = reward - np.where(self._over, c.reward_settle_w * dt_tau * settle, 0.0)
        reward = reward - c.reward_effort_c * dt_tau * (u / self.action_limit) ** 2
        swinging_ahead = (z[:, 0] < 0.0) & (z[:, 1] < 0.0)
        peaked = self._ahead & (z[:, 1] >= 0.0)
        self._ahead |= swinging_ahead
        self._over |= peaked | (self._tau >= FIRST_SWING_MAX_TAU)
        return self._observe(), np.asarray(reward, dtype=np.float64)

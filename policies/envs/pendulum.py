"""Pendulum swing-up (equation ``eqab``) as a batch environment, homogeneous or DR.

Homogeneous (the paper's nominal point): m = 1 kg, l = g, so that Theorem 1's
normalized coordinates coincide with the physical ones (zeta = 1, m l / g = 1):
the observation ``[theta, theta_rate_nd]`` is ``z``, the action is the
normalized torque ``u_nd`` (= N m at the nominal point), the period
``dt_tau = 0.05`` is the paper's 0.05 s. Domain randomisation (the paper's
baseline): physical coordinates, ``l ~ U[6, 8] m`` and ``m ~ U[0.5, 2.5] kg``
drawn per episode, observation ``[theta, theta_rate_rad_s]``, action the torque
in N m, fixed physical period 0.05 s.

Start hanging down (theta = pi; theta = 0 is upright), angle wrapped to
[-pi, pi), 400 steps, torque saturated at 30 N m, reward (the paper's)
``r = -(theta^2 + 0.1 theta'^2 + 0.0001 u_{t-1}^2)`` with ``u_{t-1}`` the torque
applied over the step that led to the new state.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from policies.envs.batch import F32, F64
from policies.homogeneity import wrap_angle
from policies.models import G_M_S2, PendulumParams, pendulum_rhs, rk4_step

PENDULUM_TORQUE_LIMIT_NM: float = 30.0
"""Training torque limit of the paper (N m at the nominal point = normalized units)."""


@dataclass(frozen=True, slots=True)
class PendulumEnvConfig:
    """Options of :class:`PendulumBatchEnv`."""

    n_envs: int = 32
    """Copies stepped together."""
    domain_randomization: bool = False
    """False: nominal normalized task; True: the paper's DR baseline in physical coordinates."""
    mass_range_kg: tuple[float, float] = (0.5, 2.5)
    """DR mass interval (uniform)."""
    length_range_m: tuple[float, float] = (6.0, 8.0)
    """DR length interval (uniform)."""
    torque_limit: float = PENDULUM_TORQUE_LIMIT_NM
    """Action limit (normalized units; N m for DR)."""
    dt: float = 0.05
    """Sample period: dt_tau (homogeneous) or seconds (DR)."""
    horizon: int = 400
    """Steps per episode (20 s)."""
    substeps: int = 2
    """RK4 sub-steps per sample period."""
    init_angle_noise_rad: float | tuple[float, ...] = 0.0
    """Half-width of a uniform perturbation of the initial angle (0: exactly hanging; pi: any
    angle); a tuple gives copy ``i`` the half-width ``[i % len]`` (a mix of start spreads)."""
    init_rate_noise: float = 0.0
    """Half-width of a uniform perturbation of the initial rate (observation units)."""
    trig_observation: bool = False
    """Observe ``[cos theta, sin theta, rate]`` instead of ``[theta, rate]`` (no jump at the
    hanging position, where the wrapped angle flips between -pi and pi)."""


def pendulum_observation(x: F64, names: tuple[str, ...], zeta: float | F64 = 1.0) -> F32:
    """Observation (n, len(names)) of states ``[theta, theta_dot]`` (n, 2).

    Names: ``theta`` (wrapped), ``cos_theta``, ``sin_theta``, ``theta_rate_nd``
    (``theta_dot / zeta``, Theorem 1's z2) and ``theta_rate_rad_s``.
    """
    cols: dict[str, Callable[[], F64]] = {"theta": lambda: wrap_angle(x[:, 0]), "cos_theta": lambda: np.cos(x[:, 0]),
            "sin_theta": lambda: np.sin(x[:, 0]), "theta_rate_nd": lambda: x[:, 1] / zeta,
            "theta_rate_rad_s": lambda: x[:, 1]}
    try:
        return np.stack([cols[n]() for n in names], axis=1).astype(np.float32)
    except KeyError as exc:
        raise ValueError(f"unknown pendulum observation {exc.args[0]!r}") from exc


class PendulumBatchEnv:
    """``n_envs`` pendulums from hanging down; see the module docstring."""

    act_dim = 1

    def __init__(self, config: PendulumEnvConfig = PendulumEnvConfig()) -> None:
        if config.n_envs < 1:
            raise ValueError(f"n_envs must be >= 1, got {config.n_envs}")
        self.config = config
        self.n_envs = config.n_envs
        self.action_limit = float(config.torque_limit)
        self.horizon = config.horizon
        dr = config.domain_randomization
        angle = ("cos_theta", "sin_theta") if config.trig_observation else ("theta",)
        rate = "theta_rate_rad_s" if dr else "theta_rate_nd"
        self.observation_names: tuple[str, ...] = (*angle, rate)
        self.actor_obs_dim = len(self.observation_names)
        # critic-only features under DR: the episode's mass and length (normalized to ~1)
        self.obs_dim = self.actor_obs_dim + (2 if dr else 0)
        spread = np.asarray(config.init_angle_noise_rad, dtype=np.float64).reshape(-1)
        if spread.size == 0 or not np.all(np.isfinite(spread)) or np.any(spread < 0.0):
            raise ValueError(f"init_angle_noise_rad must be finite and >= 0, got "
                             f"{config.init_angle_noise_rad!r}")
        self._angle_spread: F64 = np.resize(spread, self.n_envs)
        self._x: F64 = np.zeros((self.n_envs, 2))
        self._m: F64 = np.ones(self.n_envs)
        self._l: F64 = np.full(self.n_envs, G_M_S2)
        self._obs: F32 = np.zeros((self.n_envs, self.obs_dim), dtype=np.float32)
        self.t = 0

    @property
    def state(self) -> F64:
        """Physical state ``[theta, theta_dot]`` (n_envs, 2), a copy."""
        return self._x.copy()

    def reset(self, rng: np.random.Generator) -> F32:
        """Hanging down (plus the configured perturbation); DR draws m and l."""
        c, n = self.config, self.n_envs
        self._x = np.zeros((n, 2))
        self._x[:, 0] = np.pi + rng.uniform(-1.0, 1.0, n) * self._angle_spread
        self._x[:, 1] = rng.uniform(-1.0, 1.0, n) * c.init_rate_noise
        if c.domain_randomization:
            self._m = rng.uniform(*c.mass_range_kg, n)
            self._l = rng.uniform(*c.length_range_m, n)
        self.t = 0
        return self._observe()

    def set_parameters(self, m_kg: F64, l_m: F64) -> None:
        """Fix the physical parameters of every copy (DR evaluation)."""
        self._m = np.broadcast_to(np.asarray(m_kg, dtype=np.float64), (self.n_envs,)).copy()
        self._l = np.broadcast_to(np.asarray(l_m, dtype=np.float64), (self.n_envs,)).copy()

    def _observe(self) -> F32:
        k = self.actor_obs_dim
        self._obs[:, :k] = pendulum_observation(self._x, self.observation_names)
        if self.config.domain_randomization:
            self._obs[:, k] = self._m
            self._obs[:, k + 1] = self._l / 7.0
        return self._obs.copy()

    def step(self, action: F64 | F32) -> tuple[F32, F64]:
        """Apply the torque (N m = normalized at the nominal point), clipped to the limit."""
        u = np.clip(np.asarray(action, dtype=np.float64).reshape(self.n_envs), -self.action_limit,
                    self.action_limit)
        params = PendulumParams(m_kg=self._m, l_m=self._l)
        self._x = rk4_step(pendulum_rhs, self._x, u, self.config.dt, params, self.config.substeps)
        self.t += 1
        obs = self._observe()
        th, thd = wrap_angle(self._x[:, 0]), self._x[:, 1]
        reward = -(th**2 + 0.1 * thd**2 + 0.0001 * u**2)
        return obs, reward

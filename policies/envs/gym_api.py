"""gymnasium wrappers: one copy of a batch environment as a ``gymnasium.Env``.

``PendulumSwingUp`` and ``SlungLoadFirstSwing`` expose the actor's observation
(the privileged critic features are in ``info["critic_obs"]``), a Box action in
normalized units, and truncate at the task's horizon. They exist so that other
libraries (Stable-Baselines3 in ``bench/train_pendulum.py``) train the very same
dynamics and reward as :mod:`policies.ddpg`.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from policies.envs.batch import F32
from policies.envs.pendulum import PendulumBatchEnv, PendulumEnvConfig
from policies.envs.slung_load import SlungLoadBatchEnv, SlungLoadEnvConfig


class _SingleFromBatch(gym.Env[F32, F32]):
    """A batch environment of one copy behind the gymnasium API."""

    metadata: dict[str, Any] = {"render_modes": []}  # noqa: RUF012

    def __init__(self, batch: PendulumBatchEnv | SlungLoadBatchEnv) -> None:
        if batch.n_envs != 1:
            raise ValueError("a gymnasium wrapper needs a batch of exactly one copy")
        self.batch = batch
        high = np.full(batch.actor_obs_dim, np.inf, dtype=np.float32)
        self.observation_space = gym.spaces.Box(-high, high, dtype=np.float32)
        lim = np.full(batch.act_dim, batch.action_limit, dtype=np.float32)
        self.action_space = gym.spaces.Box(-lim, lim, dtype=np.float32)
        self._rng = np.random.default_rng()

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[F32, dict[str, Any]]:
        super().reset(seed=seed)
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        obs = self.batch.reset(self._rng)
        return obs[0, : self.batch.actor_obs_dim].copy(), {"critic_obs": obs[0].copy()}

    def step(self, action: F32) -> tuple[F32, float, bool, bool, dict[str, Any]]:
        a = np.asarray(action, dtype=np.float64).reshape(1, self.batch.act_dim)
        obs, reward = self.batch.step(a)
        truncated = self.batch.t >= self.batch.horizon
        info = {"critic_obs": obs[0].copy()}
        return obs[0, : self.batch.actor_obs_dim].copy(), float(reward[0]), False, truncated, info


class PendulumSwingUp(_SingleFromBatch):
    """The nominal swing-up (m = 1 kg, l = g, 30 N m, 400 x 0.05 s) in normalized coordinates."""

    def __init__(self, config: PendulumEnvConfig | None = None) -> None:
        base = config or PendulumEnvConfig()
        super().__init__(PendulumBatchEnv(_one(base)))


class SlungLoadFirstSwing(_SingleFromBatch):
    """The driver-load first-swing task (homogeneous by default; see :mod:`.slung_load`)."""

    def __init__(self, config: SlungLoadEnvConfig | None = None) -> None:
        base = config or SlungLoadEnvConfig()
        super().__init__(SlungLoadBatchEnv(_one(base)))


def _one(cfg: Any) -> Any:
    from dataclasses import replace

    return replace(cfg, n_envs=1)

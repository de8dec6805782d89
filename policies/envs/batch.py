"""The batch-environment contract shared by the trainer, the evaluators and the gym wrappers.

A batch environment steps ``n_envs`` copies of one task as one numpy array.
Episodes are synchronous and of fixed length ``horizon`` (no early
termination: both tasks run their whole horizon), so the trainer resets all
copies at once and treats the horizon as a truncation (it bootstraps).

Observations are float32 ``(n_envs, obs_dim)``. The first ``actor_obs_dim``
columns are what the policy sees; the remaining ones are privileged features
for the critic only (asymmetric actor-critic), e.g. whether the first swing
is over: they make the reward Markov without giving the actor anything it
would not have on the vehicle.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np
from numpy.typing import NDArray

F32 = NDArray[np.float32]
F64 = NDArray[np.float64]


class BatchEnv(Protocol):
    """N copies of a task stepped together; actions are in policy units (normalized)."""

    n_envs: int
    obs_dim: int
    actor_obs_dim: int
    act_dim: int
    action_limit: float
    horizon: int
    t: int
    """Steps taken in the current episode."""
    observation_names: tuple[str, ...]

    def reset(self, rng: np.random.Generator) -> F32:
        """Start new episodes in every copy; returns observations (n_envs, obs_dim)."""
        ...

    def step(self, action: F64 | F32) -> tuple[F32, F64]:
        """Apply actions (n_envs, act_dim), clipped to +-action_limit; returns (obs, reward)."""
        ...

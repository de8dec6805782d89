"""Training environments in normalized coordinates (and their physical baselines).

Two layers: batch environments (:mod:`policies.envs.batch`, :mod:`policies.envs.pendulum`,
:mod:`policies.envs.slung_load`) step N copies as one numpy array, for the DDPG
trainer; :mod:`policies.envs.gym_api` wraps one copy as a ``gymnasium.Env``
(``PendulumSwingUp``, ``SlungLoadFirstSwing``) so that any library can train them.
Dynamics come from :mod:`policies.models`, coordinates from :mod:`policies.homogeneity`.
"""

from policies.envs.batch import BatchEnv
from policies.envs.gym_api import PendulumSwingUp, SlungLoadFirstSwing
from policies.envs.pendulum import PendulumBatchEnv, PendulumEnvConfig
from policies.envs.slung_load import SlungLoadBatchEnv, SlungLoadEnvConfig

__all__ = [
    "BatchEnv",
    "PendulumBatchEnv",
    "PendulumEnvConfig",
    "PendulumSwingUp",
    "SlungLoadBatchEnv",
    "SlungLoadEnvConfig",
    "SlungLoadFirstSwing",
]

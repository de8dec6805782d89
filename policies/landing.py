"""Where a nominal slung-load policy's first swing actually lands, in units of the cable length.

Theorem 2 fixes the load's first-swing path relative to the drone's start in
units of l, whatever the cable length. A trained policy lands near, not
exactly on, its training target ``T = (D + sin 45°, cos 45°)``; the point
where it really passes closest to T, measured once on the nominal normalized
model, is a property of the policy alone. Placing the drone's start at
``target - l P`` (instead of ``target - l T``) then puts the load's path
through the target for every cable length, which is how the paper's flights
placed the quadrotor ("the initial position of the quadrotor is adjusted in
both the x and z positions in order for the load to reach its target").
Pure simulation with :class:`policies.envs.SlungLoadBatchEnv`; no flight data.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from policies.envs.slung_load import SWING_ANGLE_RAD, SlungLoadBatchEnv, SlungLoadEnvConfig
from policies.homogeneity import ActionForm
from policies.runtime import Policy


@dataclass(frozen=True, slots=True)
class FirstSwingPoint:
    """The load's point of closest approach to the training target, units of l from the start."""

    along_nd: float
    """Ahead of the drone's start along the swing axis."""
    down_nd: float
    """Below the drone's start."""
    miss_nd: float
    """Its distance to the training target T (the policy's own evaluation metric)."""
    tau: float
    """When, in scaled time from the start of the swing."""


def first_swing_point(policy: Policy, lag_tau: float = 0.0, max_tau: float = 20.0) -> FirstSwingPoint:
    """Fly ``policy`` once on the nominal normalized driver-load and locate its first-swing point.

    ``lag_tau`` is a first-order lag on the command in scaled time (the
    autopilot's attitude loop, ``lag_s sqrt(g/l)``); 0 flies the ideal model.
    """
    m = policy.manifest
    if m.system != "slung-load" or not m.homogeneous:
        raise ValueError(f"{m.name}: a first-swing point needs a homogeneous slung-load policy")
    steps = math.ceil(max_tau / m.dt_tau)
    env = SlungLoadBatchEnv(
        SlungLoadEnvConfig(n_envs=1, variant="homogeneous", action_form=ActionForm(m.action_form),
                           dt_tau=m.dt_tau, horizon=steps)
    )
    obs = env.reset(np.random.default_rng(0))
    env.set_lag_tau(lag_tau)
    step_nd = float(m.task.get("step_nd", 1.5))
    target = np.array([step_nd + math.sin(SWING_ANGLE_RAD), math.cos(SWING_ANGLE_RAD)])
    best = (math.inf, 0.0, 0.0, 0.0)
    for k in range(steps):
        u = policy.act(obs[0, : env.actor_obs_dim])
        obs, _ = env.step(u[None, :])
        z = env.z()[0]
        point = np.array([z[2] - math.sin(z[0]), math.cos(z[0])])
        d = float(np.linalg.norm(point - target))
        if d < best[0]:
            best = (d, float(point[0]), float(point[1]), (k + 1) * m.dt_tau)
        if bool(env.first_swing_over[0]):
            break
    return FirstSwingPoint(along_nd=best[1], down_nd=best[2], miss_nd=best[0], tau=best[3])

"""The trainer's batched success evaluation equals the trials run one at a time."""

from __future__ import annotations

import math

import numpy as np
import torch

from policies.ddpg import Actor
from policies.evaluation import PolicySpec, pendulum_rollout, pendulum_success_eval
from policies.models import G_M_S2


def test_batched_success_eval_equals_one_trial_at_a_time() -> None:
    torch.manual_seed(4)
    actor = Actor(3, 1, 30.0, out_init=None)

    def act(obs: np.ndarray) -> np.ndarray:
        x = torch.from_numpy(np.ascontiguousarray(obs, dtype=np.float32))
        with torch.no_grad():
            return actor(x).numpy().astype(np.float64)

    spec = PolicySpec(act=act, homogeneous=True, action_limit_nd=30.0, dt_tau=0.05,
                      observation=("cos_theta", "sin_theta", "theta_rate_nd"))
    cases = [(1.0, G_M_S2, 30.0), (2.0, 4.0, 50.0), (1.0, G_M_S2, 50.0)]
    starts = (3.0, -3.0)
    one_by_one = [p for m, length, lim in cases for th0 in (math.pi, *starts)
                  for p in pendulum_rollout(spec, [m], length, [lim], theta0_rad=th0)]
    res = pendulum_success_eval(spec, cases, starts)
    assert res.info == {"swingups": float(sum(p.success for p in one_by_one)), "cases": 9.0}
    assert res.success == all(p.success for p in one_by_one)
    assert math.isclose(res.score, -float(np.mean([p.ts_itae for p in one_by_one])), rel_tol=1e-6)

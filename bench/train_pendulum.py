"""Time to a working swing-up policy: this trainer vs Stable-Baselines3 DDPG; prints ONE JSON object.

    .venv/bin/python bench/train_pendulum.py [--seed S] [--max-minutes M] [--only ours|sb3]
        [--ours-args "--n-step 1 ..."]

Both train the nominal normalized pendulum (:class:`policies.envs.PendulumSwingUp`, the
same dynamics, observation ``[cos, sin, rate]`` and reward) with the same hyperparameters:
the paper's 400-300 networks, Adam 1e-4 (actor) / 1e-3 (critic), gamma 0.99, Gaussian
exploration noise of variance 0.6, batch 256, tau 0.005, 12 800 random warm-up
transitions, PyTorch's default initialisation. They differ where the trainers differ: ours
is exactly ``policies train pendulum`` (16 copies as one numpy batch, half started within
0.2 rad of hanging and half anywhere, 1x-4x the paper's noise, 0.125 updates per
transition, 3-step TD targets, rewards scaled by 0.1 inside the critic); SB3 steps one
environment (started hanging, as the task defines it) and makes one update per transition
(its default, train_freq=1, gradient_steps=1), and its critic concatenates observation and
action (SB3's architecture) instead of the paper's two branches. Both are checked by the
same success evaluation (swing up and hold from hanging down at 30 and 50 N m, plus two
perturbed starts) every 3 200 transitions (ours, half an episode of its 16 copies) / 4 000
transitions (SB3); the clock stops at the first success. The two run at the same time in
two processes (one torch thread each), so that they share the machine's load alike. A
trainer that does not succeed within ``--max-minutes`` is reported with ``success:
false``. This can take long: it is a command, not a test.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import multiprocessing as mp
import platform
import shlex
import time
from typing import Any

import numpy as np
import torch

from policies import ddpg
from policies.envs import PendulumEnvConfig, PendulumSwingUp
from policies.evaluation import PolicySpec, pendulum_success_eval
from policies.models import G_M_S2

CASES = [(1.0, G_M_S2, 30.0), (1.0, G_M_S2, 50.0)]
STARTS = (3.0, -3.0)
LIMIT = 30.0


def _evaluate(act: ddpg.ActorFn) -> ddpg.EvalResult:
    spec = PolicySpec(act=act, homogeneous=True, action_limit_nd=LIMIT, dt_tau=0.05,
                      observation=("cos_theta", "sin_theta", "theta_rate_nd"))
    return pendulum_success_eval(spec, CASES, STARTS)


def run_ours(seed: int, max_s: float, extra: tuple[str, ...] = ()) -> dict[str, Any]:
    """This trainer, set up exactly as ``policies train pendulum [extra]``, until its first success."""
    from policies.commands import _train_setups, train

    parser = argparse.ArgumentParser()
    train.add_arguments(parser)
    args = parser.parse_args(["pendulum", "--seed", str(seed), "--out", "unused",
                              "--no-progress", "--steps", "2000000", *extra])
    setup = _train_setups.make_setup("pendulum", args)
    t0 = time.perf_counter()
    best: dict[str, float] = {"swingups": 0.0, "score": -math.inf}

    def evaluate(act: ddpg.ActorFn) -> ddpg.EvalResult:
        res = _evaluate(act)
        best["swingups"] = max(best["swingups"], res.info["swingups"])
        best["score"] = max(best["score"], res.score)
        if time.perf_counter() - t0 > max_s and not res.success:
            raise TimeoutError
        return res

    cfg = dataclasses.replace(setup.ddpg, stop_after_successes=1)
    try:
        res = ddpg.train(setup.env, cfg, evaluate=evaluate)
    except TimeoutError:
        return {"success": False, "wall_s": round(time.perf_counter() - t0, 1),
                "best_swingups_of_6": best["swingups"], "best_score": round(best["score"], 2)}
    return {"success": res.first_success_env_step is not None,
            "wall_s": res.first_success_wall_s, "env_steps": res.first_success_env_step,
            "updates": res.updates}


def run_sb3(seed: int, max_s: float) -> dict[str, Any]:
    """Stable-Baselines3 DDPG with the same hyperparameters, same evaluation."""
    from stable_baselines3 import DDPG
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.noise import NormalActionNoise

    class TwoRates(DDPG):  # the paper's separate actor and critic learning rates
        def _update_learning_rate(self, optimizers: Any) -> None:
            for g in self.actor.optimizer.param_groups:
                g["lr"] = 1e-4
            for g in self.critic.optimizer.param_groups:
                g["lr"] = 1e-3

    torch.set_num_threads(1)
    env = PendulumSwingUp(PendulumEnvConfig(trig_observation=True))
    model = TwoRates("MlpPolicy", env, learning_rate=1e-3, buffer_size=1_000_000,
                     learning_starts=12_800, batch_size=256, tau=0.005, gamma=0.99,
                     train_freq=1, gradient_steps=1, seed=seed, device="cpu",
                     action_noise=NormalActionNoise(np.zeros(1), np.full(1, math.sqrt(0.6))),
                     policy_kwargs={"net_arch": [400, 300]}, verbose=0)
    found: dict[str, Any] = {}
    best: dict[str, float] = {"swingups": 0.0, "score": -math.inf}
    t0 = time.perf_counter()

    class Check(BaseCallback):
        def _on_step(self) -> bool:
            n = self.num_timesteps
            if n % 4000 != 0 or n < 12_800:
                return time.perf_counter() - t0 < max_s

            def act(obs: np.ndarray) -> np.ndarray:
                with torch.no_grad():
                    a = model.actor(torch.as_tensor(obs, dtype=torch.float32))
                return model.policy.unscale_action(a.numpy()).astype(np.float64)

            res = _evaluate(act)
            best["swingups"] = max(best["swingups"], res.info["swingups"])
            best["score"] = max(best["score"], res.score)
            if res.success:
                found.update(wall_s=round(time.perf_counter() - t0, 1), env_steps=n, updates=n)
                return False
            return time.perf_counter() - t0 < max_s

    model.learn(total_timesteps=2_000_000, callback=Check())
    if not found:
        return {"success": False, "wall_s": round(time.perf_counter() - t0, 1),
                "env_steps": int(model.num_timesteps), "best_swingups_of_6": best["swingups"],
                "best_score": round(best["score"], 2)}
    return {"success": True, **found}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--max-minutes", type=float, default=60.0)
    ap.add_argument("--only", choices=("ours", "sb3"), default=None)
    ap.add_argument("--ours-args", default="", help="extra `policies train pendulum` arguments "
                    "for this trainer, e.g. '--n-step 1' (experiments; recorded in the output)")
    args = ap.parse_args()
    extra = tuple(shlex.split(args.ours_args))
    max_s = args.max_minutes * 60.0
    out: dict[str, Any] = {"bench": "train_pendulum", "seed": args.seed,
                           "max_minutes": args.max_minutes, "torch": torch.__version__,
                           "python": platform.python_version(), "ours_args": list(extra)}
    jobs: dict[str, tuple[Any, tuple[Any, ...]]] = {
        "ours": (run_ours, (args.seed, max_s, extra)), "sb3_ddpg": (run_sb3, (args.seed, max_s))}
    if args.only is not None:
        jobs = {k: v for k, v in jobs.items() if k.startswith(args.only)}
    # the two trainers run at the same time, one process (one torch thread) each
    with mp.get_context("spawn").Pool(len(jobs)) as pool:
        pending = {k: pool.apply_async(fn, fn_args) for k, (fn, fn_args) in jobs.items()}
        for k, res in pending.items():
            out[k] = res.get()
    o, s = out.get("ours", {}), out.get("sb3_ddpg", {})
    if o.get("success") and s.get("wall_s"):
        # a lower bound when SB3 did not succeed within the budget
        out["speedup_wall"] = round(s["wall_s"] / o["wall_s"], 2)
        out["speedup_is_lower_bound"] = not s.get("success", False)
    print(json.dumps(out))


if __name__ == "__main__":
    main()

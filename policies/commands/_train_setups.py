"""What each zoo artifact is trained on: environment, hyperparameters, evaluations, manifest facts.

One :class:`TrainSetup` per artifact name (see :func:`make_setup`); the
``policies train`` command turns it into a run and an artifact.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

from policies import ddpg
from policies.ddpg import ActorFn
from policies.envs.pendulum import PendulumBatchEnv, PendulumEnvConfig
from policies.envs.slung_load import (
    DT_TAU,
    MASS_RATIO,
    STEP_ND,
    SWING_ANGLE_RAD,
    TARGET_ND,
    SlungLoadBatchEnv,
    SlungLoadEnvConfig,
)
from policies.evaluation import (
    EvalResult,
    PolicySpec,
    pendulum_grid,
    pendulum_success_eval,
    pendulum_summary,
    slung_load_lengths,
    slung_load_success_eval,
    spec_from_policy,
)
from policies.homogeneity import ActionForm
from policies.models import G_M_S2
from policies.runtime import Policy

DEFAULT_LAG_TAU_MAX = 0.3


@dataclass
class TrainSetup:
    """Everything ``policies train`` needs for one artifact."""

    env: PendulumBatchEnv | SlungLoadBatchEnv
    ddpg: ddpg.DDPGConfig
    evaluate: Callable[[ActorFn], EvalResult]
    system: str
    action_form: str
    homogeneous: bool
    dt_tau: float
    sample_period_s: float | None
    nominal: dict[str, float]
    validity: dict[str, tuple[float, float]]
    task: dict[str, Any]
    final_evaluation: Callable[[Policy], dict[str, Any]]


START_SPREADS_RAD = (0.2, math.pi)
"""Pendulum start-angle spreads about hanging, dealt to the copies in turn (``--init-angle-noise``)."""


def _cfg(args: argparse.Namespace, steps: int, eval_every: int,
         reward_scale: float = 1.0, n_step: int = 1) -> ddpg.DDPGConfig:
    return ddpg.DDPGConfig(
        reward_scale=reward_scale if args.reward_scale is None else args.reward_scale,
        n_step=n_step if args.n_step is None else args.n_step,
        seed=args.seed, total_env_steps=args.steps or steps,
        updates_per_env_step=args.updates_per_step or 0.125, batch_size=args.batch_size,
        eval_every_env_steps=args.eval_every or eval_every,
        stop_after_successes=args.stop_after_successes, progress=not args.no_progress,
        learning_starts=12_800)


def _pendulum(args: argparse.Namespace, dr: bool) -> TrainSetup:
    # Updates are the cost and copies started alike stay alike: 16 copies at 0.125 updates per
    # transition (800 updates per episode), exploring with 1x..4x the paper's noise; evaluated
    # every half episode (200 batch steps: the batched evaluation costs about 1 % of the
    # updates in between), so a policy that works is found soon after it does; rewards scaled
    # by 0.1 inside the critic (Q of order -100 instead of -1000 hanging down, for the critic
    # to fit at Adam's step size). Half the copies start within 0.2 rad of hanging, half
    # anywhere on the circle (rates within 0.2); the evaluation starts exactly hanging. The
    # copies that start near the top teach the critic the balance early and the swing-up is
    # learnt towards it; those near hanging keep the task's own start in the data (with
    # starts anywhere alone, one seed held 4 of the 6 evaluation cases for 150 000
    # transitions). TD targets over 3 transitions carry the reward of reaching the top back
    # to the swing sooner. First swing-up (bench/train_pendulum.py --only ours, seeds
    # 0/1/2, on the 2.25 GHz EPYC): 19 202 / 28 802 / 29 602 updates with starts within
    # 0.2 rad and one-step targets; 12 402 / 13 602 / 12 402 with starts anywhere; 6 402 /
    # 10 802 / none by 23 202 with starts anywhere and 3-step targets; 6 402 / 7 202 / 4 802
    # (seed 3: 13 202) with these defaults (see README).
    n_envs = args.n_envs or 16
    angle_noise = START_SPREADS_RAD if args.init_angle_noise is None else tuple(args.init_angle_noise)
    env = PendulumBatchEnv(PendulumEnvConfig(n_envs=n_envs, domain_randomization=dr,
                                             trig_observation=not args.angle_obs,
                                             init_angle_noise_rad=angle_noise,
                                             init_rate_noise=0.2))
    cfg = replace(_cfg(args, 400_000, 200 * n_envs, reward_scale=0.1, n_step=3),
                  actor_out_init=None, noise_spread=4.0)

    def spec(act: ddpg.ActorFn) -> PolicySpec:
        return PolicySpec(act=act, homogeneous=not dr, action_limit_nd=env.action_limit,
                          dt_tau=0.05, sample_period_s=0.05 if dr else None,
                          observation=env.observation_names)

    if dr:
        cases = [(0.5, 6.0, 30.0), (1.5, 7.0, 30.0), (2.5, 8.0, 30.0), (0.5, 8.0, 30.0),
                 (2.5, 6.0, 30.0)]
        starts: tuple[float, ...] = ()
    else:
        cases = [(1.0, G_M_S2, 30.0), (1.0, G_M_S2, 50.0)]
        starts = (3.0, -3.0)

    def evaluate(act: ddpg.ActorFn) -> EvalResult:
        return pendulum_success_eval(spec(act), cases, starts)

    def final(pol: Policy) -> dict[str, Any]:
        s = spec_from_policy(pol)
        return {"grid_scaled_limit": pendulum_summary(pendulum_grid(s)),
                "grid_fixed_50nm": pendulum_summary(pendulum_grid(s, torque_limit=50.0)),
                "nominal_30nm": pendulum_summary(pendulum_grid(s, [1.0], [G_M_S2], 30.0))}

    validity = ({"cable_length_m": (6.0, 8.0), "mass_kg": (0.5, 2.5)} if dr
                else {"cable_length_m": (0.1, 100.0), "mass_kg": (0.01, 100.0)})
    return TrainSetup(
        env=env, ddpg=cfg, evaluate=evaluate, system="pendulum", action_form="torque",
        homogeneous=not dr, dt_tau=0.05, sample_period_s=0.05 if dr else None,
        nominal={"mass_kg": 1.0, "cable_length_m": G_M_S2, "g_m_s2": G_M_S2,
                 "torque_limit_nm": 30.0},
        validity=validity, task={"episode_tau": 20.0, "start_theta_rad": math.pi},
        final_evaluation=final)


def _slung(args: argparse.Namespace, variant: str, form: ActionForm) -> TrainSetup:
    lag_max = 0.0
    if variant == "homogeneous" and form is ActionForm.ACCELERATION:
        lag_max = DEFAULT_LAG_TAU_MAX if args.lag_tau_max is None else args.lag_tau_max
    env_cfg = SlungLoadEnvConfig(n_envs=args.n_envs or 32, variant=variant, action_form=form,
                                 lag_tau_range=(0.0, lag_max))
    env = SlungLoadBatchEnv(env_cfg)
    # the paper's noise variance 0.6 (a standard deviation of 0.77, more than the 0.5 g limit
    # of the acceleration: near bang-bang exploration, which this task learns from; a noise of
    # 10 % of the limit left the policy standing still), decaying linearly to 5 % of the limit
    lim = env.action_limit
    cfg = replace(_cfg(args, 200_000, 2 * env_cfg.horizon * env_cfg.n_envs),
                  noise_variance_final=min(0.6, (0.05 * lim) ** 2))
    hom = variant == "homogeneous"

    def spec(act: ddpg.ActorFn) -> PolicySpec:
        return PolicySpec(act=act, homogeneous=hom, action_limit_nd=env.action_limit,
                          dt_tau=DT_TAU, sample_period_s=None if hom else env_cfg.dt_s,
                          action_form=form.value, variant="homogeneous" if hom else "plain")

    lengths = [0.3, 0.65, 1.0] if variant == "dr" else [0.5]
    lags = (0.0, 0.05) if lag_max > 0.0 else (0.0,)

    def evaluate(act: ddpg.ActorFn) -> EvalResult:
        return slung_load_success_eval(spec(act), lengths, lags)

    def final(pol: Policy) -> dict[str, Any]:
        s = spec_from_policy(pol)
        out: dict[str, Any] = {}
        for lag in (0.0, 0.07):
            rows = slung_load_lengths(s, lag_s=lag)
            out[f"lag_{lag:.2f}s"] = {
                f"{p.cable_length_m:g}m": {"closest_approach_m": round(p.closest_approach_m, 5),
                                           "closest_approach_nd": round(p.closest_approach_nd, 5),
                                           "settle_x_error_nd": round(p.settle_x_error_nd, 4)}
                for p in rows}
        return out

    if variant == "homogeneous":
        validity = {"cable_length_m": (0.1, 5.0)}
        validity["mass_ratio"] = ((0.0, 0.5) if form is ActionForm.ACCELERATION
                                  else (MASS_RATIO, MASS_RATIO))
    elif variant == "plain":
        validity = {"cable_length_m": (0.5, 0.5), "mass_ratio": (MASS_RATIO, MASS_RATIO)}
    else:
        validity = {"cable_length_m": env_cfg.length_range_m,
                    "mass_ratio": (MASS_RATIO, MASS_RATIO)}
    task: dict[str, Any] = {"step_nd": STEP_ND, "swing_angle_deg": math.degrees(SWING_ANGLE_RAD),
                            "target_x_nd": TARGET_ND[0], "target_z_nd": TARGET_ND[1],
                            "episode_tau": 20.0}
    if lag_max > 0.0:
        task["lag_tau_range"] = [0.0, lag_max]
    return TrainSetup(
        env=env, ddpg=cfg, evaluate=evaluate, system="slung-load", action_form=form.value,
        homogeneous=hom, dt_tau=DT_TAU, sample_period_s=None if hom else env_cfg.dt_s,
        nominal={"cable_length_m": env_cfg.cable_length_m, "drone_mass_kg": env_cfg.drone_mass_kg,
                 "load_mass_kg": env_cfg.load_mass_kg, "mass_ratio": MASS_RATIO,
                 "g_m_s2": G_M_S2, "accel_limit_g": env_cfg.accel_limit_g},
        validity=validity, task=task, final_evaluation=final)


def make_setup(name: str, args: argparse.Namespace) -> TrainSetup:
    """The setup of a zoo artifact name."""
    if name in ("pendulum", "pendulum_dr"):
        return _pendulum(args, dr=name == "pendulum_dr")
    table = {"slung_load_accel": ("homogeneous", ActionForm.ACCELERATION),
             "slung_load_force": ("homogeneous", ActionForm.FORCE),
             "slung_load_plain": ("plain", ActionForm.ACCELERATION),
             "slung_load_dr": ("dr", ActionForm.ACCELERATION)}
    if name not in table:
        raise ValueError(f"unknown artifact name {name!r}")
    return _slung(args, *table[name])


__all__ = ["TrainSetup", "make_setup", "replace"]

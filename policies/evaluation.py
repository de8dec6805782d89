"""Closed-loop evaluation of nominal, DR and plain policies on the physical models.

A policy is evaluated in the physical system at given parameters: a homogeneous
one through Theorem 1 / 2 (observation ``z``, physical period ``dt_tau / zeta``,
the action saturated in normalized units, then scaled), a baseline in physical
coordinates at its own fixed period. The same functions serve the trainer's
periodic success evaluation (:func:`pendulum_success_eval`,
:func:`slung_load_success_eval`) and the ``policies eval`` command.

Pendulum metrics (episode of 20 normalized seconds from hanging down): success
= ``|theta| < 0.1 rad`` over the last 25 % of the episode; TS-ITAE
(:func:`policies.homogeneity.itae`, over the wrapped angle); peak torque (N m).
Slung-load metric: the load's closest approach to the target during its first
swing (metres and units of l), and how well it settles.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field

import numpy as np
from numpy.typing import NDArray

from policies.envs.pendulum import pendulum_observation
from policies.envs.slung_load import SlungLoadBatchEnv, SlungLoadEnvConfig
from policies.homogeneity import ActionForm, PendulumHomogeneity, itae, wrap_angle
from policies.models import G_M_S2, PendulumParams, pendulum_rhs, rk4_step
from policies.runtime import Policy

ActFn = Callable[[NDArray[np.float32]], NDArray[np.float64]]

PENDULUM_MASSES_KG: tuple[float, ...] = (0.5, 1.0, 2.0, 3.0)
PENDULUM_LENGTHS_M: tuple[float, ...] = (1.0, 4.0, 7.0, 8.0, G_M_S2, 20.0)
SLUNG_LENGTHS_M: tuple[float, ...] = (0.3, 0.5, 0.75, 1.0, 1.5, 2.0)
EPISODE_TAU: float = 20.0
SUCCESS_ANGLE_RAD: float = 0.1


@dataclass(frozen=True)
class EvalResult:
    """Outcome of one success evaluation: ``success`` gates, ``score`` ranks (higher is better)."""

    success: bool
    score: float
    info: dict[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class PolicySpec:
    """How to run a policy: a batched act function and the manifest facts that matter."""

    act: ActFn
    """Observations (n, n_obs) float32 -> actions (n, n_act) in the policy's units."""
    homogeneous: bool
    action_limit_nd: float
    dt_tau: float
    """Normalized sample period (homogeneous policies)."""
    sample_period_s: float | None = None
    """Fixed physical period (baselines)."""
    observation: tuple[str, ...] = ("theta", "theta_rate_nd")
    """Observation layout (pendulum: see :func:`policies.envs.pendulum.pendulum_observation`)."""
    action_form: str = "torque"
    variant: str = "homogeneous"
    """Slung load: homogeneous | plain | dr (which observation layout the policy expects)."""


# --------------------------------------------------------------------------- pendulum


@dataclass(frozen=True)
class PendulumPoint:
    """One grid point of the pendulum evaluation."""

    mass_kg: float
    length_m: float
    torque_limit_nm: float
    success: bool
    ts_itae: float
    peak_torque_nm: float
    final_abs_theta_rad: float


def pendulum_rollout(spec: PolicySpec, masses_kg: Sequence[float], length_m: float,
                     torque_limits_nm: Sequence[float],
                     theta0_rad: float | Sequence[float] = math.pi,
                     episode_tau: float = EPISODE_TAU) -> list[PendulumPoint]:
    """Swing-ups at one length, one copy per mass (batched), from ``theta0`` at rest.

    ``theta0_rad`` is one start for all copies or one per copy.
    """
    m = np.asarray(masses_kg, dtype=np.float64)
    lim = np.asarray(torque_limits_nm, dtype=np.float64)
    n = m.shape[0]
    th0 = np.broadcast_to(np.asarray(theta0_rad, dtype=np.float64), (n,))
    hom = [PendulumHomogeneity(m_kg=float(mi), l_m=length_m) for mi in m]
    zeta = hom[0].zeta
    if spec.homogeneous:
        dt_s = hom[0].sample_period_s(spec.dt_tau)
        scale = np.array([h.control_scale for h in hom])
        lim_nd = np.minimum(lim / scale, spec.action_limit_nd)
    else:
        if spec.sample_period_s is None:
            raise ValueError("a non-homogeneous policy needs a fixed sample period")
        dt_s, scale = spec.sample_period_s, np.ones(n)
        lim_nd = np.minimum(lim, spec.action_limit_nd)
    steps = round(episode_tau / (dt_s * zeta))
    x = np.zeros((n, 2))
    x[:, 0] = th0
    params = PendulumParams(m_kg=m, l_m=length_m)
    thetas = np.zeros((steps + 1, n))
    thetas[0] = wrap_angle(x[:, 0])
    peak = np.zeros(n)
    for k in range(steps):
        obs = pendulum_observation(x, spec.observation, zeta)
        u_nd = np.clip(spec.act(obs)[:, 0], -lim_nd, lim_nd)
        u = u_nd * scale
        peak = np.maximum(peak, np.abs(u))
        x = rk4_step(pendulum_rhs, x, u, dt_s, params, 2)
        thetas[k + 1] = wrap_angle(x[:, 0])
    tau = np.asarray(np.arange(steps + 1) * dt_s * zeta, dtype=np.float64)
    cost = itae(tau, thetas)
    tail = thetas[math.floor(0.75 * steps):]
    ok = np.all(np.abs(tail) < SUCCESS_ANGLE_RAD, axis=0)
    return [PendulumPoint(float(m[i]), float(length_m), float(lim[i]), bool(ok[i]),
                          float(cost[i]), float(peak[i]), float(abs(thetas[-1, i])))
            for i in range(n)]


def pendulum_grid(spec: PolicySpec, masses_kg: Sequence[float] = PENDULUM_MASSES_KG,
                  lengths_m: Sequence[float] = PENDULUM_LENGTHS_M,
                  torque_limit: str | float = "scaled",
                  training_limit_nm: float = 30.0) -> list[PendulumPoint]:
    """The m x l grid; ``torque_limit`` is "scaled" (30 m l / g N m) or a fixed value in N m."""
    out: list[PendulumPoint] = []
    for length in lengths_m:
        if torque_limit == "scaled":
            lims = [training_limit_nm * mi * length / G_M_S2 for mi in masses_kg]
        else:
            lims = [float(torque_limit)] * len(masses_kg)
        out.extend(pendulum_rollout(spec, masses_kg, float(length), lims))
    return out


def pendulum_summary(points: Sequence[PendulumPoint]) -> dict[str, float]:
    """Success count and the relative TS-ITAE spread ``(max - min) / mean`` over successes."""
    ok = [p for p in points if p.success]
    costs = np.array([p.ts_itae for p in ok])
    spread = float((costs.max() - costs.min()) / costs.mean()) if costs.size else float("nan")
    return {"points": float(len(points)), "successes": float(len(ok)),
            "ts_itae_mean": float(costs.mean()) if costs.size else float("nan"),
            "ts_itae_spread": spread}


def pendulum_success_eval(spec: PolicySpec, cases: Sequence[tuple[float, float, float]],
                          extra_starts: Sequence[float] = ()) -> EvalResult:
    """Trainer evaluation: every (m, l, limit N m) case swings up from hanging (and ``extra_starts``).

    The trials at one length are one batch (one policy call per step for all of
    them): the trainer calls this often, and a batch costs little more than one trial.
    """
    runs: dict[float, list[tuple[float, float, float]]] = {}
    for m, length, lim in cases:
        for th0 in (math.pi, *extra_starts):
            runs.setdefault(float(length), []).append((m, lim, th0))
    pts: list[PendulumPoint] = []
    for length, trials in runs.items():
        ms, lims, th0s = zip(*trials, strict=True)
        pts.extend(pendulum_rollout(spec, ms, length, lims, theta0_rad=th0s))
    ok = all(p.success for p in pts)
    score = -float(np.mean([p.ts_itae for p in pts]))
    return EvalResult(ok, score, {"swingups": float(sum(p.success for p in pts)),
                                  "cases": float(len(pts))})


# --------------------------------------------------------------------------- slung load


@dataclass(frozen=True)
class SlungPoint:
    """One cable length of the slung-load first-swing evaluation."""

    cable_length_m: float
    closest_approach_m: float
    closest_approach_nd: float
    settle_x_error_nd: float
    settle_theta_rad: float
    peak_accel_g: float
    lag_s: float


def slung_load_rollout(spec: PolicySpec, length_m: float, lag_s: float = 0.0,
                       episode_tau: float = EPISODE_TAU) -> SlungPoint:
    """One first-swing trial at ``length_m`` (driver-load model), optional action lag (s)."""
    form = ActionForm(spec.action_form)
    zeta = math.sqrt(G_M_S2 / length_m)
    if spec.homogeneous:
        steps = round(episode_tau / spec.dt_tau)
        cfg = SlungLoadEnvConfig(n_envs=1, variant="homogeneous", action_form=form,
                                 dt_tau=spec.dt_tau, horizon=steps)
    else:
        if spec.sample_period_s is None:
            raise ValueError("a non-homogeneous policy needs a fixed sample period")
        steps = round(episode_tau / (spec.sample_period_s * zeta))
        cfg = SlungLoadEnvConfig(n_envs=1, variant=spec.variant, action_form=form,
                                 dt_s=spec.sample_period_s, horizon=steps)
    env = SlungLoadBatchEnv(cfg)
    env.set_cable_length(length_m)
    obs = env.reset(np.random.default_rng(0))
    env.set_lag_tau(lag_s * zeta)
    peak = 0.0
    mu = cfg.load_mass_kg / (cfg.load_mass_kg + cfg.drone_mass_kg)
    for _ in range(steps):
        u = np.clip(spec.act(obs[:, : env.actor_obs_dim]), -spec.action_limit_nd,
                    spec.action_limit_nd)
        peak = max(peak, float(np.abs(u).max()) * (mu if env.is_force else 1.0))
        obs, _ = env.step(u)
    z = env.z()[0]
    d = float(env.closest_approach_nd[0])
    return SlungPoint(length_m, d * length_m, d, abs(float(z[2]) - cfg.step_nd), abs(float(z[0])),
                      peak, lag_s)


def slung_load_lengths(spec: PolicySpec, lengths_m: Sequence[float] = SLUNG_LENGTHS_M,
                       lag_s: float = 0.0) -> list[SlungPoint]:
    """The per-length table."""
    return [slung_load_rollout(spec, float(length), lag_s) for length in lengths_m]


def slung_load_success_eval(spec: PolicySpec, lengths_m: Sequence[float],
                            lags_s: Sequence[float] = (0.0,)) -> EvalResult:
    """Trainer evaluation: closest approach < 0.05 l, then settled (0.15 l, 0.15 rad)."""
    pts = [slung_load_rollout(spec, length, lag) for length in lengths_m for lag in lags_s]
    ok = all(p.closest_approach_nd < 0.05 and p.settle_x_error_nd < 0.15
             and p.settle_theta_rad < 0.15 for p in pts)
    score = -float(np.mean([p.closest_approach_nd + 0.2 * (p.settle_x_error_nd
                                                           + p.settle_theta_rad) for p in pts]))
    return EvalResult(ok, score, {"closest_nd_max": max(p.closest_approach_nd for p in pts),
                                  "settle_x_max": max(p.settle_x_error_nd for p in pts)})


def spec_from_policy(pol: Policy) -> PolicySpec:
    """A :class:`PolicySpec` for a loaded numpy policy (its manifest says how to run it)."""
    m = pol.manifest
    return PolicySpec(act=pol.act_batch, homogeneous=m.homogeneous,
                      action_limit_nd=m.action_limit_nd, dt_tau=m.dt_tau,
                      sample_period_s=m.sample_period_s, observation=m.observation,
                      action_form=m.action_form,
                      variant="homogeneous" if m.homogeneous else "plain")


def as_dicts(points: Sequence[PendulumPoint | SlungPoint]) -> list[dict[str, float | bool]]:
    """JSON-ready rows."""
    return [asdict(p) for p in points]

"""Batch and gymnasium environments: dynamics from policies.models, homogeneity, rewards."""

from __future__ import annotations

import math

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from policies.envs import (
    PendulumBatchEnv,
    PendulumEnvConfig,
    PendulumSwingUp,
    SlungLoadBatchEnv,
    SlungLoadEnvConfig,
    SlungLoadFirstSwing,
)
from policies.envs.slung_load import MASS_RATIO, TARGET_ND
from policies.homogeneity import ActionForm
from policies.models import PendulumParams, pendulum_rhs, rk4_step


def test_pendulum_starts_hanging_and_follows_eqab() -> None:
    env = PendulumBatchEnv(PendulumEnvConfig(n_envs=3))
    obs = env.reset(np.random.default_rng(0))
    np.testing.assert_allclose(np.abs(obs[:, 0]), math.pi, atol=1e-6)
    np.testing.assert_allclose(obs[:, 1], 0.0)
    u = np.array([[10.0], [-40.0], [0.0]])
    x_ref = rk4_step(pendulum_rhs, np.array([[math.pi, 0.0]] * 3), np.array([10.0, -30.0, 0.0]),
                     0.05, PendulumParams(), 2)
    obs, r = env.step(u)
    np.testing.assert_allclose(env.state, x_ref, atol=1e-12)
    th = (x_ref[:, 0] + math.pi) % (2 * math.pi) - math.pi
    r_ref = -(th**2 + 0.1 * x_ref[:, 1] ** 2 + 0.0001 * np.array([10.0, -30.0, 0.0]) ** 2)
    np.testing.assert_allclose(r, r_ref, rtol=1e-5)


def test_pendulum_start_spreads_are_dealt_to_the_copies_in_turn() -> None:
    """(0.2, pi): even copies start within 0.2 rad of hanging, odd ones anywhere on the circle."""
    env = PendulumBatchEnv(PendulumEnvConfig(n_envs=400, init_angle_noise_rad=(0.2, math.pi)))
    rng = np.random.default_rng(4)
    env.reset(rng)
    off = np.abs(env.state[:, 0] - math.pi)
    assert off[0::2].max() <= 0.2 and off[1::2].max() > 2.5
    same = PendulumBatchEnv(PendulumEnvConfig(n_envs=400, init_angle_noise_rad=0.2))
    same.reset(np.random.default_rng(4))
    one = PendulumBatchEnv(PendulumEnvConfig(n_envs=400, init_angle_noise_rad=(0.2,)))
    one.reset(np.random.default_rng(4))
    np.testing.assert_array_equal(same.state, one.state)  # a 1-tuple is the scalar
    for bad in ((), (-0.1,), (float("nan"), 1.0)):
        with pytest.raises(ValueError, match="init_angle_noise_rad"):
            PendulumBatchEnv(PendulumEnvConfig(n_envs=4, init_angle_noise_rad=bad))


def test_pendulum_dr_draws_parameters_in_range() -> None:
    env = PendulumBatchEnv(PendulumEnvConfig(n_envs=200, domain_randomization=True))
    obs = env.reset(np.random.default_rng(1))
    m, l7 = obs[:, 2], obs[:, 3]
    assert m.min() >= 0.5 and m.max() <= 2.5
    assert l7.min() >= 6.0 / 7 - 1e-6 and l7.max() <= 8.0 / 7 + 1e-6
    assert env.observation_names == ("theta", "theta_rate_rad_s")


def _bang(env: SlungLoadBatchEnv, n: int) -> list[np.ndarray]:
    zs = []
    for k in range(n):
        a = 0.5 if k < 20 else (-0.5 if k < 40 else 0.1 * math.sin(k))
        lim = env.action_limit / 0.5
        env.step(np.full((env.n_envs, 1), a * lim))
        zs.append(env.z())
    return zs


@pytest.mark.parametrize("form", [ActionForm.ACCELERATION, ActionForm.FORCE])
def test_slung_homogeneous_env_is_length_invariant(form: ActionForm) -> None:
    runs = []
    for length in (0.3, 2.0):
        env = SlungLoadBatchEnv(SlungLoadEnvConfig(n_envs=1, action_form=form))
        env.set_cable_length(length)
        env.reset(np.random.default_rng(0))
        runs.append(np.array(_bang(env, 120)))
    np.testing.assert_allclose(runs[0], runs[1], atol=1e-9)
    assert np.abs(runs[0][:, 0, 0]).max() > 0.3  # the load did swing


def test_force_limit_matches_accel_limit() -> None:
    env = SlungLoadBatchEnv(SlungLoadEnvConfig(n_envs=1, action_form=ActionForm.FORCE))
    assert env.action_limit == pytest.approx(0.5 / MASS_RATIO)


@pytest.mark.parametrize("potential", [False, True])
def test_first_swing_return(potential: bool) -> None:
    env = SlungLoadBatchEnv(SlungLoadEnvConfig(n_envs=2, reward_effort_c=0.0,
                                               reward_settle_w=0.0, potential_reward=potential))
    env.reset(np.random.default_rng(0))
    d0 = env.load_distance_nd()[0]
    assert d0 == pytest.approx(math.hypot(TARGET_ND[0], 1.0 - TARGET_ND[1]))
    total = np.zeros(2)
    d_end = d0
    for k in range(226):
        a = 0.5 if k < 20 else (-0.5 if k < 40 else 0.0)
        was_first = not env.first_swing_over[0]
        _, r = env.step(np.full((2, 1), a))
        total += r
        if was_first:
            d_end = env.load_distance_nd()
    assert env.first_swing_over.all()
    d_ref = d_end if potential else env.closest_approach_nd
    np.testing.assert_allclose(total, 10.0 * (d0 - d_ref), rtol=1e-9)
    assert env.closest_approach_nd[0] < 0.2 and np.all(env.closest_approach_nd <= d_end)


def test_plain_env_observes_metres_and_target_offset() -> None:
    env = SlungLoadBatchEnv(SlungLoadEnvConfig(n_envs=1, variant="plain"))
    obs = env.reset(np.random.default_rng(0))
    assert env.observation_names[-2:] == ("target_dx_m", "target_dz_m")
    np.testing.assert_allclose(obs[0, 4:6], 0.5 * np.array(TARGET_ND), rtol=1e-6)
    assert env.dt_s == pytest.approx(0.02)
    with pytest.raises(ValueError):
        SlungLoadBatchEnv(SlungLoadEnvConfig(variant="plain", action_form=ActionForm.FORCE))


def test_dr_env_draws_lengths() -> None:
    env = SlungLoadBatchEnv(SlungLoadEnvConfig(n_envs=100, variant="dr"))
    env.reset(np.random.default_rng(0))
    lengths = env.cable_length_m
    assert lengths.min() >= 0.3 and lengths.max() <= 1.0 and np.ptp(lengths) > 0.3


def test_action_lag_is_first_order() -> None:
    env = SlungLoadBatchEnv(SlungLoadEnvConfig(n_envs=1))
    env.reset(np.random.default_rng(0))
    env.set_lag_tau(0.5)
    dt = env.config.dt_tau
    applied = [float(env._applied_action(np.array([1.0]), np.array([dt]))[0]) for _ in range(40)]
    assert 0.0 < applied[0] < applied[10] < applied[-1] < 1.0
    # the state after n periods is exactly 1 - exp(-n dt / T)
    assert float(env._u_lag[0]) == pytest.approx(1.0 - math.exp(-40 * dt / 0.5), rel=1e-12)


# the action space is the task's own units (30 N m, the paper's limit) and the rates are
# unbounded: check_env's advice for other libraries' defaults, not a fault of the environment
@pytest.mark.filterwarnings("ignore:.*symmetric and normalized space:UserWarning")
@pytest.mark.filterwarnings("ignore:.*(minimum|maximum) value is -?infinity:UserWarning")
def test_gymnasium_wrappers_pass_check_env() -> None:
    for env in (PendulumSwingUp(), SlungLoadFirstSwing()):
        check_env(env, skip_render_check=True)
        obs, info = env.reset(seed=3)
        assert obs.shape == env.observation_space.shape
        assert "critic_obs" in info
        steps = 0
        truncated = False
        while not truncated:
            obs, r, term, truncated, info = env.step(env.action_space.sample())
            steps += 1
            assert not term and math.isfinite(r)
        assert steps == env.unwrapped.batch.horizon

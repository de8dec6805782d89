"""DDPG smoke test: a few thousand steps, deterministic with a seed, the critic's loss falls."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import torch

from policies.ddpg import Actor, Critic, DDPGAgent, DDPGConfig, NStepReturns, ReplayBuffer, train
from policies.envs import PendulumBatchEnv, PendulumEnvConfig
from policies.evaluation import EvalResult


def _run(seed: int, n_step: int = 1) -> tuple[list[float], dict[str, np.ndarray], list[EvalResult]]:
    env = PendulumBatchEnv(PendulumEnvConfig(n_envs=8, horizon=100))
    cfg = DDPGConfig(seed=seed, total_env_steps=3200, learning_starts=800, batch_size=64,
                     updates_per_env_step=0.25, eval_every_env_steps=1600, progress=False,
                     n_step=n_step)
    seen: list[EvalResult] = []

    def evaluate(act):  # type: ignore[no-untyped-def]
        obs = np.array([[np.pi, 0.0], [0.1, 0.0]], dtype=np.float32)
        res = EvalResult(success=False, score=-float(np.abs(act(obs)).sum()))
        seen.append(res)
        return res

    res = train(env, cfg, evaluate=evaluate)
    assert res.env_steps == 3200 and abs(res.updates - 600) <= 8
    return res.critic_losses, res.actor.layers_numpy(), seen


@pytest.mark.parametrize("n_step", [1, 3])
def test_train_is_deterministic_and_the_critic_learns(n_step: int) -> None:
    losses_a, w_a, evals = _run(5, n_step)
    losses_b, w_b, _ = _run(5, n_step)
    assert losses_a == losses_b
    for k in w_a:
        np.testing.assert_array_equal(w_a[k], w_b[k])
    assert len(evals) == 2
    early, late = np.mean(losses_a[:50]), np.mean(losses_a[-50:])
    assert late < 0.5 * early, (early, late)


def test_networks_have_the_papers_shapes() -> None:
    actor, critic = Actor(4, 1, 0.5), Critic(7, 1)
    assert [tuple(p.shape) for p in actor.parameters()] == [
        (400, 4), (400,), (300, 400), (300,), (1, 300), (1,)]
    assert tuple(critic.a1.weight.shape) == (300, 1)
    assert tuple(critic.o2.weight.shape) == (300, 400)
    with torch.no_grad():
        out = actor(torch.full((3, 4), 100.0))
    assert float(out.abs().max()) <= 0.5 + 1e-6
    assert tuple(critic(torch.zeros(3, 7), torch.zeros(3, 1)).shape) == (3, 1)


def test_replay_buffer_wraps() -> None:
    buf = ReplayBuffer(5, 2, 1)
    for i in range(3):
        n = 2
        o = np.full((n, 2), i, dtype=np.float32)
        buf.add_batch(o, np.zeros((n, 1)), np.full(n, float(i)), o, np.ones(n))
    assert buf.size == 5
    assert sorted(buf.rew[:, 0].tolist()) == [0.0, 1.0, 1.0, 2.0, 2.0]
    batch = buf.sample(np.random.default_rng(0), 4)
    assert tuple(batch[0].shape) == (4, 2) and batch[0].dtype == torch.float32


def test_update_takes_both_gradients_at_the_critic_before_its_step() -> None:
    """The joint pass gives the critic its TD gradient alone and the actor dQ/da through the
    critic as it was before the critic's step (a large critic step that moves the critic; the
    actor's rate 0 keeps the actor where its reference was taken; the grads remain after the
    step). Taken after the critic's step, the actor's gradient would differ."""
    torch.manual_seed(1)
    env = PendulumBatchEnv(PendulumEnvConfig(n_envs=4, domain_randomization=True))
    cfg = DDPGConfig(seed=1, actor_lr=0.0, critic_lr=0.05, progress=False)
    agent = DDPGAgent(env, cfg)
    k = env.actor_obs_dim
    gen = torch.Generator().manual_seed(2)
    obs = torch.randn(32, env.obs_dim, generator=gen)
    next_obs = torch.randn(32, env.obs_dim, generator=gen)
    act, rew = torch.randn(32, 1, generator=gen), torch.randn(32, 1, generator=gen)
    discount = torch.full((32, 1), cfg.gamma)  # the buffer's gamma^k of a one-step transition
    ref_c, ref_a = copy.deepcopy(agent.critic), copy.deepcopy(agent.actor)
    with torch.no_grad():
        y = rew + cfg.gamma * agent.critic_t(next_obs, agent.actor_t(next_obs[:, :k]))
    torch.nn.functional.mse_loss(ref_c(obs, act), y).backward()
    (-ref_c(obs, ref_a(obs[:, :k])).mean()).backward()  # also reaches ref_c: only ref_a is read
    agent.update((obs, act, rew, next_obs, discount))
    for p, q in zip(agent.actor.parameters(), ref_a.parameters(), strict=True):
        assert p.grad is not None and q.grad is not None
        torch.testing.assert_close(p.grad, q.grad, rtol=1e-5, atol=1e-7)
    ref_c.zero_grad()
    torch.nn.functional.mse_loss(ref_c(obs, act), y).backward()
    for p, q in zip(agent.critic.parameters(), ref_c.parameters(), strict=True):
        assert p.grad is not None and q.grad is not None
        torch.testing.assert_close(p.grad, q.grad, rtol=1e-5, atol=1e-7)


def test_n_step_returns_sum_discounted_rewards_and_flush_at_the_episode_end() -> None:
    """n = 3 over a 5-step episode of 2 copies: three full transitions, then two shorter ones."""
    gamma = 0.9
    acc = NStepReturns(3, gamma)
    obs = [np.full((2, 1), float(t)) for t in range(6)]  # obs[t]: the state before step t
    rew = [np.array([1.0, 10.0]) * (t + 1) for t in range(5)]
    out = []
    for t in range(5):
        out += acc.push(obs[t], obs[t] + 0.5, rew[t], obs[t + 1], episode_end=t == 4)
    assert len(out) == 5
    for start, (o, a, r, nxt, disc) in enumerate(out):
        k = min(3, 5 - start)
        np.testing.assert_array_equal(o, obs[start])
        np.testing.assert_array_equal(a, obs[start] + 0.5)
        np.testing.assert_allclose(r, sum(gamma**i * rew[start + i] for i in range(k)))
        np.testing.assert_array_equal(nxt, obs[min(start + 3, 5)])
        assert disc == pytest.approx(gamma**k)
    assert acc.push(obs[0], obs[0], rew[0], obs[1], episode_end=False) == []  # a new episode


def test_one_step_returns_are_the_plain_transitions() -> None:
    acc = NStepReturns(1, 0.99)
    o, a, r, n = np.ones((2, 3)), np.zeros((2, 1)), np.array([-1.0, -2.0]), np.full((2, 3), 2.0)
    [(o1, a1, r1, n1, d1)] = acc.push(o, a, r, n, episode_end=False)
    np.testing.assert_array_equal(o1, o)
    np.testing.assert_array_equal(a1, a)
    np.testing.assert_array_equal(r1, r)
    np.testing.assert_array_equal(n1, n)
    assert d1 == 0.99
    with pytest.raises(ValueError, match="n_step"):
        NStepReturns(0, 0.99)

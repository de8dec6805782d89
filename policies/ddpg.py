"""DDPG (Lillicrap et al.) with the paper's networks, over a batch of numpy environments.

One readable file in the style of CleanRL's ``ddpg_continuous_action.py``, but
importable: :class:`DDPGConfig` holds every hyperparameter, :func:`train` runs
the loop and returns the checkpoint chosen by the periodic success evaluation
(not the last one: swing-up policies are seen to lose their balance again
after they first succeed).

Networks (section "Model Training"): actor ``obs -> 400 -> ReLU -> 300 -> ReLU
-> act -> tanh -> x action_limit``; critic with an observation branch
``obs -> 400 -> ReLU -> 300`` and an action branch ``act -> 300``, summed,
ReLU, linear output. Adam 1e-4 (actor) / 1e-3 (critic), gamma 0.99, Gaussian
exploration noise of variance 0.6 in the action's units. TD targets over
``n_step`` transitions (:class:`NStepReturns`; 1, the default, is DDPG's own
one-step target; the pendulum trains with 3, see ``policies/zoo/README.md``).

Speed: the cost is the gradient update, not the environment, so ``n_envs``
copies are stepped as one numpy batch and only ``updates_per_env_step`` (< 1)
updates are made per environment step; float32, fused Adam, one torch thread,
and both losses of an update in one pass over a shared critic forward
(:meth:`DDPGAgent.update`: about 10 % less arithmetic than two passes).
The critic sees the full observation (privileged features included), the
actor only its first ``actor_obs_dim`` columns (see :mod:`policies.envs.batch`).
"""

from __future__ import annotations

import copy
import csv
import math
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray
from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

from policies.envs.batch import BatchEnv
from policies.evaluation import EvalResult

ActorFn = Callable[[NDArray[np.float32]], NDArray[np.float64]]


@dataclass
class DDPGConfig:
    """Hyperparameters of :func:`train` (defaults: the paper's where it gives them)."""

    seed: int = 0
    """Seeds torch, the exploration noise, the replay sampling and the environments."""
    total_env_steps: int = 400_000
    """Environment transitions to collect (all copies counted)."""
    buffer_size: int = 1_000_000
    """Replay buffer capacity (transitions)."""
    batch_size: int = 256
    """Minibatch size of a gradient update."""
    gamma: float = 0.99
    """Discount factor (paper)."""
    tau: float = 0.005
    """Soft target-update rate: ``target <- (1 - tau) target + tau online``."""
    actor_lr: float = 1e-4
    """Actor Adam learning rate (paper)."""
    critic_lr: float = 1e-3
    """Critic Adam learning rate (paper)."""
    noise_variance: float = 0.6
    """Variance of the Gaussian exploration noise in the action's units (paper: 0.6)."""
    noise_variance_final: float = 0.6
    """Variance reached by linear decay at the end of training (= noise_variance: no decay)."""
    noise_spread: float = 1.0
    """Copy i of n explores with the standard deviation times ``noise_spread ** (i / (n - 1))``
    (1: the same noise everywhere; > 1 diversifies otherwise near-identical copies)."""
    learning_starts: int = 12_800
    """Transitions of uniform random actions collected before the first update."""
    updates_per_env_step: float = 0.125
    """Gradient updates per environment transition (0.125 = 4 per batch step of 32 copies)."""
    reward_scale: float = 1.0
    """Multiplies rewards before they enter the critic (returns are logged unscaled)."""
    n_step: int = 1
    """TD targets over this many transitions: ``y = sum_i gamma^i r_{t+i} + gamma^n Q'(s_{t+n})``
    (1: DDPG's one-step target; an episode's last transitions bootstrap over fewer)."""
    eval_every_env_steps: int = 25_600
    """Run the success evaluation (and checkpoint) every this many transitions."""
    stop_after_successes: int = 0
    """Stop once this many evaluations have succeeded (0: run all steps)."""
    hidden: tuple[int, int] = (400, 300)
    """Hidden widths of actor and critic (paper: 400, 300)."""
    actor_out_init: float | None = 3e-3
    """Uniform init half-width of the actor's output layer (DDPG paper: 3e-3, an initial
    policy near zero); None keeps PyTorch's default, whose initial policy is an active,
    state-dependent feedback that explores by itself (the swing-up needs that)."""
    torch_threads: int = 1
    """torch intra-op threads (1: reproducible, and fastest when processes share cores)."""
    progress: bool = True
    """Show a rich progress bar."""


EvalFn = Callable[[ActorFn], EvalResult]


class Actor(torch.nn.Module):
    """``obs -> 400 -> ReLU -> 300 -> ReLU -> act -> tanh``, scaled to the action limit."""

    def __init__(self, obs_dim: int, act_dim: int, action_limit: float,
                 hidden: tuple[int, int] = (400, 300), out_init: float | None = 3e-3) -> None:
        super().__init__()
        self.l1 = torch.nn.Linear(obs_dim, hidden[0])
        self.l2 = torch.nn.Linear(hidden[0], hidden[1])
        self.l3 = torch.nn.Linear(hidden[1], act_dim)
        if out_init is not None:
            torch.nn.init.uniform_(self.l3.weight, -out_init, out_init)
            torch.nn.init.uniform_(self.l3.bias, -out_init, out_init)
        self.action_limit = float(action_limit)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        h = torch.relu(self.l2(torch.relu(self.l1(obs))))
        out: torch.Tensor = torch.tanh(self.l3(h)) * self.action_limit
        return out

    def layers_numpy(self) -> dict[str, NDArray[np.float32]]:
        """Weights as float32 arrays ``w0, b0, w1, b1, w2, b2`` (``w`` of shape (in, out))."""
        out: dict[str, NDArray[np.float32]] = {}
        for i, lin in enumerate((self.l1, self.l2, self.l3)):
            out[f"w{i}"] = lin.weight.detach().cpu().numpy().T.astype(np.float32).copy()
            out[f"b{i}"] = lin.bias.detach().cpu().numpy().astype(np.float32).copy()
        return out


class Critic(torch.nn.Module):
    """Two branches (obs: 400-ReLU-300, action: 300), summed, ReLU, linear output."""

    def __init__(self, obs_dim: int, act_dim: int, hidden: tuple[int, int] = (400, 300)) -> None:
        super().__init__()
        self.o1 = torch.nn.Linear(obs_dim, hidden[0])
        self.o2 = torch.nn.Linear(hidden[0], hidden[1])
        self.a1 = torch.nn.Linear(act_dim, hidden[1])
        self.out = torch.nn.Linear(hidden[1], 1)

    def forward(self, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        return self.head(self.features(obs), act)

    def features(self, obs: torch.Tensor) -> torch.Tensor:
        """The observation branch ``obs -> 400 -> ReLU -> 300`` (before the sum)."""
        z: torch.Tensor = self.o2(torch.relu(self.o1(obs)))
        return z

    def head(self, z: torch.Tensor, act: torch.Tensor, frozen: bool = False) -> torch.Tensor:
        """Q from the observation features ``z``: ``out(ReLU(z + a1(act)))``.

        ``frozen`` uses detached weights: gradients reach ``act`` (the actor) but
        never the critic's own parameters.
        """
        params = (self.a1.weight, self.a1.bias, self.out.weight, self.out.bias)
        w_a, b_a, w_o, b_o = (t.detach() for t in params) if frozen else params
        linear = torch.nn.functional.linear
        q: torch.Tensor = linear(torch.relu(z + linear(act, w_a, b_a)), w_o, b_o)
        return q


class ReplayBuffer:
    """Preallocated float32 ring buffer of ``(obs, act, reward, next_obs, discount)``.

    ``discount`` multiplies the target critic's value of ``next_obs`` in the TD
    target: ``gamma ** k`` for a ``k``-step transition (these tasks end by a time limit
    only, so every transition bootstraps).
    """

    def __init__(self, capacity: int, obs_dim: int, act_dim: int) -> None:
        self.capacity = int(capacity)
        self.obs = np.zeros((self.capacity, obs_dim), dtype=np.float32)
        self.act = np.zeros((self.capacity, act_dim), dtype=np.float32)
        self.rew = np.zeros((self.capacity, 1), dtype=np.float32)
        self.next_obs = np.zeros((self.capacity, obs_dim), dtype=np.float32)
        self.discount = np.zeros((self.capacity, 1), dtype=np.float32)
        self.size = 0
        self._pos = 0

    def add_batch(self, obs: NDArray[Any], act: NDArray[Any], rew: NDArray[Any],
                  next_obs: NDArray[Any], discount: NDArray[Any] | float) -> None:
        """Store a batch of transitions (wrapping around when full)."""
        n = obs.shape[0]
        idx = (self._pos + np.arange(n)) % self.capacity
        self.obs[idx], self.act[idx], self.next_obs[idx] = obs, act, next_obs
        self.rew[idx, 0], self.discount[idx, 0] = rew, discount
        self._pos = int((self._pos + n) % self.capacity)
        self.size = min(self.size + n, self.capacity)

    def sample(self, rng: np.random.Generator, batch: int) -> tuple[torch.Tensor, ...]:
        """A uniform minibatch as torch tensors."""
        i = rng.integers(0, self.size, batch)
        return tuple(torch.from_numpy(a[i]) for a in
                     (self.obs, self.act, self.rew, self.next_obs, self.discount))


Transition = tuple[NDArray[Any], NDArray[Any], NDArray[Any], NDArray[Any], float]


class NStepReturns:
    """Turns the batch environment's synchronous steps into ``n``-step transitions.

    Every copy of a :class:`BatchEnv` steps and resets together, so one queue of
    the last ``n`` batch steps serves all of them. A step pushed after ``n - 1``
    others yields the transition from the oldest: its observation and action,
    ``R = sum_{i<n} gamma^i r_i``, the newest next observation, discount
    ``gamma^n``; at an episode's end the ones still queued are flushed with
    ``k < n`` steps (discount ``gamma^k``: a time limit, still bootstrapped). With
    ``n = 1`` every step is its own transition, discount ``gamma`` (DDPG's target).
    """

    def __init__(self, n_step: int, gamma: float) -> None:
        if n_step < 1:
            raise ValueError(f"n_step must be >= 1, got {n_step}")
        self.n_step, self.gamma = int(n_step), float(gamma)
        self._queue: deque[tuple[NDArray[Any], NDArray[Any], NDArray[Any]]] = deque()

    def push(self, obs: NDArray[Any], act: NDArray[Any], rew: NDArray[Any],
             next_obs: NDArray[Any], episode_end: bool) -> list[Transition]:
        """Add one batch step; returns the transitions it completes (oldest first)."""
        self._queue.append((np.array(obs), np.array(act), np.array(rew, dtype=np.float64)))
        out: list[Transition] = []
        if len(self._queue) == self.n_step:
            out.append(self._pop(next_obs))
        while episode_end and self._queue:
            out.append(self._pop(next_obs))
        return out

    def _pop(self, next_obs: NDArray[Any]) -> Transition:
        ret = np.zeros_like(self._queue[0][2])
        for i, (_, _, r) in enumerate(self._queue):
            ret += self.gamma**i * r
        obs, act, _ = self._queue.popleft()
        return obs, act, ret, next_obs, self.gamma ** (len(self._queue) + 1)


@dataclass
class TrainResult:
    """What :func:`train` returns: the chosen actor and how it was found."""

    actor: Actor
    best_eval: EvalResult | None
    best_env_step: int
    env_steps: int
    updates: int
    wall_time_s: float
    first_success_env_step: int | None
    first_success_wall_s: float | None
    critic_losses: list[float]
    log_rows: list[dict[str, float]]


class DDPGAgent:
    """Actor, critic, their targets and optimizers; one :meth:`update` per minibatch."""

    def __init__(self, env: BatchEnv, cfg: DDPGConfig) -> None:
        self.cfg = cfg
        self.k = env.actor_obs_dim
        self.actor = Actor(env.actor_obs_dim, env.act_dim, env.action_limit, cfg.hidden,
                           cfg.actor_out_init)
        self.critic = Critic(env.obs_dim, env.act_dim, cfg.hidden)
        self.actor_t = copy.deepcopy(self.actor)
        self.critic_t = copy.deepcopy(self.critic)
        for p in (*self.actor_t.parameters(), *self.critic_t.parameters()):
            p.requires_grad_(False)
        self.opt_a = torch.optim.Adam(self.actor.parameters(), lr=cfg.actor_lr, fused=True)
        self.opt_c = torch.optim.Adam(self.critic.parameters(), lr=cfg.critic_lr, fused=True)
        self._online: list[torch.Tensor] = [*self.actor.parameters(), *self.critic.parameters()]
        self._target: list[torch.Tensor] = [*self.actor_t.parameters(),
                                            *self.critic_t.parameters()]

    def act(self, obs: NDArray[np.float32]) -> NDArray[np.float64]:
        """Deterministic action for actor observations (n, actor_obs_dim)."""
        with torch.no_grad():
            o = torch.from_numpy(np.ascontiguousarray(obs[:, : self.k], dtype=np.float32))
            a: NDArray[np.float64] = self.actor(o).numpy().astype(np.float64)
            return a

    def update(self, batch: tuple[torch.Tensor, ...]) -> tuple[float, float]:
        """One critic and one actor step from the same critic, then the soft target update.

        Both gradients are taken at the critic before its step (as OpenAI
        Baselines' DDPG computes them, in one pass), so the critic's observation
        branch, the larger part of its forward pass, is computed once for both
        losses: the actor's loss reads it detached and the critic's weights
        frozen, so its gradient reaches the actor alone. One backward pass over
        the two disjoint graphs, then both Adam steps. Returns the losses.
        """
        obs, act, rew, next_obs, discount = batch
        with torch.no_grad():
            q_next = self.critic_t(next_obs, self.actor_t(next_obs[:, : self.k]))
            y = rew * self.cfg.reward_scale + discount * q_next
        z = self.critic.features(obs)
        loss_c = torch.nn.functional.mse_loss(self.critic.head(z, act), y)
        loss_a = -self.critic.head(z.detach(), self.actor(obs[:, : self.k]), frozen=True).mean()
        self.opt_c.zero_grad(set_to_none=True)
        self.opt_a.zero_grad(set_to_none=True)
        (loss_c + loss_a).backward()  # type: ignore[no-untyped-call]
        self.opt_c.step()
        self.opt_a.step()
        with torch.no_grad():
            torch._foreach_lerp_(self._target, self._online, self.cfg.tau)
        return float(loss_c.detach()), float(loss_a.detach())


def train(env: BatchEnv, cfg: DDPGConfig, evaluate: EvalFn | None = None,
          log_csv: Path | None = None, checkpoint_dir: Path | None = None,
          console: Console | None = None) -> TrainResult:
    """Train DDPG on a batch environment; see the module docstring.

    ``evaluate`` is called every ``eval_every_env_steps`` transitions with the
    current deterministic actor; the returned actor is the best successful one
    (by score), else the best by score, else the last.
    """
    torch.set_num_threads(cfg.torch_threads)
    torch.manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    env_rng = np.random.default_rng([cfg.seed, 1])
    agent = DDPGAgent(env, cfg)
    buf = ReplayBuffer(min(cfg.buffer_size, cfg.total_env_steps), env.obs_dim, env.act_dim)
    returns = NStepReturns(cfg.n_step, cfg.gamma)
    con = console or Console(stderr=True)
    n, lim = env.n_envs, env.action_limit
    spread = cfg.noise_spread ** (np.arange(n) / max(n - 1, 1))[:, None]
    batch_steps = math.ceil(cfg.total_env_steps / n)
    t0 = time.perf_counter()
    obs = env.reset(env_rng)
    ep_return = np.zeros(n)
    last_return = float("nan")
    env_steps = updates = 0
    update_credit = 0.0
    best: EvalResult | None = None
    best_state: dict[str, torch.Tensor] | None = None
    best_step = 0
    first_ok_step: int | None = None
    first_ok_wall: float | None = None
    n_ok = 0
    losses_c: list[float] = []
    rows: list[dict[str, float]] = []
    next_eval = cfg.eval_every_env_steps
    loss_c = loss_a = float("nan")
    writer = None
    fh = None
    if log_csv is not None:
        log_csv.parent.mkdir(parents=True, exist_ok=True)
        fh = log_csv.open("w", newline="")
        writer = csv.DictWriter(fh, fieldnames=[
            "env_step", "updates", "wall_s", "episode_return", "critic_loss", "actor_loss",
            "noise_std", "eval_success", "eval_score"])
        writer.writeheader()
    progress = Progress(TextColumn("[bold]DDPG"), BarColumn(), TextColumn("{task.completed:,}/"
                        "{task.total:,} steps"), TextColumn("return {task.fields[ret]:.1f}"),
                        TextColumn("eval {task.fields[ev]}"), TimeElapsedColumn(),
                        console=con, disable=not cfg.progress)
    interrupted = False
    try:
        with progress:
            task = progress.add_task("train", total=batch_steps * n, ret=float("nan"), ev="-")
            for _ in range(batch_steps):
                frac = env_steps / max(cfg.total_env_steps, 1)
                var = cfg.noise_variance + (cfg.noise_variance_final - cfg.noise_variance) * frac
                std = math.sqrt(max(var, 0.0))
                if env_steps < cfg.learning_starts:
                    action = rng.uniform(-lim, lim, (n, env.act_dim))
                else:
                    noise = rng.normal(0.0, 1.0, (n, env.act_dim)) * (std * spread)
                    action = agent.act(obs) + noise
                    action = np.clip(action, -lim, lim)
                next_obs, reward = env.step(action)
                ep_return += reward
                env_steps += n
                truncated = env.t >= env.horizon
                for transition in returns.push(obs, action, reward, next_obs, truncated):
                    buf.add_batch(*transition)
                obs = next_obs
                if env_steps >= cfg.learning_starts and buf.size >= cfg.batch_size:
                    update_credit += n * cfg.updates_per_env_step
                    while update_credit >= 1.0:
                        loss_c, loss_a = agent.update(buf.sample(rng, cfg.batch_size))
                        losses_c.append(loss_c)
                        updates += 1
                        update_credit -= 1.0
                ev: EvalResult | None = None
                if evaluate is not None and env_steps >= next_eval:
                    next_eval += cfg.eval_every_env_steps
                    ev = evaluate(agent.act)
                    better = best is None or (ev.success, ev.score) > (best.success, best.score)
                    if better:
                        best, best_step = ev, env_steps
                        best_state = copy.deepcopy(agent.actor.state_dict())
                    if ev.success:
                        n_ok += 1
                        if first_ok_step is None:
                            first_ok_step, first_ok_wall = env_steps, time.perf_counter() - t0
                    if checkpoint_dir is not None:
                        _save_checkpoint(agent, checkpoint_dir / f"ckpt_{env_steps:08d}.pt")
                    con.log(f"step {env_steps:,} updates {updates:,} return {last_return:.2f} "
                            f"eval ok={ev.success} score={ev.score:.4f} {ev.info} "
                            f"{'*best*' if better else ''}")
                    progress.update(task, ev=f"{'ok' if ev.success else 'no'} {ev.score:.3f}")
                if truncated or ev is not None:
                    row = {"env_step": env_steps, "updates": updates,
                           "wall_s": round(time.perf_counter() - t0, 3),
                           "episode_return": float("nan"), "critic_loss": loss_c,
                           "actor_loss": loss_a, "noise_std": std,
                           "eval_success": float("nan") if ev is None else float(ev.success),
                           "eval_score": float("nan") if ev is None else ev.score}
                    if truncated:
                        last_return = float(ep_return.mean())
                        row["episode_return"] = last_return
                        ep_return[:] = 0.0
                        obs = env.reset(env_rng)
                    rows.append(row)
                    if writer is not None and fh is not None:
                        writer.writerow(row)
                        fh.flush()
                progress.update(task, advance=n, ret=last_return)
                if cfg.stop_after_successes and n_ok >= cfg.stop_after_successes:
                    break
    except KeyboardInterrupt:  # Ctrl-C / SIGINT: stop and return the best checkpoint so far
        interrupted = True
    finally:
        if fh is not None:
            fh.close()
    if interrupted:
        con.log(f"interrupted at {env_steps:,} steps: returning the best checkpoint")
    if best_state is not None:
        agent.actor.load_state_dict(best_state)
    return TrainResult(actor=agent.actor, best_eval=best, best_env_step=best_step,
                       env_steps=env_steps, updates=updates,
                       wall_time_s=time.perf_counter() - t0, first_success_env_step=first_ok_step,
                       first_success_wall_s=first_ok_wall, critic_losses=losses_c, log_rows=rows)


def _save_checkpoint(agent: DDPGAgent, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    torch.save({"actor": agent.actor.state_dict(), "critic": agent.critic.state_dict()}, path)

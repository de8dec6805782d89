"""``policies train pendulum|slung-load``: train a nominal policy (or a baseline) and write its artifact.

Artifacts: ``--out DIR`` receives ``actor.npz`` (float32 actor only), ``manifest.yaml``
and ``train_log.csv``; torch checkpoints (actor and critic) go to
``--checkpoint-dir`` (default ``runs/<name>/``, outside the repository). Names:
``pendulum``, ``pendulum_dr``, ``slung_load_force``, ``slung_load_accel``,
``slung_load_plain``, ``slung_load_dr``. The manifest's final evaluation is
computed with the numpy runtime on the written artifact.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import shlex
import signal
import subprocess
import sys
from pathlib import Path
from typing import Any

from policies.artifacts import SCHEMA_VERSION, PolicyManifest, save_artifact

NAME = "train"
HELP = "train a nominal DDPG policy (pendulum swing-up or slung-load first swing) or a baseline"


def _positive_int(text: str) -> int:
    """argparse type: an integer >= 1 (a clear usage error otherwise)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def _angle_spread(text: str) -> float:
    """argparse type: a half-width in radians, in [0, pi]."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not (math.isfinite(value) and 0.0 <= value <= math.pi + 1e-9):
        raise argparse.ArgumentTypeError(f"must be in [0, pi], got {value}")
    return min(value, math.pi)


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of ``policies train``."""
    p.add_argument("system", choices=("pendulum", "slung-load"))
    p.add_argument("--dr", action="store_true", help="domain-randomisation baseline")
    p.add_argument("--plain", action="store_true", help="slung load: physical coords at l = 0.5 m")
    p.add_argument("--action", choices=("force", "acceleration"), default="acceleration",
                   help="slung load, homogeneous: normalized force F/(m g) or acceleration x''/g")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--steps", type=_positive_int, default=None, help="environment transitions")
    p.add_argument("--n-envs", type=_positive_int, default=None,
                   help="copies stepped together (default 16 pendulum, 32 slung load)")
    p.add_argument("--updates-per-step", type=float, default=None,
                   help="gradient updates per environment transition")
    p.add_argument("--batch-size", type=_positive_int, default=256)
    p.add_argument("--reward-scale", type=float, default=None,
                   help="multiplies rewards inside the critic (default 1)")
    p.add_argument("--eval-every", type=_positive_int, default=None,
                   help="transitions between evaluations")
    p.add_argument("--n-step", type=_positive_int, default=None,
                   help="transitions per TD target (default: the system's, see README)")
    p.add_argument("--stop-after-successes", type=int, default=0)
    p.add_argument("--lag-tau-max", type=float, default=None,
                   help="accel form: max normalized action-lag time constant (default 0.3)")
    p.add_argument("--init-angle-noise", type=_angle_spread, nargs="+", default=None,
                   metavar="RAD", help="pendulum: half-width of the uniform start-angle spread "
                   "about hanging; several values are dealt to the copies in turn (default 0.2 "
                   "and pi: half near hanging, half anywhere; the evaluation starts hanging)")
    p.add_argument("--angle-obs", action="store_true",
                   help="pendulum: observe the wrapped angle instead of its cos and sin")
    p.add_argument("--out", type=Path, required=True, help="artifact directory")
    p.add_argument("--checkpoint-dir", type=Path, default=None)
    p.add_argument("--no-progress", action="store_true")


def artifact_name(args: argparse.Namespace) -> str:
    """The zoo name of what these arguments train."""
    if args.system == "pendulum":
        return "pendulum_dr" if args.dr else "pendulum"
    if args.dr:
        return "slung_load_dr"
    if args.plain:
        return "slung_load_plain"
    return "slung_load_force" if args.action == "force" else "slung_load_accel"


def _git_commit() -> str:
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True,
                             timeout=10, check=True, cwd=Path(__file__).resolve().parent)
        return out.stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def _interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def run(args: argparse.Namespace) -> int:
    """Train, save the artifact, evaluate it with the numpy runtime."""
    import torch

    from policies import ddpg
    from policies.commands import _train_setups as _setups
    from policies.runtime import load_policy

    if args.dr and args.plain:
        print("error: --dr and --plain exclude each other", file=sys.stderr)
        return 2
    if args.system == "pendulum" and args.plain:
        print("error: --plain is a slung-load baseline", file=sys.stderr)
        return 2
    commit = _git_commit()  # the code this run imports (recorded now, not after training)
    name = artifact_name(args)
    setup = _setups.make_setup(name, args)
    # SIGTERM or SIGINT (even for a background job, which ignores SIGINT by default) stops
    # the training early; the best checkpoint so far is then saved as usual
    signal.signal(signal.SIGTERM, _interrupt)
    signal.signal(signal.SIGINT, _interrupt)
    cfg = setup.ddpg
    ckpt = args.checkpoint_dir or Path("runs") / name
    args.out.mkdir(parents=True, exist_ok=True)
    result = ddpg.train(setup.env, cfg, evaluate=setup.evaluate,
                        log_csv=args.out / "train_log.csv", checkpoint_dir=ckpt)
    training: dict[str, Any] = {
        "command": "policies train " + shlex.join(sys.argv[2:] if len(sys.argv) > 2 else []),
        "seed": args.seed, "git_commit": commit,
        "wall_time_s": round(result.wall_time_s, 1), "env_steps": result.env_steps,
        "updates": result.updates, "checkpoint_env_step": result.best_env_step,
        "first_success_env_step": result.first_success_env_step,
        "first_success_wall_s": (None if result.first_success_wall_s is None
                                 else round(result.first_success_wall_s, 1)),
        "torch_version": str(torch.__version__),
        "hyperparameters": {k: (list(v) if isinstance(v, tuple) else v)
                            for k, v in dataclasses.asdict(cfg).items()},
    }
    manifest = PolicyManifest(
        schema_version=SCHEMA_VERSION, name=name, system=setup.system,
        action_form=setup.action_form, homogeneous=setup.homogeneous,
        observation=tuple(setup.env.observation_names),
        action_limit_nd=float(setup.env.action_limit), dt_tau=setup.dt_tau,
        sample_period_s=setup.sample_period_s, nominal=setup.nominal, validity=setup.validity,
        task=setup.task,
        network={"hidden": list(cfg.hidden), "activation": "relu", "output": "tanh",
                 "weights": "actor.npz"},
        training=training, final_evaluation={},
    )
    save_artifact(args.out, manifest, result.actor.layers_numpy())
    final = setup.final_evaluation(load_policy(args.out))
    manifest = dataclasses.replace(manifest, final_evaluation=final)
    save_artifact(args.out, manifest, result.actor.layers_numpy())
    best = result.best_eval
    print(f"{name}: {result.env_steps:,} steps, {result.updates:,} updates, "
          f"{result.wall_time_s:.0f} s; checkpoint at {result.best_env_step:,} "
          f"(success={best.success if best else None}); first success at "
          f"{result.first_success_env_step} steps / {result.first_success_wall_s} s")
    print(f"final evaluation: {final}")
    return 0 if best is not None and best.success and math.isfinite(best.score) else 1

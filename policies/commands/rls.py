"""``policies rls pendulum|cable``: the online estimation experiments (issue 4).

* ``pendulum``: the adaptive homogeneous pendulum of Figures ``parameters`` and
  ``resp_var`` (:mod:`policies.adaptive`) flown by the shipped nominal policy
  ``policies/zoo/pendulum``; prints the estimation errors at t = 2, 4, 6, 10 s,
  the time to come within 2 % after each step and the swing-up verdict.
* ``cable``: the geometric and the dynamic cable-length estimators
  (:mod:`policies.cable`) on a simulated swing of the 3-D slung load, mocap at
  250 Hz with Gaussian noise.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np
from rich.console import Console
from rich.table import Table

NAME = "rls"
HELP = "online parameter estimation: the adaptive pendulum (RLS) or the cable length"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``policies rls``."""
    parser.add_argument("system", choices=["pendulum", "cable"], help="which experiment")
    parser.add_argument("--json", type=Path, default=None, metavar="OUT", help="write results")
    parser.add_argument("--plot", type=Path, default=None, metavar="OUT.png", help="figure")
    parser.add_argument("--seed", type=int, default=0, help="seed of the noise generator")
    pend = parser.add_argument_group("pendulum")
    pend.add_argument("--policy", default="pendulum",
                      help="artifact name under policies/zoo or a directory (homogeneous)")
    pend.add_argument("--duration", type=float, default=None,
                      help="simulated seconds (default: the experiment's 25)")
    pend.add_argument("--sensor-rate", type=float, default=None,
                      help="encoder and RLS rate, Hz (default 5000)")
    pend.add_argument("--rate-noise", type=float, default=None,
                      help="encoder rate noise std, rad/s (default 1e-4)")
    pend.add_argument("--probe", type=float, default=None,
                      help="probe amplitude, normalized torque (default 0: off)")
    cab = parser.add_argument_group("cable")
    cab.add_argument("--length", type=float, default=0.5, help="true cable length, m")
    cab.add_argument("--noise", type=float, default=0.5e-3, help="mocap noise std, m")
    cab.add_argument("--marker-offset", type=float, default=0.03,
                     help="tracked point this far above the load's centre along the cable, m")


def run(args: argparse.Namespace) -> int:
    """Run the chosen experiment; 0 when its targets are met, 1 when not, 2 on bad input."""
    console = Console()
    if args.system == "pendulum":
        return _run_pendulum(args, console)
    return _run_cable(args, console)


# --------------------------------------------------------------------------- pendulum


def _load_nominal_policy(name: str) -> tuple[Any, float, float]:
    """``(pi_n, dt_tau, action_limit_nd)`` of a homogeneous pendulum artifact, or raise."""
    from policies.runtime import load_policy

    pol = load_policy(name)
    man = pol.manifest
    if man.system != "pendulum" or not man.homogeneous:
        raise ValueError(
            f"policy {name!r} is a {man.system} policy with homogeneous={man.homogeneous}; "
            "the adaptive experiment needs the homogeneous pendulum policy"
        )

    from policies.envs.pendulum import pendulum_observation

    names = tuple(man.observation)
    pendulum_observation(np.zeros((1, 2)), names)  # unknown names fail here, with their name

    def pi_n(z: np.ndarray) -> float:
        # z = [theta, sqrt(l/g) theta'] is already normalized: zeta = 1 maps it to itself
        return float(pol.act(pendulum_observation(z[None, :], names)[0])[0])

    return pi_n, float(man.dt_tau), float(man.action_limit_nd)


def _run_pendulum(args: argparse.Namespace, console: Console) -> int:
    from policies.adaptive import (
        AdaptivePendulumConfig,
        EncoderModel,
        run_adaptive_pendulum,
        summarize,
    )

    try:
        pi_n, dt_tau, limit_nd = _load_nominal_policy(args.policy)
    except (FileNotFoundError, ImportError, ValueError) as exc:
        console.print(
            f"[red]cannot load the nominal pendulum policy {args.policy!r}:[/red] {exc}\n"
            "Train it first (policies train pendulum --out policies/zoo/pendulum) or pass "
            "--policy DIR."
        )
        return 2
    try:
        options: dict[str, Any] = {"dt_tau": dt_tau, "action_limit_nd": limit_nd}
        for key, value in (("duration_s", args.duration), ("sensor_rate_hz", args.sensor_rate),
                           ("probe_nd", args.probe)):
            if value is not None:
                options[key] = value
        if args.rate_noise is not None:
            options["encoder"] = EncoderModel(rate_noise_std_rad_s=args.rate_noise)
        cfg = AdaptivePendulumConfig(**options)
    except ValueError as exc:
        console.print(f"[red]bad option:[/red] {exc}")
        return 2
    rng = np.random.default_rng(args.seed)
    result = run_adaptive_pendulum(pi_n, cfg, rng)
    summary = summarize(result, cfg)

    table = Table(title=f"adaptive homogeneous pendulum, policy {args.policy!r}")
    table.add_column("t (s)", justify="right")
    table.add_column("l error (%)", justify="right")
    table.add_column("m error (%)", justify="right")
    for tc, (el, em) in summary.errors_pct.items():
        table.add_row(f"{tc:g}", f"{el:+.2f}", f"{em:+.2f}")
    console.print(table)
    steps = Table(title=f"time to within {summary.band_pct:g} % after each step")
    for col in ("step", "at (s)", "stepped estimate (s)", "both estimates (s)"):
        steps.add_column(col, justify="right")
    for st in summary.steps:
        steps.add_row(st.parameter, f"{st.t_step_s:g}", _fmt_s(st.settle_s), _fmt_s(st.settle_both_s))
    console.print(steps)
    verdict = "[green]succeeded[/green]" if summary.is_swing_up_success else "[red]failed[/red]"
    console.print(
        f"swing-up {verdict}: upright from t = {_fmt_s(summary.upright_time_s)} s, "
        f"max |theta| over the last quarter {summary.final_theta_abs_max_rad:.3f} rad, "
        f"peak torque {summary.peak_torque_nm:.1f} N m"
    )
    meets = summary.is_swing_up_success and all(
        st.settle_both_s is not None and st.settle_both_s <= 1.0 for st in summary.steps
    )
    doc = {
        "command": "policies " + " ".join(sys.argv[1:]) if sys.argv else "policies rls pendulum",
        "system": "pendulum",
        "policy": args.policy,
        "seed": args.seed,
        "config": _config_dict(cfg),
        "errors_pct": {f"{tc:g}": {"length": el, "mass": em}
                       for tc, (el, em) in summary.errors_pct.items()},
        "steps": [
            {"parameter": st.parameter, "t_step_s": st.t_step_s, "settle_s": st.settle_s,
             "settle_both_s": st.settle_both_s}
            for st in summary.steps
        ],
        "band_pct": summary.band_pct,
        "swing_up_success": summary.is_swing_up_success,
        "upright_time_s": summary.upright_time_s,
        "final_theta_abs_max_rad": summary.final_theta_abs_max_rad,
        "peak_torque_nm": summary.peak_torque_nm,
        "n_control_updates": result.n_control_updates,
        "n_invalid_estimates": result.n_invalid_estimates,
        "n_invalid_actions": result.n_invalid_actions,
        "targets_met": meets,
    }
    _write_json(args.json, doc, console)
    if args.plot is not None:
        _plot_pendulum(result, args.plot)
        console.print(f"figure written to {args.plot}")
    return 0 if meets else 1


def _fmt_s(v: float | None) -> str:
    return "never" if v is None else f"{v:.3f}"


def _config_dict(cfg: Any) -> dict[str, Any]:
    from dataclasses import asdict

    out: dict[str, Any] = json.loads(json.dumps(asdict(cfg), default=str))
    return out


def _plot_pendulum(result: Any, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from policies.homogeneity import wrap_angle

    t = result.t_s
    fig, ax = plt.subplots(2, 2, figsize=(11, 7), sharex=True)
    ax[0, 0].plot(t, result.l_true_m, "k--", label="true")
    ax[0, 0].plot(t, result.l_hat_m, label="RLS estimate")
    ax[0, 0].set_ylabel("length l (m)")
    ax[0, 1].plot(t, result.m_true_kg, "k--", label="true")
    ax[0, 1].plot(t, result.m_hat_kg, label="RLS estimate")
    ax[0, 1].set_ylabel("mass m (kg)")
    theta = np.asarray(wrap_angle(result.theta_rad))
    theta[1:][np.abs(np.diff(theta)) > np.pi] = np.nan  # no vertical line at the +-pi wrap
    ax[1, 0].plot(t, theta)
    ax[1, 0].axhline(0.0, color="k", lw=0.5)
    ax[1, 0].set_ylabel("theta (rad, 0 upright)")
    ax[1, 1].plot(t, result.torque_nm, lw=0.8)
    ax[1, 1].set_ylabel("torque u (N m)")
    for a in ax.ravel():
        a.grid(alpha=0.3)
    for a in ax[1]:
        a.set_xlabel("t (s)")
    ax[0, 0].legend()
    ax[0, 1].legend()
    fig.suptitle("Adaptive homogeneous pendulum: estimates (Fig. parameters), response (Fig. resp_var)")
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    plt.close(fig)


def _write_json(path: Path | None, doc: dict[str, Any], console: Console) -> None:
    if path is None:
        return
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(doc, indent=2, default=_json_default) + "\n")
    console.print(f"results written to {path}")


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    raise TypeError(f"not JSON serializable: {type(obj).__name__}")


# --------------------------------------------------------------------------- cable


def _run_cable(args: argparse.Namespace, console: Console) -> int:
    from policies.cable_sim import CableSwingConfig, run_cable_experiment

    try:
        period_s = 2.0 * math.pi * math.sqrt(args.length / 9.81) if args.length > 0 else 0.0
        cfg = CableSwingConfig(
            length_m=args.length, mocap_noise_m=args.noise, marker_offset_m=args.marker_offset,
            duration_s=max(6.0, 2.5 * period_s),
        )
    except ValueError as exc:
        console.print(f"[red]bad option:[/red] {exc}")
        return 2
    res = run_cable_experiment(cfg, np.random.default_rng(args.seed))
    table = Table(
        title=(f"cable length, true {cfg.length_m:g} m, mocap noise {cfg.mocap_noise_m * 1e3:g} mm, "
               f"swing period {res.swing_period_s:.2f} s")
    )
    for col in ("estimator", "measures", "at (s)", "estimate (m)", "error", "sigma (mm)",
                "confidence", "valid", "target", "met"):
        table.add_column(col, justify="right")
    for row in res.rows:
        table.add_row(
            row.estimator, row.reference, f"{row.t_s:.2f}", f"{row.length_m:.4f}",
            row.error_text, f"{row.sigma_m * 1e3:.2f}", f"{row.confidence:.2f}",
            "yes" if row.is_valid else "no", row.target_text, "yes" if row.is_met else "no",
        )
    console.print(table)
    console.print(
        f"mocap frames {res.n_frames}, load dropouts {res.n_dropouts}, outliers injected "
        f"{res.n_outliers_injected}, rejected by the geometric estimator {res.n_rejected_geometric}"
    )
    doc = {
        "command": "policies " + " ".join(sys.argv[1:]) if sys.argv else "policies rls cable",
        "system": "cable",
        "seed": args.seed,
        "config": _config_dict(cfg),
        "swing_period_s": res.swing_period_s,
        "rows": [_config_dict(r) for r in res.rows],
        "n_frames": res.n_frames,
        "n_dropouts": res.n_dropouts,
        "n_outliers_injected": res.n_outliers_injected,
        "n_rejected_geometric": res.n_rejected_geometric,
        "targets_met": all(r.is_met for r in res.rows),
    }
    _write_json(args.json, doc, console)
    if args.plot is not None:
        _plot_cable(res, cfg, args.plot)
        console.print(f"figure written to {args.plot}")
    return 0 if doc["targets_met"] else 1


def _plot_cable(res: Any, cfg: Any, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    for name, tr in (("geometric", res.geometric), ("dynamic", res.dynamic)):
        ok = tr.is_valid
        ax[0].plot(tr.t_s[ok], tr.length_m[ok], label=f"{name}")
        ax[0].fill_between(tr.t_s[ok], tr.length_m[ok] - 2 * tr.sigma_m[ok],
                           tr.length_m[ok] + 2 * tr.sigma_m[ok], alpha=0.2)
        ax[1].plot(tr.t_s, tr.confidence, label=name)
    ax[0].axhline(cfg.length_m, color="k", ls="--", label="cable (to the load's centre)")
    ax[0].axhline(cfg.length_m - cfg.marker_offset_m, color="grey", ls=":",
                  label="to the tracked point")
    ax[0].set_ylim(cfg.length_m * 0.9, cfg.length_m * 1.1)
    ax[0].set_ylabel("length (m), band 2 sigma")
    ax[1].set_ylabel("confidence")
    ax[1].set_xlabel("t (s)")
    for a in ax:
        a.grid(alpha=0.3)
        a.legend()
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    plt.close(fig)

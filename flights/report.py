"""The report folder of ``companion fly --report DIR``: Markdown plus figures in the paper's style.

Per campaign, two figures (matplotlib, Agg):

* ``<name>_scaled.png`` — drone position along the swing axis (in units of
  l), load angle and normalized control over scaled time ``tau = sqrt(g/l) t``,
  one line per cable length, overlaid (the paper's Figs. ``exp1`` and
  ``sim_ang``): homogeneous flights fall on one curve.
* ``<name>_path.png`` — the load's path in the vertical plane of the swing,
  in metres from the start point, with each cable length's target and its
  tolerance circle (the paper's Figs. ``spatial1`` / ``spatial2``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from flights.results import CampaignResult, TrialResult, markdown_table

G = 9.81


def _representatives(c: CampaignResult) -> list[TrialResult]:
    """The first trial with a recorded series for each cable length."""
    seen: dict[float, TrialResult] = {}
    for t in c.trials:
        if t.series is not None and t.cable_m not in seen:
            seen[t.cable_m] = t
    return [seen[k] for k in sorted(seen)]


def plot_campaign(c: CampaignResult, out_dir: Path, step_nd: float, angle_deg: float) -> list[Path]:
    """Write the two figures of one campaign; returns their paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle

    reps = _representatives(c)
    if not reps:
        return []
    paths = []
    fig, axes = plt.subplots(3, 1, figsize=(8, 8), sharex=True, constrained_layout=True)
    for t in reps:
        s = t.series
        assert s is not None
        tau = (s.t_s - s.t_s[0]) * math.sqrt(G / t.cable_m)
        lab = f"l = {t.cable_m:g} m"
        axes[0].plot(tau, s.drone_along_m / t.cable_m, label=lab)
        axes[1].plot(tau, np.degrees(s.phi_rad), label=lab)
        axes[2].plot(tau, s.u_nd, label=lab)
    axes[0].set_ylabel("drone x / l")
    axes[1].set_ylabel("load angle ahead [deg]")
    axes[1].axhline(angle_deg, color="k", lw=0.8, ls="--")
    axes[2].set_ylabel("u_n")
    axes[2].set_xlabel("scaled time tau = sqrt(g/l) t")
    axes[0].set_title(f"{c.name} ({c.policy}): swing phase in scaled time")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    p = out_dir / f"{c.name}_scaled.png"
    fig.savefig(p, dpi=110)
    plt.close(fig)
    paths.append(p)

    fig, ax = plt.subplots(figsize=(8, 5), constrained_layout=True)
    a = math.radians(angle_deg)
    tol = c.tolerance_m
    for t in reps:
        s = t.series
        assert s is not None
        (line,) = ax.plot(s.load_along_m, -s.load_down_m, label=f"load, l = {t.cable_m:g} m")
        if math.isfinite(s.target_along_m):
            tx, tz = s.target_along_m, -s.target_down_m
        else:
            tx, tz = t.cable_m * (step_nd + math.sin(a)), -t.cable_m * math.cos(a)
        ax.plot([tx], [tz], "x", color=line.get_color(), ms=10)
        ax.add_patch(Circle((tx, tz), tol, fill=False, ls="--", color=line.get_color()))
    ax.set_xlabel("along the swing axis from the start [m]")
    ax.set_ylabel("height relative to the drone's start [m]")
    ax.set_title(f"{c.name}: load path and targets (x), tolerance {100 * tol:.0f} cm")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    p = out_dir / f"{c.name}_path.png"
    fig.savefig(p, dpi=110)
    plt.close(fig)
    paths.append(p)
    return paths


def write_report(
    results: Sequence[CampaignResult],
    out_dir: Path,
    command: str,
    step_nd: float = 1.5,
    angle_deg: float = 45.0,
) -> Path:
    """Write ``report.md`` and the figures into ``out_dir``; returns the Markdown's path."""
    out_dir.mkdir(parents=True, exist_ok=True)
    lines = ["# homolift flight report", "", f"Command: `{command}`", "", markdown_table(results), ""]
    for c in results:
        lines += [f"## {c.name}", "", f"Policy `{c.policy}`, {len(c.trials)} trials, {c.wall_s:.1f} s wall.", ""]
        lines += ["| trial | cable [m] | load [g] | error [cm] | success | peak angle [deg] | outcome |"]
        lines += ["| --- | --- | --- | --- | --- | --- | --- |"]
        for t in c.trials:
            err = "nan" if not math.isfinite(t.error_m) else f"{100 * t.error_m:.2f}"
            lines.append(
                f"| {t.index} | {t.cable_m:g} | {1000 * t.load_kg:.0f} | {err} | "
                f"{'yes' if t.success else 'no'} | {t.peak_angle_deg:.1f} | {t.outcome} |"
            )
        lines.append("")
        for p in plot_campaign(c, out_dir, step_nd, angle_deg):
            lines += [f"![{p.stem}]({p.name})", ""]
    md = out_dir / "report.md"
    md.write_text("\n".join(lines))
    return md

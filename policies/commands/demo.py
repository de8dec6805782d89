"""``policies demo``: the homogeneity demonstration (residuals table and figure).

Flies arbitrary nonlinear static policies (:mod:`policies.proofs`) on the
nominal systems and on systems with other parameters, with and without the
transformations of Theorems 1 and 2 (and the 3-D extension), prints the
residuals in normalized coordinates at common scaled times as a rich table,
and plots nominal and homogenized trajectories over physical and scaled time.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from dataclasses import dataclass
from pathlib import Path

from rich.console import Console
from rich.table import Table

from policies import proofs as P
from policies.homogeneity import ActionForm

NAME = "demo"
HELP = "Homogeneity demonstration: residuals of Theorems 1/2 by simulation, and a figure."


@dataclass(frozen=True, slots=True)
class Row:
    """One line of the residuals table."""

    system: str
    case: str
    parameters: str
    residual: float
    expected: str


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``policies demo``."""
    parser.add_argument("--plot", type=Path, help="write the figure (PNG) here")
    parser.add_argument("--json", type=Path, help="write the residuals (JSON) here")


def residual_rows() -> list[Row]:
    """Compute every residual of the demonstration (a few seconds of simulation)."""
    rows: list[Row] = []
    for m, l in [(2.0, 3.0), (0.5, 20.0), (3.0, 1.0)]:
        pars = f"m={m} kg, l={l} m"
        rows.append(Row("pendulum", "Theorem 1", pars, P.pendulum_loop(m, l).residual, "exact"))
        rows.append(
            Row("pendulum", "no transformation", pars, P.pendulum_loop(m, l, transform=False).residual, "breaks")
        )
    for l in (1.0, 4.0):
        scaled = P.DT_TAU * math.sqrt(l / 9.81)
        rows.append(
            Row("pendulum", f"ZOH, period {scaled:.4f} s (scaled)", f"m=0.7 kg, l={l} m",
                P.pendulum_loop(0.7, l, zoh_period_s=scaled).residual, "exact")
        )
        rows.append(
            Row("pendulum", "ZOH, period 0.05 s (fixed)", f"m=0.7 kg, l={l} m",
                P.pendulum_loop(0.7, l, zoh_period_s=0.05).residual, "breaks")
        )
    for l in (0.3, 1.0, 2.5):
        rows.append(
            Row("driver-load", "Theorem 2 (force)", f"l={l} m, mu nominal",
                P.driver_load_loop(l).residual, "exact")
        )
    rows.append(
        Row("driver-load", "plain (no transformation)", "l=1.0 m",
            P.driver_load_loop(1.0, transform=False).residual, "breaks")
    )
    for m in (0.15, 0.3):
        rows.append(
            Row("driver-load", "Theorem 2, mu changed", f"l=1.0 m, m={m} kg",
                P.driver_load_loop(1.0, m_kg=m).residual, "breaks")
        )
        rows.append(
            Row("driver-load", "acceleration action", f"l=1.0 m, m={m} kg",
                P.driver_load_loop(1.0, m_kg=m, action=ActionForm.ACCELERATION).residual, "exact")
        )
    rows.append(Row("3-D slung load", "force, mu nominal", "l=1.5 m", P.slung_load_loop(1.5).residual, "exact"))
    rows.append(
        Row("3-D slung load", "acceleration, m=0.3 kg", "l=1.5 m",
            P.slung_load_loop(1.5, m_kg=0.3, action=ActionForm.ACCELERATION).residual, "exact")
    )
    rows.append(
        Row("3-D slung load", "attitude lag 0.07 s (unscaled)", "l=1.5 m",
            P.slung_load_loop(1.5, lag_fixed_s=0.07).residual, "breaks")
    )
    return rows


def render_table(rows: list[Row], seconds: float) -> Table:
    """The residuals as a rich table."""
    table = Table(title=f"Homogeneity by simulation (max |z - z_nominal| over 20 tau; {seconds:.1f} s)")
    for col in ("system", "case", "parameters", "residual", "expected"):
        table.add_column(col, justify="right" if col == "residual" else "left")
    for r in rows:
        ok = (r.residual < 1e-6) == (r.expected == "exact")
        style = "green" if ok else "bold red"
        table.add_row(r.system, r.case, r.parameters, f"{r.residual:.2e}", f"[{style}]{r.expected}[/]")
    return table


def plot(path: Path) -> None:
    """Nominal and homogenized trajectories over physical and scaled time (paper's Figs. resp2, sim_ang)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(11, 7), constrained_layout=True)
    for m, l in [(1.0, 9.81), (2.0, 3.0), (0.5, 20.0)]:
        c = P.pendulum_loop(m, l)
        lab = f"m={m} kg, l={l} m"
        axes[0, 0].plot(c.t_other_s, c.z_other[:, 0], label=lab)
        axes[0, 1].plot(c.tau, c.z_other[:, 0], label=lab, lw=4 - 1.2 * (l != 9.81))
    c = P.pendulum_loop(2.0, 3.0, transform=False)
    axes[0, 1].plot(c.tau, c.z_other[:, 0], "k:", label="m=2 kg, l=3 m, no transformation")
    for l in (0.5, 1.0, 2.5):
        c = P.driver_load_loop(l)
        axes[1, 0].plot(c.t_other_s, c.z_other[:, 0], label=f"l={l} m")
        axes[1, 1].plot(c.tau, c.z_other[:, 0], label=f"l={l} m", lw=4 - 1.2 * (l != 0.5))
    c = P.driver_load_loop(2.5, transform=False)
    axes[1, 1].plot(c.tau, c.z_other[:, 0], "k:", label="l=2.5 m, no transformation")
    titles = [
        ("Pendulum (Theorem 1): angle over physical time", "t [s]"),
        ("Pendulum: angle over scaled time tau = sqrt(g/l) t", "tau"),
        ("Driver-load (Theorem 2): load angle over physical time", "t [s]"),
        ("Driver-load: load angle over scaled time", "tau"),
    ]
    for ax, (title, xlabel) in zip(axes.flat, titles, strict=True):
        ax.set_title(title, fontsize=10)
        ax.set_xlabel(xlabel)
        ax.set_ylabel("theta [rad]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def run(args: argparse.Namespace) -> int:
    """Compute, print, and optionally write the figure and JSON. Exit 1 if a residual surprises."""
    console = Console()
    t0 = time.perf_counter()
    rows = residual_rows()
    seconds = time.perf_counter() - t0
    console.print(render_table(rows, seconds))
    surprises = [r for r in rows if (r.residual < 1e-6) != (r.expected == "exact")]
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(
            json.dumps(
                {
                    "schema_version": 1,
                    "command": "policies demo",
                    "rows": [
                        {"system": r.system, "case": r.case, "parameters": r.parameters,
                         "residual": r.residual, "expected": r.expected}
                        for r in rows
                    ],
                    "surprises": len(surprises),
                },
                indent=2,
            )
        )
        console.print(f"residuals written to {args.json}")
    if args.plot is not None:
        plot(args.plot)
        console.print(f"figure written to {args.plot}")
    return 1 if surprises else 0

"""``policies eval pendulum|slung-load``: evaluate zoo policies on the physical models.

    policies eval pendulum --policy pendulum pendulum_dr [--masses ...] [--lengths ...]
                           [--torque-limit scaled|N] --json OUT
    policies eval slung-load --policy slung_load_accel slung_load_plain slung_load_dr
                             [--lengths ...] [--lag-s S] --json OUT

Pendulum: success (|theta| < 0.1 rad over the last 25 % of 20 normalized
seconds), TS-ITAE and peak torque per grid point, and the TS-ITAE spread.
Slung load: the load's closest approach to the target during its first swing
per cable length, every policy in one table. Logic in :mod:`policies.evaluation`.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.table import Table

NAME = "eval"
HELP = "evaluate policies: pendulum grid (success, TS-ITAE) or slung-load first swing"


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of ``policies eval``."""
    from policies.evaluation import PENDULUM_LENGTHS_M, PENDULUM_MASSES_KG, SLUNG_LENGTHS_M

    sub = p.add_subparsers(dest="system", required=True, metavar="SYSTEM")
    pe = sub.add_parser("pendulum", help="swing-up over an m x l grid")
    pe.add_argument("--policy", nargs="+", default=["pendulum", "pendulum_dr"])
    pe.add_argument("--masses", type=float, nargs="+", default=list(PENDULUM_MASSES_KG))
    pe.add_argument("--lengths", type=float, nargs="+", default=list(PENDULUM_LENGTHS_M))
    pe.add_argument("--torque-limit", default="scaled",
                    help="'scaled' (30 m l / g N m) or a fixed limit in N m")
    pe.add_argument("--json", type=Path, default=None)
    sl = sub.add_parser("slung-load", help="first-swing closest approach per cable length")
    sl.add_argument("--policy", nargs="+",
                    default=["slung_load_accel", "slung_load_force", "slung_load_plain",
                             "slung_load_dr"])
    sl.add_argument("--lengths", type=float, nargs="+", default=list(SLUNG_LENGTHS_M))
    sl.add_argument("--lag-s", type=float, default=0.0,
                    help="first-order lag (s) of the vehicle on the commanded action")
    sl.add_argument("--json", type=Path, default=None)


def _limit(text: str) -> str | float:
    if text == "scaled":
        return "scaled"
    value = float(text)
    if not value > 0.0:
        raise ValueError(f"--torque-limit must be 'scaled' or a positive number, got {text!r}")
    return value


def _load(name: str, system: str) -> Any:
    from policies.runtime import load_policy

    pol = load_policy(name)
    if pol.manifest.system != system:
        raise ValueError(f"policy {name!r} is a {pol.manifest.system} policy, not {system}")
    return pol


def _run_pendulum(args: argparse.Namespace, con: Console) -> dict[str, Any]:
    from policies.evaluation import as_dicts, pendulum_grid, pendulum_summary, spec_from_policy
    limit = _limit(args.torque_limit)
    out: dict[str, Any] = {"system": "pendulum", "torque_limit": limit, "policies": {}}
    for name in args.policy:
        pol = _load(name, "pendulum")
        pts = pendulum_grid(spec_from_policy(pol), args.masses, args.lengths, limit)
        summ = pendulum_summary(pts)
        out["policies"][name] = {"summary": summ, "points": as_dicts(pts)}
        t = Table(title=f"{name}: torque limit {limit}  ({summ['successes']:.0f}/"
                  f"{summ['points']:.0f} swing-ups, TS-ITAE spread {summ['ts_itae_spread']:.2e})")
        for col in ("m kg", "l m", "limit N m", "ok", "TS-ITAE", "peak N m", "|theta| end"):
            t.add_column(col, justify="right")
        for q in pts:
            t.add_row(f"{q.mass_kg:g}", f"{q.length_m:g}", f"{q.torque_limit_nm:.2f}",
                      "[green]yes" if q.success else "[red]no", f"{q.ts_itae:.3f}",
                      f"{q.peak_torque_nm:.2f}", f"{q.final_abs_theta_rad:.3f}")
        con.print(t)
    return out


def _run_slung(args: argparse.Namespace, con: Console) -> dict[str, Any]:
    from policies.evaluation import as_dicts, slung_load_lengths, spec_from_policy
    out: dict[str, Any] = {"system": "slung-load", "lag_s": args.lag_s, "policies": {}}
    rows: dict[str, list[Any]] = {}
    for name in args.policy:
        pol = _load(name, "slung-load")
        pts = slung_load_lengths(spec_from_policy(pol), args.lengths, args.lag_s)
        rows[name] = pts
        out["policies"][name] = {"homogeneous": pol.manifest.homogeneous,
                                 "action_form": pol.manifest.action_form,
                                 "points": as_dicts(pts)}
    t = Table(title=f"closest approach of the load to the target, first swing (lag {args.lag_s} s)"
              "  [m (units of l)]")
    t.add_column("cable m", justify="right")
    for name in rows:
        t.add_column(name, justify="right")
    for i, length in enumerate(args.lengths):
        cells = []
        for pts in rows.values():
            p = pts[i]
            colour = "green" if p.closest_approach_nd < 0.05 else "red"
            cells.append(f"[{colour}]{p.closest_approach_m:.4f} ({p.closest_approach_nd:.3f})")
        t.add_row(f"{length:g}", *cells)
    con.print(t)
    return out


def run(args: argparse.Namespace) -> int:
    """Evaluate, print the rich table(s), write the JSON."""
    con = Console()
    try:
        out = _run_pendulum(args, con) if args.system == "pendulum" else _run_slung(args, con)
    except (FileNotFoundError, ValueError) as exc:
        con.print(f"[red]error:[/red] {exc}")
        return 2
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(out, indent=2))
    return 0

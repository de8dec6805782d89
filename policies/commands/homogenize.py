"""``policies homogenize``: the automatic homogenizer on a built-in or user model.

Runs the GP search of :mod:`policies.homogenizer`, prints the coefficients
found (simplified with sympy), their re-simulated homogeneity costs next to
the untransformed loop and the paper's transformation, and the run time;
``--json OUT`` writes the same as a self-describing document.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
import time
from pathlib import Path

import numpy as np

NAME = "homogenize"
HELP = (
    "find homogeneity transformations by genetic programming from simulations alone "
    "(PROBLEM: pendulum, driver-load or MODULE:FUNCTION)"
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``policies homogenize``."""
    parser.add_argument(
        "problem",
        help="pendulum, driver-load, or MODULE:FUNCTION (a user model; see policies.homogenizer.loader)",
    )
    parser.add_argument(
        "--vary", action="append", metavar="PARAM[,PARAM]",
        help="parameter under investigation; repeat for several, join with commas to vary together "
        "(default: the problem's own list, e.g. m and l for the pendulum)",
    )
    parser.add_argument("--factors", type=float, nargs="+", metavar="F",
                        help="variation factors applied to each group (default: the problem's, 0.4 2.5)")
    parser.add_argument("--seed", type=int, default=0, help="random seed of the search (default 0)")
    from policies.homogenizer.settings import SearchSettings

    d = SearchSettings()
    parser.add_argument("--population", type=int, default=d.population,
                        help=f"GP population (default {d.population})")
    parser.add_argument("--generations", type=int, default=d.max_generations,
                        help=f"generation limit, restarts included (default {d.max_generations})")
    parser.add_argument("--patience", type=int, default=d.patience,
                        help="generations without improvement before a restart or the stop "
                        f"(default {d.patience})")
    parser.add_argument("--restarts", type=int, default=d.restarts,
                        help=f"fresh populations tried after stagnation (default {d.restarts})")
    parser.add_argument("--target-cost", type=float, default=d.target_cost,
                        help=f"stop when the best mean cost is below this (default {d.target_cost:g})")
    parser.add_argument("--time-budget-s", type=float, default=d.time_budget_s,
                        help=f"wall-clock budget of all searches together (default {d.time_budget_s:g})")
    parser.add_argument("--joint", action="store_true",
                        help="one search over every varied parameter at once instead of one per group")
    parser.add_argument("--tolerance", type=float, default=1e-6,
                        help="re-simulated relative J_h that counts as verified (default 1e-6)")
    parser.add_argument("--strict", action="store_true", help="exit 1 when the result is not verified")
    parser.add_argument("--quiet", action="store_true", help="no per-generation progress on stderr")
    parser.add_argument("--json", type=Path, metavar="OUT", help="write the result document here")


def run(args: argparse.Namespace) -> int:
    """Run the homogenizer; 0 on completion, 1 if ``--strict`` and unverified, 2 on bad input."""
    from policies.homogenizer import SearchSettings, homogenize, load_problem

    started = time.perf_counter()
    try:
        problem = load_problem(args.problem)
        groups = [g.split(",") for g in args.vary] if args.vary else None
        settings = SearchSettings(
            population=args.population, max_generations=args.generations, patience=args.patience,
            restarts=args.restarts, target_cost=args.target_cost, time_budget_s=args.time_budget_s,
        )
        if not args.tolerance > 0.0:
            raise ValueError(f"--tolerance must be positive, got {args.tolerance}")

        def log(line: str) -> None:
            if not args.quiet:
                print(line, file=sys.stderr, flush=True)

        report = homogenize(
            problem, np.random.default_rng(args.seed), groups=groups, factors=args.factors,
            settings=settings, joint=args.joint, tolerance=args.tolerance, log=log,
        )
    except ValueError as exc:
        print(f"policies homogenize: error: {exc}", file=sys.stderr)
        return 2
    elapsed = time.perf_counter() - started
    print(_render(report, elapsed))
    if args.json is not None:
        doc = report.to_json(command=_command(args), seed=args.seed)
        doc["wall_time_s"] = elapsed
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(doc, indent=2) + "\n")
    return 1 if args.strict and not report.verified else 0


def _command(args: argparse.Namespace) -> str:
    """The command line that reproduces this run, every search option explicit."""
    parts = ["policies", "homogenize", args.problem]
    for group in args.vary or ():
        parts += ["--vary", group]
    if args.factors:
        parts += ["--factors", *(f"{f:g}" for f in args.factors)]
    parts += [
        "--seed", str(args.seed), "--population", str(args.population),
        "--generations", str(args.generations), "--patience", str(args.patience),
        "--restarts", str(args.restarts), "--target-cost", f"{args.target_cost:g}",
        "--time-budget-s", f"{args.time_budget_s:g}", "--tolerance", f"{args.tolerance:g}",
    ]
    if args.joint:
        parts.append("--joint")
    return " ".join(shlex.quote(p) for p in parts)


def _render(report: object, elapsed_s: float) -> str:
    from policies.homogenizer import HomogenizeReport

    assert isinstance(report, HomogenizeReport)
    lines = [
        f"problem {report.problem}: varied {'; '.join(','.join(g) for g in report.groups)}"
        f"{' (joint search)' if report.joint else ''}",
        "",
        f"{'slot':<6} {'found':<18} {'normalized':<22} {'paper':<14} same up to a constant",
    ]
    for s in report.slots:
        same = "-" if s.matches_reference is None else ("yes" if s.matches_reference else "no")
        ref = s.reference or "-"
        if s.matches_reference and s.ratio_to_reference not in (None, "1"):
            same += f" (found/paper = {s.ratio_to_reference})"
        lines.append(f"{s.slot:<6} {s.expression:<18} {s.normalized:<22} {ref:<14} {same}")
    lines += ["", f"re-simulated on dt = {report.verify_dt_s:g} s (relative J_h; time error |ln(gamma* zeta)|)",
              f"{'case':<14} {'J_h found':>10} {'J_h none':>10} {'J_h paper':>10} {'gamma*':>9} {'time err':>9}"]
    for c in report.checks:
        ref = "-" if c.j_h_reference is None else f"{c.j_h_reference:.2e}"
        lines.append(f"{c.label:<14} {c.j_h:>10.2e} {c.j_h_identity:>10.2e} {ref:>10} "
                     f"{c.gamma:>9.5f} {c.time_error:>9.1e}")
    lines.append("")
    for r in report.searches:
        lines.append(
            f"search over {','.join(r.terminals)}: {r.termination.name.lower()} after {r.generations} "
            f"generations ({r.restarts} restarts), cost {r.cost:.2e}, {r.n_evaluated} evaluated, "
            f"{r.n_simulated} simulated, {r.n_failed} failed, {r.elapsed_s:.1f} s"
        )
    verdict = "verified" if report.verified else "NOT verified"
    lines.append(f"{verdict}: max J_h {report.max_j_h:.2e}, max time error {report.max_time_error:.1e} "
                 f"(tolerance {report.tolerance:g}); run time {elapsed_s:.1f} s")
    return "\n".join(lines)

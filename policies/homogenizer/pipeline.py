"""The automatic homogenizer end to end: search, read symbolically, verify by re-simulation.

By default the paper's set-up is run once per parameter under investigation
(each ``--vary`` group, its own GP over its own cases and with only that
group's parameters as terminals) and the per-group coefficients are
multiplied: for transformations that are products of powers of the
parameters, as Theorems 1 and 2 are, the dependence on each parameter is found
where it alone varies. ``joint=True`` runs one GP over all cases instead.

The product is then checked where it was not searched: every case again, plus
joint cases that scale all groups at once, re-simulated on a grid
``verify_refine`` times finer with the simplified sympy expressions (not the
trees), next to the untransformed loop and the problem's reference.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import sympy as sp

from policies.homogenizer.cost import CostSettings, HomogeneityCost
from policies.homogenizer.problem import Array, Case, HomogenizationProblem, make_cases
from policies.homogenizer.search import Generation, SearchResult, search
from policies.homogenizer.settings import SearchSettings
from policies.homogenizer.symbolic import (
    combine,
    compare,
    normalized,
    parse_reference,
    pretty,
    ratio_function,
    tree_to_sympy,
)

SCHEMA_VERSION: int = 1


@dataclass(frozen=True, slots=True)
class SlotReport:
    """One coefficient of the found transformation."""

    slot: str
    expression: str
    normalized: str
    reference: str | None
    ratio_to_reference: str | None
    matches_reference: bool | None
    """Equal to the reference up to a factor free of every varied parameter."""


@dataclass(frozen=True, slots=True)
class CaseCheck:
    """Re-simulated cost of one verification case."""

    label: str
    j_h: float
    gamma: float
    zeta_ratio: float
    time_error: float
    """``|ln(gamma* zeta_ratio)|``: how well the found time scale predicts the one measured."""
    j_h_identity: float
    j_h_reference: float | None


@dataclass(frozen=True, slots=True)
class HomogenizeReport:
    """Everything a run produced; :meth:`to_json` is the ``--json`` document."""

    problem: str
    groups: tuple[tuple[str, ...], ...]
    joint: bool
    searches: tuple[SearchResult, ...]
    slots: tuple[SlotReport, ...]
    checks: tuple[CaseCheck, ...]
    tolerance: float
    verify_dt_s: float
    elapsed_s: float

    @property
    def max_j_h(self) -> float:
        """Worst re-simulated cost over the verification cases."""
        return max(c.j_h for c in self.checks)

    @property
    def max_time_error(self) -> float:
        """Worst ``|ln(gamma* zeta_ratio)|`` over the verification cases."""
        return max(c.time_error for c in self.checks)

    @property
    def verified(self) -> bool:
        """Re-simulated cost and time-scale error both within the tolerance on every case."""
        return self.max_j_h <= self.tolerance and self.max_time_error <= self.tolerance

    def to_json(self, command: str, seed: int) -> dict[str, object]:
        """A self-describing result document."""
        return {
            "schema_version": SCHEMA_VERSION,
            "command": command,
            "seed": seed,
            "problem": self.problem,
            "groups": [list(g) for g in self.groups],
            "joint": self.joint,
            "verified": self.verified,
            "tolerance": self.tolerance,
            "max_j_h": self.max_j_h,
            "max_time_error": self.max_time_error,
            "verify_dt_s": self.verify_dt_s,
            "elapsed_s": self.elapsed_s,
            "slots": [
                {
                    "slot": s.slot, "expression": s.expression, "normalized": s.normalized,
                    "reference": s.reference, "ratio_to_reference": s.ratio_to_reference,
                    "matches_reference": s.matches_reference,
                }
                for s in self.slots
            ],
            "checks": [
                {
                    "case": c.label, "j_h": c.j_h, "gamma": c.gamma, "zeta_ratio": c.zeta_ratio,
                    "time_error": c.time_error, "j_h_identity": c.j_h_identity,
                    "j_h_reference": c.j_h_reference,
                }
                for c in self.checks
            ],
            "searches": [
                {
                    "terminals": list(r.terminals), "trees": list(r.trees), "cost": r.cost,
                    "j_h": list(r.j_h), "termination": r.termination.name,
                    "generations": r.generations, "evaluated": r.n_evaluated,
                    "simulated": r.n_simulated, "failed": r.n_failed, "restarts": r.restarts,
                    "elapsed_s": r.elapsed_s,
                }
                for r in self.searches
            ],
        }


def joint_cases(problem: HomogenizationProblem, groups: Sequence[Sequence[str]],
                factors: Sequence[float]) -> tuple[Case, ...]:
    """Cases that scale every group at once by each factor (none for a single group)."""
    if len(groups) < 2:
        return ()
    names = {n for g in groups for n in g}
    label = tuple(n for n in problem.params if n in names)
    return tuple(
        Case(group=label, factor=float(f),
             params={k: v * (float(f) if k in names else 1.0) for k, v in problem.params.items()})
        for f in factors
    )


def _ratios(exprs: Sequence[sp.Expr], names: Sequence[str], cases: Sequence[Case],
            nominal: Mapping[str, float]) -> Array:
    """(n_cases, n_slots) values of ``c(alpha_case) / c(alpha_bar)``."""
    points = {n: np.array([c.params[n] for c in cases] + [nominal[n]]) for n in names}
    cols = []
    for e in exprs:
        v = ratio_function(e, names)(points)
        cols.append(v[:-1] / v[-1])
    return np.stack(cols, axis=1)


def homogenize(
    problem: HomogenizationProblem,
    rng: np.random.Generator,
    groups: Sequence[Sequence[str]] | None = None,
    factors: Sequence[float] | None = None,
    settings: SearchSettings | None = None,
    cost_settings: CostSettings | None = None,
    joint: bool = False,
    tolerance: float = 1e-6,
    verify_refine: int = 4,
    clock: Callable[[], float] = time.perf_counter,
    log: Callable[[str], None] | None = None,
) -> HomogenizeReport:
    """Find, read and verify a homogenizing transformation of ``problem``."""
    start = clock()
    st = settings or SearchSettings()
    all_cases = make_cases(problem, groups, factors)
    chosen = tuple(dict.fromkeys(c.group for c in all_cases))
    used_factors = tuple(dict.fromkeys(c.factor for c in all_cases))
    names = list(problem.params)
    if not joint:
        owner: dict[str, str] = {}
        for g in chosen:
            for n in g:
                if n in owner:
                    raise ValueError(
                        f"parameter {n!r} is in two groups ({owner[n]!r} and {','.join(g)!r}): the "
                        "per-group coefficients would multiply it twice; use disjoint groups or --joint"
                    )
                owner[n] = ",".join(g)
    batches = [all_cases] if joint else [tuple(c for c in all_cases if c.group == g) for g in chosen]
    results: list[SearchResult] = []
    for batch in batches:
        spent = clock() - start
        budget = max(st.time_budget_s - spent, 1e-3)
        sub = dataclasses.replace(st, time_budget_s=budget)
        label = "all" if joint else ",".join(batch[0].group)

        def progress(g: Generation, label: str = label) -> None:
            if log is not None:
                log(f"[{label}] gen {g.index:3d}  cost {g.best_cost:.3e}  size {g.best_size:3d}  "
                    f"sims {g.n_simulated:6d}  {g.elapsed_s:6.1f} s")

        results.append(search(problem, batch, rng, sub, cost_settings, clock=clock, log=progress))
    exprs = [
        combine([tree_to_sympy(r.trees[s], names) for r in results])
        for s in range(len(problem.slot_names))
    ]
    varied = {n for g in chosen for n in g}
    fixed = [n for n in names if n not in varied]
    slots = []
    for slot, e in zip(problem.slot_names, exprs, strict=True):
        ref_text = problem.reference.get(slot)
        ratio_text, matches = (None, None)
        if ref_text is not None:
            ratio_text, matches = compare(e, parse_reference(ref_text, names), fixed)
        slots.append(SlotReport(slot, pretty(e), pretty(normalized(e, problem.params, fixed)),
                                ref_text, ratio_text, matches))
    checks, verify_dt = _verify(problem, exprs, all_cases + joint_cases(problem, chosen, used_factors),
                                cost_settings, verify_refine)
    return HomogenizeReport(
        problem=problem.name, groups=chosen, joint=joint, searches=tuple(results),
        slots=tuple(slots), checks=checks, tolerance=tolerance, verify_dt_s=verify_dt,
        elapsed_s=clock() - start,
    )


def _verify(problem: HomogenizationProblem, exprs: Sequence[sp.Expr], cases: Sequence[Case],
            cost_settings: CostSettings | None, refine: int) -> tuple[tuple[CaseCheck, ...], float]:
    names = list(problem.params)
    dt = problem.dt_s / refine
    cost = HomogeneityCost(problem, cases, cost_settings, dt_s=dt)
    n = problem.n_state + 1
    idx = list(range(len(cases)))
    found = _ratios(exprs, names, cases, problem.params)
    blocks = [found[:, :n], np.ones((len(cases), n))]
    has_reference = all(s in problem.reference for s in problem.slot_names[:n])
    if has_reference:
        ref_exprs = [parse_reference(problem.reference[s], names) for s in problem.slot_names[:n]]
        blocks.append(_ratios(ref_exprs, names, cases, problem.params))
    # one batched evaluation for the found, the untransformed and the reference loops
    both = cost.evaluate(np.concatenate(blocks), idx * len(blocks))
    k = len(cases)
    res_j, res_g, ident_j = both.j_h[:k], both.gamma[:k], both.j_h[k : 2 * k]
    ref_j: list[float | None] = both.j_h[2 * k :].tolist() if has_reference else [None] * k
    checks = tuple(
        CaseCheck(
            label=c.label, j_h=float(res_j[i]), gamma=float(res_g[i]),
            zeta_ratio=float(found[i, -1]),
            time_error=abs(math.log(res_g[i] * found[i, -1])) if found[i, -1] > 0 else math.inf,
            j_h_identity=float(ident_j[i]), j_h_reference=ref_j[i],
        )
        for i, c in enumerate(cases)
    )
    return checks, dt

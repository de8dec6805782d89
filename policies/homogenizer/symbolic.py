"""Symbolic reading of the coefficient trees (sympy): simplify, combine, normalize, compare.

A tree's text (``mul(m, sqrt(l))``) is parsed with ``mul``, ``div``, ``sqrt``
and ``one`` read as the plain operations on positive symbols, which is exact
for the protected primitives on the positive parameters the search uses.

Constant factors of a coefficient are not identifiable from simulations (the
ratio ``c(alpha)/c(alpha_bar)`` is all the cost sees), nor is the dependence on
a parameter that was held fixed. Two readings are reported for each slot:

* ``expression``: the simplified product of the trees found (one per varied
  parameter group, or one from a joint search);
* ``normalized``: ``c(alpha) / c(alpha_bar)``, equal to 1 at the nominal point,
  with the numeric factor written as a power of a fixed parameter when one
  matches its nominal value (Theorem 1's ``m l / g`` is this reading: the
  paper's nominal point is ``m = 1``, ``l = g``).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from fractions import Fraction
from itertools import product

import numpy as np
import sympy as sp
from sympy.parsing.sympy_parser import parse_expr

from policies.homogenizer.problem import Array

_EXPONENTS: tuple[Fraction, ...] = tuple(Fraction(k, 2) for k in range(-6, 7) if k != 0)


def symbols(names: Sequence[str]) -> dict[str, sp.Symbol]:
    """Positive sympy symbols for parameter names."""
    return {n: sp.Symbol(n, positive=True) for n in names}


def tree_to_sympy(text: str, names: Sequence[str]) -> sp.Expr:
    """Parse a DEAP tree's text over the parameters ``names``."""
    local: dict[str, object] = {
        "mul": lambda a, b: a * b,
        "div": lambda a, b: a / b,
        "sqrt": sp.sqrt,
        "one": sp.Integer(1),
        **symbols(names),
    }
    return sp.simplify(parse_expr(text, local_dict=local, evaluate=True))


def parse_reference(text: str, names: Sequence[str]) -> sp.Expr:
    """Parse a reference expression such as ``m*l/g`` over the parameters ``names``."""
    return sp.simplify(parse_expr(text, local_dict=dict(symbols(names)), evaluate=True))


def combine(parts: Sequence[sp.Expr]) -> sp.Expr:
    """Product of the per-group coefficients, simplified."""
    return sp.simplify(sp.Mul(*parts))


def _exponents(expr: sp.Expr) -> tuple[sp.Expr, dict[sp.Symbol, sp.Rational]] | None:
    """``coef * prod(p^e)`` with rational e, or None if ``expr`` is not such a monomial."""
    coef, rest = expr.as_coeff_Mul()
    powers: dict[sp.Symbol, sp.Rational] = {}
    for base, e in rest.as_powers_dict().items():
        if base == 1:
            continue
        if not isinstance(base, sp.Symbol) or not e.is_Rational:
            return None
        powers[base] = powers.get(base, sp.Integer(0)) + e
    return coef, {b: e for b, e in powers.items() if e != 0}


def pretty(expr: sp.Expr) -> str:
    """A monomial the way the paper writes it (``sqrt(l/g)``, ``1/sqrt(g*l)``), else sympy's text."""
    parsed = _exponents(expr)
    if parsed is None:
        return str(expr)
    coef, powers = parsed
    num_int: list[str] = []
    den_int: list[str] = []
    num_half: list[str] = []
    den_half: list[str] = []
    for sym in sorted(powers, key=str):
        e = Fraction(int(powers[sym].p), int(powers[sym].q))
        if e.denominator not in (1, 2):
            return str(expr)
        whole, half = int(abs(e)), abs(e) - int(abs(e))
        name = str(sym)
        power = name if whole == 1 else f"{name}**{whole}"
        if whole:
            (num_int if e > 0 else den_int).append(power)
        if half:
            (num_half if e > 0 else den_half).append(name)
    num = list(num_int)
    den = list(den_int)
    if num_half and den_half:
        num.append(f"sqrt({'*'.join(num_half)}/{_group(den_half)})")
    elif num_half:
        num.append(f"sqrt({'*'.join(num_half)})")
    elif den_half:
        den.append(f"sqrt({'*'.join(den_half)})")
    c = "" if coef == 1 else f"{float(coef):.6g}"
    top = "*".join(([c] if c else []) + num) or "1"
    return top if not den else f"{top}/{_group(den)}"


def _group(items: Sequence[str]) -> str:
    return items[0] if len(items) == 1 else f"({'*'.join(items)})"


def normalized(expr: sp.Expr, nominal: Mapping[str, float], fixed: Sequence[str]) -> sp.Expr:
    """``expr / expr(alpha_bar)``, its numeric factor written with fixed parameters where exact."""
    if not {str(s) for s in expr.free_symbols} <= set(nominal):
        return expr
    syms = symbols(list(nominal))
    value = float(expr.subs({syms[n]: v for n, v in nominal.items()}))
    if not math.isfinite(value) or value == 0.0:
        return expr
    fixed_values = {s: nominal[str(s)] for s in expr.free_symbols if str(s) in fixed}
    coef, monomial = sp.simplify(expr.subs(fixed_values) / value).as_coeff_Mul()
    factor = float(coef)
    best: sp.Expr = sp.Float(factor, 6) if abs(factor - 1.0) > 1e-12 else sp.Integer(1)
    best_weight = math.inf
    names = [f for f in fixed if f in nominal and nominal[f] != 1.0]
    for k in (1, 2):
        for combo in _subsets(names, k):
            for exps in product(_EXPONENTS, repeat=len(combo)):
                guess = math.prod(nominal[f] ** float(e) for f, e in zip(combo, exps, strict=True))
                weight = sum(abs(float(e)) for e in exps)
                if abs(guess / factor - 1.0) < 1e-9 and weight < best_weight:
                    best_weight = weight
                    best = sp.Mul(*(syms[f] ** sp.Rational(e.numerator, e.denominator)
                                    for f, e in zip(combo, exps, strict=True)))
    return sp.simplify(monomial * best)


def _subsets(names: Sequence[str], k: int) -> list[tuple[str, ...]]:
    if k == 1:
        return [(n,) for n in names]
    return [(a, b) for i, a in enumerate(names) for b in names[i + 1 :]]


def compare(found: sp.Expr, reference: sp.Expr, constants: Sequence[str]) -> tuple[str, bool]:
    """``found / reference`` simplified, and whether it is free of every non-constant parameter."""
    ratio = sp.simplify(found / reference)
    free = {str(s) for s in ratio.free_symbols}
    return str(ratio), free <= set(constants)


def ratio_function(expr: sp.Expr, names: Sequence[str]) -> Callable[[Mapping[str, Array]], Array]:
    """Numeric ``expr`` over parameter arrays ``{name: (P,)}`` -> (P,)."""
    syms = symbols(names)
    fn = sp.lambdify([syms[n] for n in names], expr, modules="numpy")

    def evaluate(points: Mapping[str, Array]) -> Array:
        args = [np.asarray(points[n], dtype=np.float64) for n in names]
        size = args[0].shape[0]
        return np.broadcast_to(np.asarray(fn(*args), dtype=np.float64), (size,)).copy()

    return evaluate

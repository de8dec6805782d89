"""GP representation of a candidate transformation: one DEAP expression tree per coefficient.

An individual is a :class:`MultiTree`, a list of ``deap.gp.PrimitiveTree`` in
the slot order ``c0, c1 .. cn, zeta`` of equation ``u_scaled`` plus the time
scale ``tau = zeta t``. Every tree is built from the problem's parameters and
the constant 1 with ``mul``, protected ``div`` and protected ``sqrt``: products
of rational powers of the parameters (the form of Theorems 1 and 2). On
positive parameters, the only values the search ever feeds them, the protected
operators coincide with the plain ones, so the sympy reading of a tree is exact.

Variation works slot-wise: crossover swaps whole coefficients between two
parents (uniformly, so a good ``c0`` of one can join a good ``c2`` of another)
and then recombines one slot by DEAP's one-point subtree crossover; mutation
rewrites one slot with one of DEAP's tree mutations. A child whose tree grows
past the height limit keeps its parent's tree for that slot (bloat control,
with the size penalty of the fitness as the parsimony pressure).
"""

from __future__ import annotations

import math
import random
from collections.abc import Callable, Mapping, Sequence
from functools import partial
from typing import Any

import numpy as np
from deap import base, gp

from policies.homogenizer.problem import Array

_TINY: float = 1e-12
KAPPA_MOVE_PROB: float = 0.15
"""Share of mutations that are the amplitude move :func:`mutate_kappa`."""


def protected_div(a: Any, b: Any) -> Any:
    """``a / b``, and 1 where ``|b|`` is below 1e-12."""
    a_arr, b_arr = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    safe = np.abs(b_arr) > _TINY
    with np.errstate(all="ignore"):
        out = np.where(safe, a_arr / np.where(safe, b_arr, 1.0), 1.0)
    return out


def protected_sqrt(a: Any) -> Any:
    """``sqrt(|a|)``."""
    return np.sqrt(np.abs(np.asarray(a, dtype=np.float64)))


def multiply(a: Any, b: Any) -> Any:
    """``a * b`` over floats or arrays."""
    with np.errstate(all="ignore"):
        return np.multiply(a, b)


def make_pset(param_names: Sequence[str]) -> gp.PrimitiveSet:
    """Primitives ``mul``, ``div``, ``sqrt``; terminals the parameters (arguments) and ``one``."""
    pset = gp.PrimitiveSet("coefficient", len(param_names))
    pset.addPrimitive(multiply, 2, name="mul")
    pset.addPrimitive(protected_div, 2, name="div")
    pset.addPrimitive(protected_sqrt, 1, name="sqrt")
    pset.addTerminal(1.0, name="one")
    pset.renameArguments(**{f"ARG{i}": name for i, name in enumerate(param_names)})
    return pset


class TreeFitness(base.Fitness):  # type: ignore[misc]
    """Single objective, minimized: mean homogeneity cost plus the size penalty."""

    weights = (-1.0,)


class MultiTree(list[gp.PrimitiveTree]):
    """One tree per coefficient slot, with a DEAP fitness."""

    def __init__(self, trees: Sequence[gp.PrimitiveTree] = ()) -> None:
        super().__init__(trees)
        self.fitness = TreeFitness()
        self.cost = math.inf
        """Mean homogeneity cost without the size penalty (set by the search)."""

    @property
    def size(self) -> int:
        """Total number of nodes over all slots."""
        return sum(len(t) for t in self)

    @property
    def height(self) -> int:
        """Largest tree height."""
        return max(int(t.height) for t in self)

    def key(self) -> tuple[str, ...]:
        """Text of every tree (identifies the individual)."""
        return tuple(str(t) for t in self)


def random_individual(pset: gp.PrimitiveSet, n_slots: int, max_depth: int) -> MultiTree:
    """Ramped half-and-half trees of depth 0..max_depth, one per slot (uses ``random``)."""
    return MultiTree(
        [gp.PrimitiveTree(gp.genHalfAndHalf(pset, min_=0, max_=max_depth)) for _ in range(n_slots)]
    )


def _within(tree: gp.PrimitiveTree, max_height: int) -> bool:
    return bool(tree.height <= max_height)


def mate(ind1: MultiTree, ind2: MultiTree, max_height: int) -> tuple[MultiTree, MultiTree]:
    """Uniform slot swap, then one-point subtree crossover on one random slot (in place)."""
    for i in range(len(ind1)):
        if random.random() < 0.5:
            ind1[i], ind2[i] = ind2[i], ind1[i]
    i = random.randrange(len(ind1))
    a, b = gp.PrimitiveTree(ind1[i]), gp.PrimitiveTree(ind2[i])
    a, b = gp.cxOnePoint(a, b)
    if _within(a, max_height):
        ind1[i] = a
    if _within(b, max_height):
        ind2[i] = b
    return ind1, ind2


def mutate_kappa(ind: MultiTree, pset: gp.PrimitiveSet, max_height: int) -> tuple[MultiTree]:
    """Amplitude move: every state slot times ``sqrt(p)^s``, the control slot times ``sqrt(p)^-s``.

    The scalar amplitude ``kappa`` of ``eq_defi`` moves all states together; for
    a nearly linear loop such a move changes the cost little, so candidates one
    kappa-step from the answer form a basin that single-slot mutations leave
    only by luck. ``s = +-1`` and ``p`` (an argument of ``pset``) are drawn at
    random; the move is dropped if a tree would pass the height limit.
    """
    p = random.choice(pset.arguments)
    up, down = ("mul", "div") if random.random() < 0.5 else ("div", "mul")
    moved = []
    for i, tree in enumerate(ind[:-1]):
        op = down if i == 0 else up
        new = gp.PrimitiveTree.from_string(f"{op}({tree}, sqrt({p}))", pset)
        if not _within(new, max_height):
            return (ind,)
        moved.append(new)
    ind[:-1] = moved
    return (ind,)


def mutate(ind: MultiTree, pset: gp.PrimitiveSet, max_height: int) -> tuple[MultiTree]:
    """On one slot: a fresh small tree, or one of DEAP's mutations (uniform subtree, node
    replacement, shrink, insert); now and then the amplitude move :func:`mutate_kappa` on all."""
    if random.random() < KAPPA_MOVE_PROB:
        return mutate_kappa(ind, pset, max_height)
    i = random.randrange(len(ind))
    tree = gp.PrimitiveTree(ind[i])
    roll = random.random()
    if roll < 0.2:
        # reset the slot: a fresh small tree (a bloated tree rarely mutates at its root)
        tree = gp.PrimitiveTree(gp.genHalfAndHalf(pset, min_=0, max_=2))
    elif roll < 0.45:
        expr: Callable[..., Any] = partial(gp.genFull, min_=0, max_=2)
        (tree,) = gp.mutUniform(tree, expr=expr, pset=pset)
    elif roll < 0.7:
        (tree,) = gp.mutNodeReplacement(tree, pset=pset)
    elif roll < 0.85:
        (tree,) = gp.mutShrink(tree)
    else:
        (tree,) = gp.mutInsert(tree, pset=pset)
    if _within(tree, max_height):
        ind[i] = tree
    return (ind,)


class TreeEvaluator:
    """Numeric values of trees at many parameter points, with compiled trees cached by text."""

    def __init__(self, pset: gp.PrimitiveSet, param_names: Sequence[str]) -> None:
        self.pset = pset
        self.param_names = tuple(param_names)
        self._compiled: dict[str, Callable[..., Any]] = {}

    def values(self, ind: MultiTree, points: Mapping[str, Array]) -> Array:
        """Slot values ``(n_slots, P)`` at P parameter points ``{name: (P,)}``."""
        args = [np.asarray(points[n], dtype=np.float64) for n in self.param_names]
        n_points = args[0].shape[0]
        out = np.empty((len(ind), n_points))
        for s, tree in enumerate(ind):
            text = str(tree)
            fn = self._compiled.get(text)
            if fn is None:
                fn = gp.compile(tree, self.pset)
                self._compiled[text] = fn
            with np.errstate(all="ignore"):
                out[s] = np.broadcast_to(np.asarray(fn(*args), dtype=np.float64), (n_points,))
        return out

"""The genetic-programming search for a homogenizing transformation (DEAP).

Section "Algorithmic Homogenization": the cost of each candidate is fed back
to the GP, which keeps modifying the transformations until a termination
criterion holds. Fitness of an individual (minimized)::

    cost    = mean over cases of ( J_h + w_t |ln(gamma* zeta_ratio)| )
    fitness = cost + size_penalty * (number of nodes)

``J_h`` and ``gamma*`` come from :class:`~policies.homogenizer.cost.HomogeneityCost`;
the second term asks the evolved time-scale tree to predict the time scale the
cost found (``gamma* = 1 / zeta_ratio`` for an exact transformation); the last
is the parsimony pressure. Every distinct (case, coefficient values) pair is
simulated once: identical numbers from different trees share a cached cost.

Termination (:class:`Termination`): the best cost reaches ``target_cost``; or
``max_generations``; or the wall-clock budget of the injected clock; or
``patience`` generations without a better fitness once ``restarts`` fresh
populations have been tried (each restart is triggered by such a stall).

DEAP draws from the standard library's global ``random``; the search seeds it
from the injected ``numpy.random.Generator`` and restores its previous state
afterwards, so a seed fixes the result and callers' random streams are untouched.
"""

from __future__ import annotations

import enum
import math
import random
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np
from deap import gp, tools

from policies.homogenizer.cost import FAILED_COST, CostSettings, HomogeneityCost
from policies.homogenizer.problem import Array, Case, HomogenizationProblem
from policies.homogenizer.settings import SearchSettings
from policies.homogenizer.trees import (
    MultiTree,
    TreeEvaluator,
    make_pset,
    mate,
    mutate,
    random_individual,
)

DEDUP_TRIES: int = 4
"""Extra mutations tried on a child that duplicates a kept individual's coefficients."""


class Termination(enum.Enum):
    """Why the search stopped."""

    CONVERGED = "the best cost reached the target"
    MAX_GENERATIONS = "the generation limit was reached"
    STAGNATION = "the best fitness stopped improving, restarts included"
    TIME_BUDGET = "the wall-clock budget ran out"


@dataclass(frozen=True, slots=True)
class Generation:
    """One line of the search log."""

    index: int
    best_fitness: float
    best_cost: float
    best_size: int
    n_simulated: int
    elapsed_s: float


@dataclass(frozen=True, slots=True)
class SearchResult:
    """The best transformation found and how the search went."""

    trees: tuple[str, ...]
    """DEAP text of each slot's tree, in ``problem.slot_names`` order."""
    terminals: tuple[str, ...]
    """Parameters the trees were built from."""
    cost: float
    fitness: float
    j_h: tuple[float, ...]
    """Per case."""
    gamma: tuple[float, ...]
    zeta_ratio: tuple[float, ...]
    termination: Termination
    generations: int
    restarts: int
    n_evaluated: int
    """Individuals whose fitness was computed."""
    n_simulated: int
    """Varied closed loops actually simulated (the cache removes the rest)."""
    n_failed: int
    """Candidates whose varied loop failed (non-finite, or the model raised); cost FAILED_COST."""
    elapsed_s: float
    history: tuple[Generation, ...]


@contextmanager
def _seeded_stdlib_random(rng: np.random.Generator) -> Iterator[None]:
    saved = random.getstate()
    random.seed(int(rng.integers(0, 2**63 - 1)))
    try:
        yield
    finally:
        random.setstate(saved)


def _row_key(case: int, row: Array) -> tuple[int, tuple[float, ...]] | None:
    """Cache key of a ratio row on a case (log ratios to 1e-9), None if not all positive finite."""
    if not (np.all(np.isfinite(row)) and np.all(row > 0.0)):
        return None
    return case, tuple(np.round(np.log(row), 9).tolist())


class _Fitness:
    """Evaluates individuals through the cost, caching per (case, coefficient values)."""

    def __init__(
        self, problem: HomogenizationProblem, cases: Sequence[Case], cost: HomogeneityCost,
        evaluator: TreeEvaluator, settings: SearchSettings,
    ) -> None:
        self.problem, self.cases, self.cost = problem, tuple(cases), cost
        self.evaluator, self.settings = evaluator, settings
        names = evaluator.param_names
        # Points: every case, then the nominal point (last column).
        self.points = {
            n: np.array([c.params[n] for c in self.cases] + [problem.params[n]]) for n in names
        }
        self.cache: dict[tuple[int, tuple[float, ...]], tuple[float, float]] = {}
        self.n_evaluated = 0
        self.n_failed = 0

    def semantic_key(self, ind: MultiTree) -> tuple[float, ...]:
        """The rounded coefficient ratios on every case: equal keys, equal fitness."""
        with np.errstate(all="ignore"):
            return tuple(np.round(np.log(np.abs(self.ratios(ind))), 9).ravel().tolist())

    def ratios(self, ind: MultiTree) -> Array:
        """``c_s(alpha_case) / c_s(alpha_bar)``, shape (n_cases, n_slots)."""
        v = self.evaluator.values(ind, self.points)
        with np.errstate(all="ignore"):
            return (v[:, :-1] / v[:, -1:]).T

    def assign(self, individuals: Sequence[MultiTree]) -> None:
        """Compute and set the fitness of every individual (one batched simulation for all misses)."""
        n_ctrl = self.problem.n_state + 1
        per_ind: list[tuple[Array, list[tuple[int, tuple[float, ...]] | None]]] = []
        todo: dict[tuple[int, tuple[float, ...]], Array] = {}
        for ind in individuals:
            r = self.ratios(ind)
            keys: list[tuple[int, tuple[float, ...]] | None] = []
            for c in range(len(self.cases)):
                row = r[c, :n_ctrl]
                new_key = _row_key(c, row)
                keys.append(new_key)
                if new_key is not None and new_key not in self.cache and new_key not in todo:
                    todo[new_key] = row
            per_ind.append((r, keys))
        if todo:
            key_list = list(todo)
            res = self.cost.evaluate(np.stack([todo[k] for k in key_list]), [k[0] for k in key_list])
            self.n_failed += res.n_failed
            for k, j, g in zip(key_list, res.j_h, res.gamma, strict=True):
                self.cache[k] = (float(j), float(g))
        w = self.settings.time_weight
        for ind, (r, keys) in zip(individuals, per_ind, strict=True):
            terms = []
            for c, maybe_key in enumerate(keys):
                zeta = r[c, -1]
                if maybe_key is None or not (math.isfinite(zeta) and zeta > 0.0):
                    terms.append(FAILED_COST)
                    continue
                j, g = self.cache[maybe_key]
                terms.append(j + w * abs(math.log(g * zeta)))
            cost = float(np.mean(terms))
            ind.cost = cost
            ind.fitness.values = (cost + self.settings.size_penalty * ind.size,)
            self.n_evaluated += 1

    def details(self, ind: MultiTree) -> tuple[tuple[float, ...], tuple[float, ...], tuple[float, ...]]:
        """Per-case ``J_h``, ``gamma*`` and ``zeta_ratio`` of an evaluated individual."""
        r = self.ratios(ind)
        n_ctrl = self.problem.n_state + 1
        js, gs = [], []
        for c in range(len(self.cases)):
            key = _row_key(c, r[c, :n_ctrl])
            j, g = (FAILED_COST, 1.0) if key is None else self.cache[key]
            js.append(j)
            gs.append(g)
        return tuple(js), tuple(gs), tuple(float(z) for z in r[:, -1])


def search(
    problem: HomogenizationProblem,
    cases: Sequence[Case],
    rng: np.random.Generator,
    settings: SearchSettings | None = None,
    cost_settings: CostSettings | None = None,
    clock: Callable[[], float] = time.perf_counter,
    log: Callable[[Generation], None] | None = None,
    terminals: Sequence[str] | None = None,
) -> SearchResult:
    """Evolve the coefficient trees of ``problem`` over ``cases`` until a termination criterion.

    ``terminals``: the parameters the trees may use, by default those the cases
    vary (a parameter held fixed cannot be identified from the responses).
    """
    st = settings or SearchSettings()
    if not cases:
        raise ValueError("the search needs at least one varied case")
    start = clock()
    if terminals is None:
        terminals = [n for n in problem.params if any(n in c.group for c in cases)]
    names = [n for n in problem.params if n in set(terminals)]
    unknown = set(terminals) - set(problem.params)
    if unknown or not names:
        raise ValueError(f"terminals must be parameters of {problem.name}, got {sorted(terminals)}")
    pset = make_pset(names)
    cost = HomogeneityCost(problem, cases, cost_settings)
    fit = _Fitness(problem, cases, cost, TreeEvaluator(pset, names), st)
    n_slots = len(problem.slot_names)
    history: list[Generation] = []
    restarts = 0
    with _seeded_stdlib_random(rng):
        pop = [random_individual(pset, n_slots, st.init_max_depth) for _ in range(st.population)]
        fit.assign(pop)
        hof = tools.HallOfFame(st.elite)  # this run's elite
        hof.update(pop)
        overall = tools.HallOfFame(1)  # best over all restarts
        overall.update(pop)
        best_seen = hof[0].fitness.values[0]
        stale = 0
        gen = 0
        while True:
            best = overall[0]
            history.append(
                Generation(gen, best.fitness.values[0], best.cost, best.size,
                           cost.n_simulated, clock() - start)
            )
            if log is not None:
                log(history[-1])
            if best.cost <= st.target_cost:
                termination = Termination.CONVERGED
                break
            if gen >= st.max_generations:
                termination = Termination.MAX_GENERATIONS
                break
            if clock() - start >= st.time_budget_s:
                termination = Termination.TIME_BUDGET
                break
            if stale >= st.patience:
                if restarts >= st.restarts:
                    termination = Termination.STAGNATION
                    break
                # Restart: a fresh population, away from the basin this one settled in.
                restarts += 1
                pop = [random_individual(pset, n_slots, st.init_max_depth) for _ in range(st.population)]
                fit.assign(pop)
                hof = tools.HallOfFame(st.elite)
                hof.update(pop)
                best_seen, stale = hof[0].fitness.values[0], 0
                gen += 1
                overall.update(pop)
                continue
            gen += 1
            offspring = _breed(pop, hof, fit, pset, st)
            fit.assign([c for c in offspring if not c.fitness.valid])
            pop = [_clone(e) for e in hof] + offspring
            hof.update(pop)
            overall.update(pop)
            if hof[0].fitness.values[0] < best_seen * (1.0 - 1e-9):
                best_seen = hof[0].fitness.values[0]
                stale = 0
            else:
                stale += 1
    best = overall[0]
    j_h, gamma, zeta = fit.details(best)
    return SearchResult(
        trees=best.key(), terminals=tuple(names), cost=float(best.cost),
        fitness=float(best.fitness.values[0]), j_h=j_h, gamma=gamma, zeta_ratio=zeta,
        termination=termination, generations=gen, restarts=restarts, n_evaluated=fit.n_evaluated,
        n_simulated=cost.n_simulated, n_failed=fit.n_failed, elapsed_s=clock() - start, history=tuple(history),
    )


def _breed(
    pop: Sequence[MultiTree], hof: tools.HallOfFame, fit: _Fitness, pset: gp.PrimitiveSet,
    st: SearchSettings,
) -> list[MultiTree]:
    """Tournament selection, slot-wise crossover and mutation, duplicate elimination."""
    parents = tools.selTournament(pop, st.population - st.elite, st.tournament_size)
    offspring = [_clone(p) for p in parents]
    for i in range(1, len(offspring), 2):
        if random.random() < st.cx_prob:
            mate(offspring[i - 1], offspring[i], st.max_height)
            del offspring[i - 1].fitness.values, offspring[i].fitness.values
    seen = {fit.semantic_key(e) for e in hof}
    for child in offspring:
        if random.random() < st.mut_prob:
            mutate(child, pset, st.max_height)
            del child.fitness.values
        # Duplicate elimination: a child that computes the same coefficients as one
        # already kept is mutated again (a few tries), so the population keeps exploring.
        key = fit.semantic_key(child)
        for _ in range(DEDUP_TRIES):
            if key not in seen:
                break
            mutate(child, pset, st.max_height)
            del child.fitness.values
            key = fit.semantic_key(child)
        seen.add(key)
    return offspring


def _clone(ind: MultiTree) -> MultiTree:
    out = MultiTree([type(t)(t) for t in ind])
    out.fitness.values = ind.fitness.values if ind.fitness.valid else ()
    out.cost = ind.cost
    return out

"""The automatic homogenizer: cost, time-scale search, GP recovery of Theorem 1, user models, errors."""

from __future__ import annotations

import json
import math
import random
import textwrap
from pathlib import Path

import numpy as np
import pytest
import sympy as sp
from deap import gp

from policies.cli import main as policies_main
from policies.homogenizer import (
    HomogeneityCost,
    HomogenizationProblem,
    SearchSettings,
    homogenize,
    load_problem,
    make_cases,
)
from policies.homogenizer.builtin import driver_load_problem, pendulum_problem
from policies.homogenizer.cost import FAILED_COST
from policies.homogenizer.search import search
from policies.homogenizer.symbolic import (
    normalized,
    parse_reference,
    pretty,
    ratio_function,
    tree_to_sympy,
)
from policies.homogenizer.trees import TreeEvaluator, make_pset, random_individual

# A user model the homogenizer has never seen: a controlled Duffing oscillator
# m x'' = -k x - k x^3 / a^2 + u, simulated unbatched by its own RK4 loop.
USER_MODEL = textwrap.dedent(
    """
    import numpy as np

    PARAMS = {"m": 1.0, "k": 4.0, "a": 0.5}
    GAINS = [[2.0, 1.5]]
    X0 = [1.0, 0.0]
    U_LIMIT = 2.0
    HORIZON_S = 5.0
    DT_S = 0.025
    VARY = ["k"]
    REFERENCE = {"c0": "k*a", "c1": "1/a", "c2": "sqrt(m/k)/a", "zeta": "sqrt(k/m)"}

    def _rhs(x, u, p):
        return np.array([x[1], (-p["k"] * x[0] - p["k"] * x[0] ** 3 / p["a"] ** 2 + u[0]) / p["m"]])

    def simulate(params, controller, t, x0):
        x = np.array(x0, dtype=float)
        out = [x]
        for h in np.diff(t):
            f = lambda y: _rhs(y, controller(y), params)
            k1 = f(x); k2 = f(x + 0.5 * h * k1); k3 = f(x + 0.5 * h * k2); k4 = f(x + h * k3)
            x = x + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
            out.append(x)
        return np.array(out)
    """
)


def _pendulum_exact(case_params: dict[str, float], nominal: dict[str, float]) -> list[float]:
    """Theorem 1 as ratios c(alpha)/c(alpha_bar): control m g l (g held), theta 1, rate sqrt(l/g)."""
    def c0(p: dict[str, float]) -> float:
        return p["m"] * p["l"] * p["g"]

    def c2(p: dict[str, float]) -> float:
        return math.sqrt(p["l"] / p["g"])

    return [c0(case_params) / c0(nominal), 1.0, c2(case_params) / c2(nominal)]


def test_cost_is_zero_for_the_analytic_transformation_and_large_without() -> None:
    problem = pendulum_problem()
    cases = make_cases(problem)
    cost = HomogeneityCost(problem, cases)
    exact = np.array([_pendulum_exact(dict(c.params), dict(problem.params)) for c in cases])
    found = cost.evaluate(exact, range(len(cases)))
    none = cost.evaluate(np.ones_like(exact), range(len(cases)))
    assert np.all(found.j_h < 2e-5), found.j_h
    assert np.all(none.j_h > 0.3), none.j_h
    # gamma* = 1 / zeta_ratio: sqrt(l / l_bar) for the length cases, 1 for the mass cases
    expected = np.array([math.sqrt(c.params["l"] / problem.params["l"]) for c in cases])
    np.testing.assert_allclose(found.gamma, expected, rtol=1e-5)


def test_gamma_search_finds_a_known_time_scale() -> None:
    """A black box whose response is x(t) = f(w t): the varied copy is the nominal one, w/w_bar faster."""

    def clock_model(params: dict[str, float], controller: object, t: np.ndarray) -> np.ndarray:
        s = params["w"] * t
        return np.stack([np.exp(-0.3 * s) * np.cos(s), np.exp(-0.3 * s) * np.sin(2.0 * s)], axis=1)

    problem = HomogenizationProblem(
        name="clock", simulate=clock_model, params={"w": 1.3}, gains=np.zeros((1, 2)),
        horizon_s=12.0, dt_s=0.02,
    )
    cases = make_cases(problem, factors=[0.55, 1.7])
    res = HomogeneityCost(problem, cases).evaluate(np.ones((2, 3)), [0, 1])
    np.testing.assert_allclose(res.gamma, [1 / 0.55, 1 / 1.7], rtol=1e-6)
    assert np.all(res.j_h < 1e-5)


def test_gp_recovers_theorem_1_from_a_fixed_seed() -> None:
    problem = pendulum_problem()
    report = homogenize(
        problem, np.random.default_rng(1), settings=SearchSettings(population=40, time_budget_s=60.0)
    )
    assert report.verified, report.checks
    assert report.max_j_h <= 1e-6
    names = list(problem.params)
    for slot in report.slots:
        assert slot.matches_reference, slot
        # normalized to 1 at m = 1, l = g it is Theorem 1 exactly
        assert sp.simplify(
            parse_reference(slot.normalized, names) - parse_reference(slot.reference or "", names)
        ) == 0, slot
    # the untransformed loop is far from homogeneous on the same cases
    assert min(c.j_h_identity for c in report.checks) > 0.3


def test_search_is_reproducible_from_its_seed() -> None:
    problem = pendulum_problem()
    cases = make_cases(problem, [["l"]])
    st = SearchSettings(population=20, max_generations=3)
    a = search(problem, cases, np.random.default_rng(7), st)
    b = search(problem, cases, np.random.default_rng(7), st)
    assert a.trees == b.trees and a.cost == b.cost and a.generations == b.generations


def test_trees_and_their_sympy_reading_agree() -> None:
    names = ["m", "l", "g"]
    pset = make_pset(names)
    evaluator = TreeEvaluator(pset, names)
    points = {"m": np.array([0.3, 2.0]), "l": np.array([9.81, 0.7]), "g": np.array([9.81, 3.0])}
    random.seed(3)
    for _ in range(40):
        ind = random_individual(pset, 1, 4)
        value = evaluator.values(ind, points)[0]
        expr = tree_to_sympy(str(ind[0]), names)
        np.testing.assert_allclose(ratio_function(expr, names)(points), value, rtol=1e-10)


def test_symbolic_forms() -> None:
    names = ["m", "l", "g"]
    e = tree_to_sympy("div(sqrt(l), sqrt(g))", names)
    assert pretty(e) == "sqrt(l/g)"
    assert pretty(tree_to_sympy("div(one, sqrt(mul(l, g)))", names)) == "1/sqrt(g*l)"
    nominal = {"m": 1.0, "l": 9.81, "g": 9.81}
    assert pretty(normalized(tree_to_sympy("mul(m, l)", names), nominal, ["g"])) == "l*m/g"
    assert isinstance(gp.PrimitiveTree.from_string("mul(m, l)", make_pset(names)), gp.PrimitiveTree)


def test_a_user_model_plugs_in_as_module_function(tmp_path: Path) -> None:
    path = tmp_path / "duffing.py"
    path.write_text(USER_MODEL)
    problem = load_problem(f"{path}:simulate")
    assert problem.params == {"m": 1.0, "k": 4.0, "a": 0.5} and problem.passes_x0
    report = homogenize(
        problem, np.random.default_rng(1), settings=SearchSettings(population=30, time_budget_s=60.0)
    )
    assert report.verified, report.checks
    assert all(s.matches_reference for s in report.slots), report.slots


def test_a_module_function_may_return_a_problem(tmp_path: Path) -> None:
    (tmp_path / "made.py").write_text(
        "from policies.homogenizer.builtin import driver_load_problem\n"
        "def make():\n    return driver_load_problem()\n"
    )
    problem = load_problem(f"{tmp_path / 'made.py'}:make")
    assert problem.name == driver_load_problem().name and problem.n_state == 4


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        ("bogus", "unknown problem"),
        ("no_such_module_xyz:simulate", "cannot import module"),
        ("policies.models:no_such_function", "has no attribute"),
        ("policies.models:", "malformed problem"),
        ("policies.models:G_M_S2", "neither a HomogenizationProblem nor callable"),
        ("policies.models:simulate", "must define PARAMS"),
    ],
)
def test_bad_problem_specs_give_clear_errors(spec: str, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        load_problem(spec)


def test_bad_parameters_give_clear_errors(tmp_path: Path) -> None:
    problem = pendulum_problem()
    with pytest.raises(ValueError, match=r"unknown parameter 'mu'; its parameters are m, l, g"):
        make_cases(problem, [["mu"]])
    with pytest.raises(ValueError, match="factors must be positive and != 1"):
        make_cases(problem, factors=[1.0])
    with pytest.raises(ValueError, match="parameter 'm' is in two groups"):
        homogenize(problem, np.random.default_rng(0), groups=[["m"], ["m", "l"]])
    bad = tmp_path / "bad.py"
    bad.write_text(USER_MODEL.replace('"m": 1.0', '"m": -1.0'))
    with pytest.raises(ValueError, match="parameter m must be positive"):
        load_problem(f"{bad}:simulate")
    no_x0 = tmp_path / "no_x0.py"
    no_x0.write_text(USER_MODEL.replace("X0 = [1.0, 0.0]", ""))
    with pytest.raises(ValueError, match="must define X0"):
        load_problem(f"{no_x0}:simulate")


def test_cli_reports_and_writes_json(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "h.json"
    rc = policies_main(["homogenize", "pendulum", "--vary", "m", "--quiet", "--population", "20",
                        "--json", str(out)])
    text = capsys.readouterr().out
    assert rc == 0
    assert "c0     m " in text and "verified" in text and "run time" in text
    doc = json.loads(out.read_text())
    assert doc["schema_version"] == 1 and doc["verified"] is True and doc["seed"] == 0
    assert doc["slots"][0]["expression"] == "m"
    assert doc["command"].startswith("policies homogenize pendulum --vary m --seed 0 --population 20")


def test_cli_bad_input_exits_2(capsys: pytest.CaptureFixture[str]) -> None:
    assert policies_main(["homogenize", "pendulum", "--vary", "q", "--quiet"]) == 2
    assert "unknown parameter 'q'" in capsys.readouterr().err
    assert policies_main(["homogenize", "nope:fn", "--quiet"]) == 2
    assert "cannot import module 'nope'" in capsys.readouterr().err


def _decay_model(params: dict[str, float], controller: object, t: np.ndarray) -> np.ndarray:
    """x(t) = exp(-k t) in two channels; refuses stiff cases (k > 3) and broken ones (k < 0.2)."""
    if params["k"] > 3.0:
        raise RuntimeError("too stiff for my solver")
    if params["k"] < 0.2:
        raise RuntimeError("nominal broken")
    e = np.exp(-params["k"] * t)
    return np.stack([e, 0.5 * e], axis=1)


def test_a_model_that_raises_on_a_candidate_counts_a_failure() -> None:
    problem = HomogenizationProblem(
        name="decay", simulate=_decay_model, params={"k": 1.5}, gains=np.zeros((1, 2)),
        horizon_s=4.0, dt_s=0.05,
    )
    cases = make_cases(problem, factors=[0.5, 2.5])  # k = 0.75 runs, k = 3.75 raises
    res = HomogeneityCost(problem, cases).evaluate(np.ones((2, 3)), [0, 1])
    assert res.n_failed == 1 and res.j_h[1] == FAILED_COST and res.j_h[0] < 1e-5
    assert res.gamma[0] == pytest.approx(2.0, rel=1e-6)


def test_a_model_that_raises_on_the_nominal_is_a_clear_error() -> None:
    problem = HomogenizationProblem(
        name="decay", simulate=_decay_model, params={"k": 0.1}, gains=np.zeros((1, 2)),
        horizon_s=4.0, dt_s=0.05,
    )
    with pytest.raises(ValueError, match="decay: simulate raised RuntimeError: nominal broken"):
        HomogeneityCost(problem, make_cases(problem))

"""The automatic homogenizer (paper, section "Algorithmic Homogenization").

Genetic programming (DEAP) over expression trees of the physical parameters
finds the coefficients of the homogenizing control ``u = c_0 u_bar(c_1 x_1,
.., c_n x_n)`` (equation ``u_scaled``) and the time scale ``tau = zeta t``,
from closed-loop simulations of a black-box model alone.

* :mod:`.problem`: the black-box interface and the experiment (cases, controller);
* :mod:`.builtin`: the pendulum ``eqab`` and driver-load ``eq:qq1``/``eq:qq2``;
* :mod:`.loader`: ``MODULE:FUNCTION`` user models;
* :mod:`.cost`: the homogeneity cost ``J_h`` with its time-scale search;
* :mod:`.trees`, :mod:`.search`: the GP representation and loop;
* :mod:`.symbolic`: sympy reading of the result;
* :mod:`.pipeline`: search, read, verify.
"""

from __future__ import annotations

import importlib
from typing import Any

# Exports load on first use (PEP 562), so ``policies --help`` does not import DEAP or sympy.
_EXPORTS: dict[str, str] = {
    "Case": "problem",
    "CostSettings": "cost",
    "HomogeneityCost": "cost",
    "HomogenizationProblem": "problem",
    "HomogenizeReport": "pipeline",
    "SearchResult": "search",
    "SearchSettings": "settings",
    "Termination": "search",
    "homogenize": "pipeline",
    "load_problem": "loader",
    "make_cases": "problem",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name not in _EXPORTS:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(f"{__name__}.{_EXPORTS[name]}"), name)

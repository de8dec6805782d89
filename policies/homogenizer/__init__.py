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

from policies.homogenizer.cost import CostSettings, HomogeneityCost
from policies.homogenizer.loader import load_problem
from policies.homogenizer.pipeline import HomogenizeReport, homogenize
from policies.homogenizer.problem import Case, HomogenizationProblem, make_cases
from policies.homogenizer.search import SearchResult, SearchSettings, Termination, search

__all__ = [
    "Case",
    "CostSettings",
    "HomogeneityCost",
    "HomogenizationProblem",
    "HomogenizeReport",
    "SearchResult",
    "SearchSettings",
    "Termination",
    "homogenize",
    "load_problem",
    "make_cases",
    "search",
]

"""What the automatic homogenizer searches on: a black-box closed-loop model and its parameters.

Section "Algorithmic Homogenization" of the paper: the model sits in a feedback
loop with an arbitrary static controller, one copy at the nominal parameters
and one with the parameter under investigation varied. The search sees the
model only through :class:`SimulateFn`, never its equations.

The static controller is ``u_bar(z) = -u_limit tanh(K z / u_limit)``: a
state-feedback gain ``K`` through a smooth saturation. The saturation makes the
map nonlinear on purpose, so the control scaling ``c_0`` and the state scalings
``c_i`` of equation ``u_scaled`` cannot trade against each other as they could
through a linear gain. The homogenizing control tried on the varied copy is
``u = r_0 u_bar(r_1 x_1, ..., r_n x_n)`` (equation ``u_scaled``) with the
ratios ``r_i = c_i(alpha) / c_i(alpha_bar)``, so the nominal loop is the
untransformed ``u_bar`` and constant factors of a candidate cancel.
"""

from __future__ import annotations

import inspect
import keyword
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]
Controller = Callable[[Array], Array]

RESERVED_NAMES = frozenset({"mul", "div", "sqrt", "one"})
"""Primitive and terminal names of the search; parameter names may not clash with them."""


class SimulateFn(Protocol):
    """``simulate(params, controller, t[, x0]) -> states``.

    Unbatched: ``params`` maps names to floats, ``controller(x)`` takes a state
    ``(n_state,)`` and returns the input ``(n_input,)``, ``x0`` (if the function
    accepts it) is ``(n_state,)`` and the result is the states at the instants
    ``t``, shape ``(len(t), n_state)``. Batched (``HomogenizationProblem.batched``):
    every parameter is an array ``(N,)``, the controller maps ``(N, n_state)`` to
    ``(N, n_input)``, ``x0`` is ``(N, n_state)`` and the result ``(len(t), N, n_state)``.
    """

    def __call__(
        self, params: Mapping[str, Any], controller: Controller, t: Array, /, *args: Any
    ) -> Array: ...


@dataclass(frozen=True)
class HomogenizationProblem:
    """A model to homogenize, with the controller and the experiment around it.

    Attributes
    ----------
    name: label used in reports.
    simulate: the black box, see :class:`SimulateFn`.
    params: nominal parameter values (positive floats), e.g. ``{"m": 1.0, "l": 9.81}``.
    gains: the static gain ``K`` of ``u_bar``, shape ``(n_input, n_state)``.
    u_limit: saturation level of ``u_bar``, in the model's input units.
    horizon_s: length of the nominal response compared, s.
    dt_s: sample period of the search's time grid, s (``simulate`` sub-steps inside).
    x0: nominal initial state ``(n_state,)``; the varied copy starts at ``x0 / r``.
        ``None`` if ``simulate`` picks its own initial state (then it must be one
        the transformation leaves unchanged, such as zero rates and positions).
    vary: default parameter groups; each group is scaled by one common factor.
    factors: multiplicative variations applied to each group, one case each.
    state_names: labels of the states, for reports.
    batched: ``simulate`` takes arrays of parameters and a batch of states.
    reference: a known analytic transformation to compare with, slot name to a
        sympy-readable expression (slots ``c0``, ``c1``.. ``cn``, ``zeta``).
    """

    name: str
    simulate: SimulateFn
    params: Mapping[str, float]
    gains: Array
    u_limit: float = 1.0
    horizon_s: float = 10.0
    dt_s: float = 0.05
    x0: Array | None = None
    vary: tuple[tuple[str, ...], ...] = ()
    factors: tuple[float, ...] = (0.5, 2.0)
    state_names: tuple[str, ...] = ()
    batched: bool = False
    reference: Mapping[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not self.params:
            raise ValueError(f"{self.name}: the problem declares no parameters")
        for key, value in self.params.items():
            if not isinstance(key, str) or not key.isidentifier() or keyword.iskeyword(key):
                raise ValueError(f"{self.name}: parameter name {key!r} is not a Python identifier")
            if key in RESERVED_NAMES:
                raise ValueError(f"{self.name}: parameter name {key!r} is reserved")
            v = float(value)
            if not math.isfinite(v) or v <= 0.0:
                raise ValueError(f"{self.name}: parameter {key} must be positive and finite, got {value!r}")
        gains = np.atleast_2d(np.asarray(self.gains, dtype=np.float64))
        if gains.ndim != 2 or not np.all(np.isfinite(gains)):
            raise ValueError(f"{self.name}: gains must be a finite (n_input, n_state) matrix")
        object.__setattr__(self, "gains", gains)
        if self.x0 is not None:
            x0 = np.asarray(self.x0, dtype=np.float64).reshape(-1)
            if x0.shape[0] != gains.shape[1] or not np.all(np.isfinite(x0)):
                raise ValueError(
                    f"{self.name}: x0 must hold {gains.shape[1]} finite values (one per state)"
                )
            object.__setattr__(self, "x0", x0)
        for label, v in (("u_limit", self.u_limit), ("horizon_s", self.horizon_s), ("dt_s", self.dt_s)):
            if not math.isfinite(float(v)) or float(v) <= 0.0:
                raise ValueError(f"{self.name}: {label} must be positive and finite, got {v!r}")
        if self.horizon_s / self.dt_s < 10:
            raise ValueError(f"{self.name}: the horizon must span at least 10 samples of dt_s")
        for f in self.factors:
            if not math.isfinite(float(f)) or float(f) <= 0.0 or float(f) == 1.0:
                raise ValueError(f"{self.name}: variation factors must be positive and != 1, got {f!r}")
        object.__setattr__(self, "vary", tuple(check_group(self, g) for g in self.vary))
        if not self.state_names:
            object.__setattr__(self, "state_names", tuple(f"x{i + 1}" for i in range(self.n_state)))
        elif len(self.state_names) != self.n_state:
            raise ValueError(f"{self.name}: {len(self.state_names)} state names for {self.n_state} states")

    @property
    def n_state(self) -> int:
        """Number of states fed to the controller."""
        return int(self.gains.shape[1])

    @property
    def n_input(self) -> int:
        """Number of control inputs."""
        return int(self.gains.shape[0])

    @property
    def slot_names(self) -> tuple[str, ...]:
        """The coefficients searched for: ``c0`` (control), ``c1..cn`` (states), ``zeta`` (time)."""
        return ("c0", *(f"c{i + 1}" for i in range(self.n_state)), "zeta")

    @property
    def passes_x0(self) -> bool:
        """Whether ``simulate`` receives the (scaled) initial state."""
        return self.x0 is not None

    def base_control(self, z: Array) -> Array:
        """``u_bar(z) = -u_limit tanh(K z / u_limit)``; z ``(..., n_state)`` -> ``(..., n_input)``."""
        return -self.u_limit * np.tanh((z @ self.gains.T) / self.u_limit)


def check_group(problem: HomogenizationProblem, group: Sequence[str]) -> tuple[str, ...]:
    """Validate a group of parameter names varied together; a clear error names the culprit."""
    names = tuple(str(n).strip() for n in group)
    if not names or any(not n for n in names):
        raise ValueError(f"{problem.name}: empty parameter name in --vary {','.join(names)!r}")
    for n in names:
        if n not in problem.params:
            known = ", ".join(problem.params)
            raise ValueError(f"{problem.name}: unknown parameter {n!r}; its parameters are {known}")
    if len(set(names)) != len(names):
        raise ValueError(f"{problem.name}: parameter repeated in --vary {','.join(names)!r}")
    return names


@dataclass(frozen=True, slots=True)
class Case:
    """One varied copy: ``params`` with the ``group`` scaled by ``factor``."""

    group: tuple[str, ...]
    factor: float
    params: Mapping[str, float]

    @property
    def label(self) -> str:
        """E.g. ``l x2.5`` or ``m,M x0.4``."""
        return f"{','.join(self.group)} x{self.factor:g}"


def make_cases(
    problem: HomogenizationProblem,
    groups: Sequence[Sequence[str]] | None = None,
    factors: Sequence[float] | None = None,
) -> tuple[Case, ...]:
    """All varied copies: every group (default ``problem.vary``, else each parameter) times every factor."""
    chosen = [check_group(problem, g) for g in groups] if groups else list(problem.vary)
    if not chosen:
        chosen = [(n,) for n in problem.params]
    fs = tuple(float(f) for f in (factors if factors else problem.factors))
    for f in fs:
        if not math.isfinite(f) or f <= 0.0 or f == 1.0:
            raise ValueError(f"variation factors must be positive and != 1, got {f!r}")
    cases = []
    for group in chosen:
        for f in fs:
            params = {k: float(v) * (f if k in group else 1.0) for k, v in problem.params.items()}
            cases.append(Case(group=group, factor=f, params=params))
    return tuple(cases)


def accepts_x0(fn: Callable[..., Any]) -> bool:
    """Whether a simulate function takes a fourth positional argument or an ``x0`` keyword."""
    try:
        sig = inspect.signature(fn)
    except (TypeError, ValueError):
        return False
    params = list(sig.parameters.values())
    if any(p.name == "x0" for p in params):
        return True
    if any(p.kind is inspect.Parameter.VAR_POSITIONAL for p in params):
        return True
    positional = [
        p for p in params
        if p.kind in (inspect.Parameter.POSITIONAL_ONLY, inspect.Parameter.POSITIONAL_OR_KEYWORD)
    ]
    return len(positional) >= 4

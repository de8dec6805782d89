"""Resolve ``pendulum``, ``driver-load`` or ``MODULE:FUNCTION`` to a :class:`HomogenizationProblem`.

A user's model plugs in two ways (``MODULE`` is a dotted module name, looked up
from the current directory too, or a path to a ``.py`` file):

1. ``FUNCTION`` is a :class:`HomogenizationProblem`, or a callable without
   arguments that returns one (full control over every field).
2. ``FUNCTION`` is the black box itself,
   ``simulate(params, controller, t)`` or ``simulate(params, controller, t, x0)``
   (see :class:`~policies.homogenizer.problem.SimulateFn`), and the module
   declares, in upper case::

       PARAMS = {"m": 1.0, "k": 4.0}     # required: nominal values, positive
       GAINS = [[2.0, 1.0]]              # required: K of u_bar, (n_input, n_state)
       X0 = [0.5, 0.0]                   # required if simulate takes x0
       U_LIMIT = 1.0                     # optional saturation of u_bar (default 1)
       HORIZON_S = 10.0; DT_S = 0.05     # optional time grid (defaults shown)
       VARY = ["m", "k"]                 # optional default groups ("m,M" varies both)
       FACTORS = [0.5, 2.0]              # optional variation factors
       STATE_NAMES = ["x", "x_dot"]      # optional
       BATCHED = False                   # optional: simulate takes arrays (see SimulateFn)
       REFERENCE = {"zeta": "sqrt(k/m)"} # optional known answer to compare with
"""

from __future__ import annotations

import importlib
import importlib.util
import inspect
import os
import sys
from collections.abc import Callable
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from policies.homogenizer.builtin import BUILTIN
from policies.homogenizer.problem import HomogenizationProblem, accepts_x0

_OPTIONAL: dict[str, str] = {
    "U_LIMIT": "u_limit",
    "HORIZON_S": "horizon_s",
    "DT_S": "dt_s",
    "FACTORS": "factors",
    "STATE_NAMES": "state_names",
    "BATCHED": "batched",
    "REFERENCE": "reference",
}


def load_problem(spec: str) -> HomogenizationProblem:
    """``pendulum``, ``driver-load`` or ``MODULE:FUNCTION``; ValueError with a clear message otherwise."""
    spec = spec.strip()
    if spec in BUILTIN:
        return BUILTIN[spec]()
    if ":" not in spec:
        known = ", ".join(BUILTIN)
        raise ValueError(f"unknown problem {spec!r}: expected one of {known} or MODULE:FUNCTION")
    module_name, _, attr = spec.rpartition(":")
    if not module_name or not attr.isidentifier():
        raise ValueError(f"malformed problem {spec!r}: expected MODULE:FUNCTION")
    module = _import(module_name)
    if not hasattr(module, attr):
        raise ValueError(f"module {module_name!r} has no attribute {attr!r}")
    target = getattr(module, attr)
    if isinstance(target, HomogenizationProblem):
        return target
    if not callable(target):
        raise ValueError(f"{spec}: {attr!r} is neither a HomogenizationProblem nor callable")
    if _takes_no_arguments(target):
        made = target()
        if not isinstance(made, HomogenizationProblem):
            raise ValueError(f"{spec}: {attr}() returned {type(made).__name__}, not a HomogenizationProblem")
        return made
    return _from_module_constants(spec, module, target)


def _import(module_name: str) -> ModuleType:
    try:
        if module_name.endswith(".py") or os.sep in module_name:
            path = Path(module_name)
            if not path.is_file():
                raise ValueError(f"no such model file {module_name!r}")
            mod_spec = importlib.util.spec_from_file_location(path.stem, path)
            if mod_spec is None or mod_spec.loader is None:
                raise ValueError(f"cannot load {module_name!r} as a Python module")
            module = importlib.util.module_from_spec(mod_spec)
            mod_spec.loader.exec_module(module)
            return module
        cwd = os.getcwd()
        added = cwd not in sys.path
        if added:
            sys.path.insert(0, cwd)
        try:
            return importlib.import_module(module_name)
        finally:
            if added:
                sys.path.remove(cwd)
    except ValueError:
        raise
    except ImportError as exc:
        raise ValueError(f"cannot import module {module_name!r}: {exc}") from exc
    except Exception as exc:  # the user's module failed while importing: say so, with its error
        raise ValueError(f"importing {module_name!r} failed: {type(exc).__name__}: {exc}") from exc


def _takes_no_arguments(fn: Callable[..., Any]) -> bool:
    try:
        sig = inspect.signature(fn)
    except (TypeError, ValueError):
        return False
    return all(
        p.default is not inspect.Parameter.empty
        or p.kind in (inspect.Parameter.VAR_POSITIONAL, inspect.Parameter.VAR_KEYWORD)
        for p in sig.parameters.values()
    )


def _from_module_constants(spec: str, module: ModuleType, simulate: Callable[..., Any]) -> HomogenizationProblem:
    for required in ("PARAMS", "GAINS"):
        if not hasattr(module, required):
            raise ValueError(f"{spec}: the module must define {required} (see policies.homogenizer.loader)")
    params = module.PARAMS
    if not isinstance(params, dict):
        raise ValueError(f"{spec}: PARAMS must be a dict of parameter names to nominal values")
    takes_x0 = accepts_x0(simulate)
    x0 = getattr(module, "X0", None)
    if takes_x0 and x0 is None:
        raise ValueError(f"{spec}: simulate takes x0, so the module must define X0 (the nominal initial state)")
    if not takes_x0 and x0 is not None:
        raise ValueError(f"{spec}: X0 is defined but simulate(params, controller, t) takes no x0")
    kwargs: dict[str, Any] = {}
    for const, field_name in _OPTIONAL.items():
        if hasattr(module, const):
            value = getattr(module, const)
            kwargs[field_name] = tuple(value) if field_name in ("factors", "state_names") else value
    vary = getattr(module, "VARY", ())
    try:
        return HomogenizationProblem(
            name=spec,
            simulate=simulate,
            params={str(k): float(v) for k, v in params.items()},
            gains=np.asarray(module.GAINS, dtype=np.float64),
            x0=None if x0 is None else np.asarray(x0, dtype=np.float64),
            vary=tuple(tuple(str(g).split(",")) if isinstance(g, str) else tuple(g) for g in vary),
            **kwargs,
        )
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{spec}: {exc}") from exc

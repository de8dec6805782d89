"""The two built-in problems: the pendulum ``eqab`` and the driver-load ``eq:qq1``/``eq:qq2``.

Both wrap :func:`policies.models.simulate` (continuous static feedback, RK4)
behind the black-box :class:`~policies.homogenizer.problem.SimulateFn`, batched
over parameter sets. The gains are arbitrary stabilizing ones (the paper: "performance
is not of concern in this identification routine"); the saturation of
``u_bar`` is active at the start of each response so the loop is nonlinear.

* ``pendulum``: parameters ``m`` (kg), ``l`` (m), ``g`` (m/s^2), nominal
  ``m = 1``, ``l = g = 9.81`` (Theorem 1); states ``[theta, theta']`` from
  ``theta = 1 rad`` at rest; torque input. Varied by default: ``m`` and ``l``
  (``g`` is a constant of nature; ``--vary g`` is allowed).
* ``driver-load``: parameters ``m`` (load, kg), ``mu = m/(M+m)``, ``l`` (m),
  ``g``; the drone mass is ``M = m (1 - mu) / mu``, so varying ``m`` at fixed
  ``mu`` scales both masses together and varying ``mu`` alone is the case
  Theorem 2 leaves open. States ``[theta, theta', x, x']`` from ``x = -0.75 m``,
  ``theta = 1 rad``; force input. Varied by default: ``l``, ``m``, ``g``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any, cast

import numpy as np

from policies.homogenizer.problem import Array, Controller, HomogenizationProblem
from policies.models import (
    G_M_S2,
    DriverLoadParams,
    PendulumParams,
    Rhs,
    driver_load_rhs,
    pendulum_rhs,
    simulate,
)

SUBSTEPS: int = 2
"""RK4 sub-steps per sample of the time grid the search passes in."""


def _uniform_dt(t: Array) -> float:
    t = np.asarray(t, dtype=np.float64)
    if t.ndim != 1 or t.shape[0] < 2 or t[0] != 0.0:
        raise ValueError("t must be a 1-D time grid starting at 0 with at least 2 samples")
    dt = np.diff(t)
    if not np.allclose(dt, dt[0], rtol=1e-9, atol=0.0) or dt[0] <= 0.0:
        raise ValueError("t must be uniformly spaced and increasing")
    return float(dt[0])


def _batch(params: Mapping[str, Any], x0: Array) -> tuple[dict[str, Array], Array]:
    x0 = np.atleast_2d(np.asarray(x0, dtype=np.float64))
    n = x0.shape[0]
    p = {k: np.broadcast_to(np.asarray(v, dtype=np.float64), (n,)).copy() for k, v in params.items()}
    return p, x0


def _run(rhs: Rhs[Any], model_params: Any, controller: Controller, t: Array, x0: Array) -> Array:
    dt = _uniform_dt(t)
    with np.errstate(over="ignore", invalid="ignore"):
        traj = simulate(rhs, x0, controller, dt, len(t) - 1, model_params, substeps=SUBSTEPS)
    return traj.x


def simulate_pendulum(
    params: Mapping[str, Any], controller: Controller, t: Array, x0: Array
) -> Array:
    """Batched black box over ``eqab``: params ``m, l, g`` (N,), x0 (N, 2) -> (len(t), N, 2)."""
    p, x = _batch(params, x0)
    # g varies per row here; the model's arithmetic broadcasts an (N,) array like a float.
    model = PendulumParams(m_kg=p["m"], l_m=p["l"], g_m_s2=cast(float, p["g"]))
    return _run(pendulum_rhs, model, controller, t, x)


def simulate_driver_load(
    params: Mapping[str, Any], controller: Controller, t: Array, x0: Array
) -> Array:
    """Batched black box over ``eq:qq1``/``eq:qq2``: params ``m, mu, l, g`` (N,), x0 (N, 4)."""
    p, x = _batch(params, x0)
    drone_kg = p["m"] * (1.0 - p["mu"]) / p["mu"]
    model = DriverLoadParams(M_kg=drone_kg, m_kg=p["m"], l_m=p["l"], g_m_s2=cast(float, p["g"]))
    return _run(driver_load_rhs, model, controller, t, x)


def pendulum_problem() -> HomogenizationProblem:
    """Theorem 1's set-up: nominal m = 1 kg, l = g."""
    return HomogenizationProblem(
        name="pendulum",
        simulate=simulate_pendulum,
        params={"m": 1.0, "l": G_M_S2, "g": G_M_S2},
        gains=np.array([[300.0, 100.0]]),
        u_limit=150.0,
        horizon_s=10.0,
        dt_s=0.05,
        x0=np.array([1.0, 0.0]),
        vary=(("m",), ("l",)),
        factors=(0.4, 2.5),
        state_names=("theta", "theta_dot"),
        batched=True,
        reference={"c0": "m*l/g", "c1": "1", "c2": "sqrt(l/g)", "zeta": "sqrt(g/l)"},
    )


def driver_load_problem() -> HomogenizationProblem:
    """Theorem 2's set-up: the repository's nominal drone (0.85 kg), load (0.062 kg), l = 0.5 m."""
    load_kg, drone_kg = 0.062, 0.85
    return HomogenizationProblem(
        name="driver-load",
        simulate=simulate_driver_load,
        params={"m": load_kg, "mu": load_kg / (load_kg + drone_kg), "l": 0.5, "g": G_M_S2},
        gains=np.array([[0.8, 0.26, 2.0, 2.1]]),
        u_limit=1.0,
        horizon_s=8.0,
        dt_s=0.02,
        x0=np.array([1.0, 0.0, -0.75, 0.0]),
        vary=(("l",), ("m",), ("g",)),
        factors=(0.4, 2.5),
        state_names=("theta", "theta_dot", "x", "x_dot"),
        batched=True,
        reference={
            "c0": "m*g",
            "c1": "1",
            "c2": "sqrt(l/g)",
            "c3": "1/l",
            "c4": "1/sqrt(l*g)",
            "zeta": "sqrt(g/l)",
        },
    )


BUILTIN: dict[str, Callable[[], HomogenizationProblem]] = {
    "pendulum": pendulum_problem,
    "driver-load": driver_load_problem,
}

"""Benchmark: RK4 steps per second of each model at batch sizes 1, 64 and 4096.

Prints one JSON object. One "step" is one RK4 step (four right-hand-side
evaluations) of one environment; ``env_steps_per_s`` = batch x calls / s.
Run: ``.venv/bin/python bench/models.py``.
"""

from __future__ import annotations

import json
import platform
import time

import numpy as np

from policies import models as M

BATCHES = (1, 64, 4096)


def _cases(n: int) -> dict[str, tuple[object, np.ndarray, np.ndarray, object]]:
    rng = np.random.default_rng(0)
    n0 = rng.normal(size=(n, 3)) * 0.2 + np.array([0.0, 0.0, 1.0])
    n0 /= np.linalg.norm(n0, axis=1, keepdims=True)
    x3 = np.concatenate([np.zeros((n, 6)), n0, np.zeros((n, 3))], axis=1)
    f3 = np.tile([0.0, 0.0, -0.912 * 9.81], (n, 1))
    return {
        "pendulum": (M.pendulum_rhs, rng.normal(size=(n, 2)), rng.normal(size=n), M.PendulumParams()),
        "driver_load": (M.driver_load_rhs, rng.normal(size=(n, 4)) * 0.3, rng.normal(size=n), M.DriverLoadParams()),
        "driver_load_accel": (M.driver_load_accel_rhs, rng.normal(size=(n, 4)) * 0.3, rng.normal(size=n), M.DriverLoadParams()),
        "slung_load_3d": (M.slung_load_rhs, x3, f3, M.SlungLoadParams()),
        "slung_load_3d_lag": (
            M.slung_load_rhs,
            np.concatenate([x3, f3], axis=1),
            f3,
            M.SlungLoadParams(attitude_lag_s=0.05),
        ),
    }


def _rate(rhs, x, u, p, min_time_s: float = 0.3) -> float:
    calls = 0
    t0 = time.perf_counter()
    while True:
        for _ in range(20):
            x = M.rk4_step(rhs, x, u, 0.001, p)
        calls += 20
        dt = time.perf_counter() - t0
        if dt >= min_time_s:
            return calls / dt


def main() -> None:
    out: dict[str, object] = {
        "bench": "models",
        "unit": "env RK4 steps per second (batch x calls / s)",
        "python": platform.python_version(),
        "numpy": np.__version__,
        "results": {},
    }
    results: dict[str, dict[str, float]] = {}
    for n in BATCHES:
        for name, (rhs, x, u, p) in _cases(n).items():
            calls_per_s = _rate(rhs, x, u, p)
            results.setdefault(name, {})[f"batch_{n}"] = round(calls_per_s * n, 1)
    out["results"] = results
    print(json.dumps(out))


if __name__ == "__main__":
    main()

"""Homogeneity cost ``J_h = min_gamma |y1(t) - y2(gamma t)|`` of a candidate transformation.

Section "Algorithmic Homogenization". ``y1`` is the nominal closed loop's state
response over ``[0, horizon]``; ``y2`` is the varied copy under the
homogenizing control ``u = r_0 u_bar(r (.) x)`` (equation ``u_scaled``),
started at ``x0 / r`` and read through the same state scalings, ``y2 = r (.) x``:
the transformed states ``z`` (the amplitude scale kappa of ``eq_defi`` is carried
state by state by the ``c_i``).

The norm: a relative RMS, each state channel divided by the RMS of its nominal
response, ``e(gamma) = sqrt(mean_{t, j} ((y1_j(t) - y2_j(gamma t)) / s_j)^2)``;
``J_h = 0`` is exact homogeneity and ``y2 = 0`` would give 1.
The time scale: ``y2(gamma t)`` is read off the varied copy, simulated over
``gamma_max * horizon`` on the same uniform grid, by local 4-point cubic
(Lagrange) interpolation, whose O(dt^4) error matches RK4's; ``e`` is evaluated on a coarse log-spaced grid of gamma
(vectorized over every candidate at once) and the best grid cell is refined by
a bounded scalar search (``scipy.optimize.minimize_scalar``, method "bounded")
in ``log gamma``. For an exact transformation ``gamma* = 1 / zeta_ratio``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize_scalar

from policies.homogenizer.problem import Array, Case, HomogenizationProblem

FAILED_COST: float = 1.0e3
"""Cost of a varied copy whose simulation failed or left the finite numbers."""

GRID_STRIDE: int = 4
"""The coarse gamma grid compares every 4th sample; the refinement compares them all."""


@dataclass(frozen=True, slots=True)
class CostSettings:
    """Where and how finely the time scale gamma is searched."""

    gamma_min: float = 1.0 / 3.0
    gamma_max: float = 3.0
    n_gamma_grid: int = 29
    """Log-spaced coarse grid points over [gamma_min, gamma_max]."""
    log_gamma_tol: float = 1e-10
    """Absolute tolerance of the bounded search, in log gamma."""
    refine_below: float = 0.5
    """Rows whose coarse cost is above this are not refined (they are far off anyway)."""

    def __post_init__(self) -> None:
        if not (0.0 < self.gamma_min < 1.0 < self.gamma_max) or not math.isfinite(self.gamma_max):
            raise ValueError("gamma bounds must satisfy 0 < gamma_min < 1 < gamma_max < inf")
        if self.n_gamma_grid < 5:
            raise ValueError("n_gamma_grid must be >= 5")


@dataclass(frozen=True, slots=True)
class CostResult:
    """Per evaluated row: ``j_h`` (K,) relative cost, ``gamma`` (K,) best time scale."""

    j_h: Array
    gamma: Array
    n_failed: int


class HomogeneityCost:
    """The nominal response of a problem and the cost of candidate ratio vectors on its cases.

    A ratio row is ``[r_0, r_1, .., r_n]`` (control then states); the time-scale
    coefficient is not needed here, the cost searches gamma itself.
    """

    def __init__(
        self,
        problem: HomogenizationProblem,
        cases: Sequence[Case],
        settings: CostSettings | None = None,
        dt_s: float | None = None,
    ) -> None:
        self.problem = problem
        self.cases = tuple(cases)
        self.settings = settings or CostSettings()
        dt = float(dt_s if dt_s is not None else problem.dt_s)
        n = round(problem.horizon_s / dt)
        self.t = np.arange(n + 1, dtype=np.float64) * dt
        n_var = math.ceil(n * self.settings.gamma_max) + 1
        self.t_var = np.arange(n_var + 1, dtype=np.float64) * dt
        self.n_simulated = 0
        ones = np.ones((1, problem.n_state + 1))
        nominal = self._simulate_rows(ones, [dict(problem.params)], self.t, tolerate_errors=False)
        if not np.all(np.isfinite(nominal)):
            raise ValueError(f"{problem.name}: the nominal closed loop does not simulate to finite states")
        self.y_nominal = nominal[:, 0, :]
        rms = np.sqrt(np.mean(self.y_nominal**2, axis=0))
        if float(rms.max()) <= 0.0:
            raise ValueError(f"{problem.name}: the nominal response is identically zero (no excitation)")
        # A channel that never moves is compared in the units of the largest one.
        self.scale = np.where(rms > 1e-9 * rms.max(), rms, rms.max())
        log_lo, log_hi = math.log(self.settings.gamma_min), math.log(self.settings.gamma_max)
        self.log_gamma_grid = np.linspace(log_lo, log_hi, self.settings.n_gamma_grid)

    # ------------------------------------------------------------------ simulation

    def _simulate_rows(
        self, ratios: Array, params: Sequence[dict[str, float]], t: Array, tolerate_errors: bool = True
    ) -> Array:
        """States ``(len(t), K, n)`` of K closed loops; row k uses ratios[k] and params[k].

        An unbatched model that raises on a candidate gives NaN states for that row
        (counted as a failure by :meth:`evaluate`) unless ``tolerate_errors`` is False.
        """
        p = self.problem
        k_rows, n = ratios.shape[0], p.n_state
        r0 = ratios[:, 0]
        rs = ratios[:, 1 : n + 1]
        x0 = None if p.x0 is None else p.x0[None, :] / rs
        self.n_simulated += k_rows
        if p.batched:
            batch = {name: np.array([q[name] for q in params]) for name in p.params}

            def control(x: Array) -> Array:
                return r0[:, None] * p.base_control(rs * x)

            args = (batch, control, t) if x0 is None else (batch, control, t, x0)
            try:
                out = np.asarray(p.simulate(*args), dtype=np.float64)
            except Exception as exc:  # report the model's own error with the problem's name
                raise ValueError(f"{p.name}: simulate raised {type(exc).__name__}: {exc}") from exc
            expected = (t.shape[0], k_rows, n)
            if out.shape != expected:
                raise ValueError(f"{p.name}: simulate returned shape {out.shape}, expected {expected}")
            return out
        out = np.full((t.shape[0], k_rows, n), np.nan)
        for k in range(k_rows):
            out[:, k, :] = self._simulate_one(
                r0[k], rs[k], params[k], None if x0 is None else x0[k], t, tolerate_errors
            )
        return out

    def _simulate_one(
        self, r0: float, rs: Array, params: dict[str, float], x0: Array | None, t: Array,
        tolerate_errors: bool,
    ) -> Array:
        p = self.problem

        def control(x: Array) -> Array:
            return np.asarray(r0 * p.base_control(rs * np.asarray(x, dtype=np.float64)))

        try:
            with np.errstate(all="ignore"):
                args = (params, control, t) if x0 is None else (params, control, t, x0)
                out = np.asarray(p.simulate(*args), dtype=np.float64)
        except Exception as exc:  # a user's model may refuse a wild candidate: that row fails
            if not tolerate_errors:
                raise ValueError(f"{p.name}: simulate raised {type(exc).__name__}: {exc}") from exc
            return np.full((t.shape[0], p.n_state), np.nan)
        if out.shape != (t.shape[0], p.n_state):
            raise ValueError(
                f"{p.name}: simulate returned shape {out.shape}, expected {(t.shape[0], p.n_state)}"
            )
        return out

    # ------------------------------------------------------------------ cost

    def _interp(self, y2: Array, gamma: float, stride: int = 1) -> Array:
        """``y2(gamma t)`` at ``t[::stride]`` for y2 (Tv+1, K, n) on ``t_var``, 4-point cubic Lagrange."""
        s = gamma * self.t[::stride] / self.t_var[1]
        i = np.clip(np.floor(s).astype(np.int64), 1, self.t_var.shape[0] - 3)
        u = (s - i)[:, None, None]
        w_m1 = -u * (u - 1.0) * (u - 2.0) / 6.0
        w_0 = (u + 1.0) * (u - 1.0) * (u - 2.0) / 2.0
        w_1 = -(u + 1.0) * u * (u - 2.0) / 2.0
        w_2 = (u + 1.0) * u * (u - 1.0) / 6.0
        out: Array = w_m1 * y2[i - 1] + w_0 * y2[i] + w_1 * y2[i + 1] + w_2 * y2[i + 2]
        return out

    def _errors(self, y2: Array, stride: int = 1) -> Array:
        """Relative RMS error against the nominal at ``t[::stride]``; y2 (T', K, n) -> (K,)."""
        d = (self.y_nominal[::stride, None, :] - y2) / self.scale
        err: Array = np.sqrt(np.mean(d * d, axis=(0, 2)))
        return err

    def evaluate(self, ratios: Array, case_index: Sequence[int]) -> CostResult:
        """``J_h`` and ``gamma*`` for ratio rows ``(K, n + 1)`` on the cases ``case_index`` (K,)."""
        ratios = np.atleast_2d(np.asarray(ratios, dtype=np.float64))
        idx = np.asarray(case_index, dtype=np.int64)
        k_rows = ratios.shape[0]
        j_h = np.full(k_rows, FAILED_COST)
        gamma = np.ones(k_rows)
        ok = np.all(np.isfinite(ratios), axis=1) & np.all(ratios > 0.0, axis=1)
        if not np.any(ok):
            return CostResult(j_h, gamma, int(k_rows))
        rows = np.flatnonzero(ok)
        n = self.problem.n_state
        params = [dict(self.cases[i].params) for i in idx[rows]]
        x = self._simulate_rows(ratios[rows], params, self.t_var)
        y2 = x * ratios[rows, None, 1 : n + 1].transpose(1, 0, 2)
        finite = np.all(np.isfinite(y2), axis=(0, 2)) & (np.max(np.abs(y2), axis=(0, 2)) < 1e12)
        good = rows[finite]
        n_failed = int(k_rows - good.shape[0])
        if good.shape[0] == 0:
            return CostResult(j_h, gamma, n_failed)
        y2 = y2[:, finite, :]
        grid = np.empty((self.log_gamma_grid.shape[0], good.shape[0]))
        for g, log_g in enumerate(self.log_gamma_grid):
            grid[g] = self._errors(self._interp(y2, math.exp(log_g), GRID_STRIDE), GRID_STRIDE)
        best = np.argmin(grid, axis=0)
        j_h[good] = grid[best, np.arange(good.shape[0])]
        gamma[good] = np.exp(self.log_gamma_grid[best])
        last = self.log_gamma_grid.shape[0] - 1
        for col, row in enumerate(good):
            if j_h[row] > self.settings.refine_below:
                continue
            lo = self.log_gamma_grid[max(best[col] - 1, 0)]
            hi = self.log_gamma_grid[min(best[col] + 1, last)]
            one = y2[:, col : col + 1, :]

            def err(log_g: float, one: Array = one) -> float:
                d = (self.y_nominal - self._interp(one, math.exp(log_g))[:, 0, :]) / self.scale
                return float(np.sqrt(np.mean(d * d)))

            res = minimize_scalar(
                err, bounds=(lo, hi), method="bounded", options={"xatol": self.settings.log_gamma_tol}
            )
            if float(res.fun) < j_h[row]:
                j_h[row] = float(res.fun)
                gamma[row] = math.exp(float(res.x))
        return CostResult(j_h, gamma, n_failed)

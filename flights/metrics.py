"""Trial and campaign metrics: the load's first-swing closest approach, success, 3-D RMSE.

Pure functions over recorded time series (NED, metres, seconds).

* The *forward swing angle* ``phi`` is the load's angle ahead of the drone
  along the swing axis (``phi = -theta`` in the driver-load convention of
  :mod:`policies.models`).
* The *first swing* runs from the start of the swing phase to the first
  forward peak of ``phi`` that exceeds half the target angle, plus a quarter
  of the pendulum's period ``(pi/2) sqrt(l/g)`` so that a peak that arrives a
  little late still counts; if no such peak arrives the window is the whole
  recorded swing phase.
* A trial succeeds when the load's closest approach to the target in that
  window is within the tolerance. The campaign's 3-D RMSE is
  ``sqrt(mean_i e_i^2)`` over the trials' closest-approach distances ``e_i``
  (the paper's 96 % / 0.0253 m are these two numbers over 25 trials).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]
G = 9.81


def forward_swing_angle(drone_pos_ned_m: Array, load_pos_ned_m: Array, axis_ne: Array) -> Array:
    """``phi`` (T,) in rad: the load's angle ahead of the drone along the horizontal ``axis_ne``."""
    rel = np.asarray(load_pos_ned_m) - np.asarray(drone_pos_ned_m)
    ax = np.asarray(axis_ne, dtype=np.float64)[:2]
    ax = ax / np.linalg.norm(ax)
    along = rel[:, 0] * ax[0] + rel[:, 1] * ax[1]
    return np.asarray(np.arctan2(along, rel[:, 2]), dtype=np.float64)


@dataclass(frozen=True, slots=True)
class FirstSwing:
    """The first swing of one trial."""

    error_m: float
    """Closest approach of the load to the target, 3-D distance."""
    t_closest_s: float
    """When it happened (trial time)."""
    peak_angle_rad: float
    """Largest forward swing angle in the window."""
    window_s: tuple[float, float]
    """The first-swing window."""


def first_swing(
    t_s: Array,
    drone_pos_ned_m: Array,
    load_pos_ned_m: Array,
    target_ned_m: Array,
    axis_ne: Array,
    t_swing_start_s: float,
    t_swing_end_s: float,
    cable_m: float,
    target_angle_rad: float,
) -> FirstSwing:
    """Closest approach during the first swing (see the module docstring for the window)."""
    t = np.asarray(t_s, dtype=np.float64)
    in_swing = (t >= t_swing_start_s) & (t <= t_swing_end_s)
    if not np.any(in_swing):
        raise ValueError("no samples in the swing phase")
    idx = np.flatnonzero(in_swing)
    phi = forward_swing_angle(drone_pos_ned_m[idx], load_pos_ned_m[idx], axis_ne)
    t_end = t_swing_end_s
    peaks = np.flatnonzero((phi[1:-1] >= phi[:-2]) & (phi[1:-1] > phi[2:]) & (phi[1:-1] > 0.5 * target_angle_rad)) + 1
    if peaks.size:
        t_end = min(t_swing_end_s, float(t[idx[peaks[0]]]) + 0.5 * math.pi * math.sqrt(cable_m / G))
    win = idx[t[idx] <= t_end]
    d = np.linalg.norm(np.asarray(load_pos_ned_m)[win] - np.asarray(target_ned_m)[None, :], axis=1)
    k = int(np.argmin(d))
    phi_win = phi[: win.size]
    return FirstSwing(
        error_m=float(d[k]),
        t_closest_s=float(t[win[k]]),
        peak_angle_rad=float(np.max(phi_win)),
        window_s=(float(t[win[0]]), float(t[win[-1]])),
    )


@dataclass(frozen=True, slots=True)
class Summary:
    """Success rate and error statistics over a set of trials."""

    n: int
    successes: int
    rmse_m: float
    mean_m: float
    max_m: float

    @property
    def success_rate(self) -> float:
        """Fraction of trials within tolerance."""
        return self.successes / self.n if self.n else 0.0


def summarize(
    errors_m: Sequence[float] | Array, tolerance_m: float, successes: Sequence[bool] | None = None
) -> Summary:
    """Success count and 3-D RMSE of closest-approach errors (NaN counts as a failure).

    ``successes`` (one flag per trial) overrides the tolerance test, e.g. for trials whose
    load came close but whose mission did not end as planned.
    """
    e = np.asarray(list(errors_m), dtype=np.float64)
    if e.size == 0:
        return Summary(0, 0, math.nan, math.nan, math.nan)
    finite = np.isfinite(e)
    if successes is None:
        ok = int(np.sum(finite & (e <= tolerance_m)))
    else:
        flags = list(successes)
        if len(flags) != e.size:
            raise ValueError(f"{len(flags)} success flags for {e.size} errors")
        ok = sum(bool(f) for f in flags)
    if not np.all(finite):
        return Summary(int(e.size), ok, math.inf, math.inf, math.inf)
    return Summary(
        n=int(e.size),
        successes=ok,
        rmse_m=float(np.sqrt(np.mean(e**2))),
        mean_m=float(np.mean(e)),
        max_m=float(np.max(e)),
    )


def group_by(
    keys: Iterable[float],
    errors_m: Iterable[float],
    tolerance_m: float,
    successes: Iterable[bool] | None = None,
) -> dict[float, Summary]:
    """Summaries per key (e.g. per cable length), keys in ascending order."""
    errs = list(errors_m)
    flags = list(successes) if successes is not None else [None] * len(errs)
    groups: dict[float, tuple[list[float], list[bool | None]]] = {}
    for k, e, f in zip(keys, errs, flags, strict=True):
        g = groups.setdefault(float(k), ([], []))
        g[0].append(float(e))
        g[1].append(f)
    return {
        k: summarize(v, tolerance_m, None if successes is None else [bool(f) for f in fl])
        for k, (v, fl) in sorted(groups.items())
    }


def target_point(
    start_ned_m: Array, axis_ne: Array, cable_m: float, step_nd: float, angle_rad: float
) -> Array:
    """Target of the first swing: ``start + l (D + sin a) axis + l cos a e_down``.

    The homogeneity fixes where the load's first-swing peak lands in units of
    l, so the start point of a trial is the target minus this offset.
    """
    ax = np.zeros(3)
    ax[:2] = np.asarray(axis_ne, dtype=np.float64)[:2]
    ax /= np.linalg.norm(ax)
    off = cable_m * (step_nd + math.sin(angle_rad)) * ax
    off[2] += cable_m * math.cos(angle_rad)
    return np.asarray(start_ned_m, dtype=np.float64) + off

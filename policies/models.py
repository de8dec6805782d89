"""Dynamics models of the paper, batched numpy, fixed-step RK4.

Every model is a pure right-hand side ``rhs(x, u, params) -> dx/dt`` over a
batch of states of shape ``(N, n_state)`` and inputs of shape ``(N, n_input)``
(or ``(N,)`` for a scalar input), SI units throughout. ``rk4_step`` integrates
any of them with sub-steps; ``simulate`` closes a loop around a static or
sampled (zero-order-hold) controller.

Models
------
* Pendulum, equation ``eqab``: ``x = [theta, theta_dot]``, theta = 0 upright,
  torque input ``u`` (N m): ``theta'' = g/l sin(theta) + u / (m l^2)``.
* Driver-load, equations ``eq:qq1`` / ``eq:qq2``: ``x = [theta, theta_dot,
  x, x_dot]`` (the paper's x1..x4), horizontal force ``F`` (N) on the drone.
  Sign convention of those equations: the load sits at ``(x - l sin theta)``
  horizontally and ``l cos theta`` below the drone, so theta > 0 is the load
  *behind* the drone (it lags when the drone accelerates forward) and a load
  swinging ahead of the drone has theta < 0.
* Driver-load with the drone's acceleration as input (DESIGN.md, last row of
  the homogeneity table): ``x'' = a``, ``theta'' = (cos theta a - g sin theta)/l``.
* 3-D quadrotor with a slung load: point-mass drone (mass M) and point-mass
  load (mass m) on a rigid massless cable of length l. World frame local NED
  (z down, gravity ``+g e_z``). State ``[p(3), v(3), n(3), n_dot(3)]`` with
  ``p`` the drone position, ``n`` the unit vector from the drone to the load
  (hanging: ``n = e_z``). Input: the rotor thrust vector ``f`` (N, NED). With
  ``attitude_lag_s > 0`` the state carries three more entries, the thrust
  actually produced, which follows the command as a first-order lag standing
  for the autopilot's attitude loop; a transport delay on the command is a
  :class:`DelayLine` in front of the model. Equations (derived from the two
  Newton laws and the cable constraint ``|n| = 1``)::

      T     = m (M l |n'|^2 - f.n) / (M + m)        cable tension
      p''   = (f + T n) / M + g e_z
      n''   = -(I - n n^T) f / (M l) - |n'|^2 n

  Restricted to the x-z plane, with ``n = (-sin theta, 0, cos theta)`` and the
  vertical thrust that holds altitude (:func:`altitude_hold_thrust`), this is
  exactly the driver-load of ``eq:qq1`` / ``eq:qq2``.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol, TypeVar

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]
ParamT = TypeVar("ParamT", contravariant=True)

G_M_S2: float = 9.81
"""Gravitational acceleration used throughout (the paper's nominal l = g = 9.81 m)."""


class Rhs(Protocol[ParamT]):
    """Right-hand side of an ODE over a batch: ``dx/dt = rhs(x, u, params)``."""

    def __call__(self, x: Array, u: Array, params: ParamT, /) -> Array: ...


Control = Array | Callable[[Array], Array]
"""An input held over a step (array) or a state feedback evaluated at every RK4 stage."""


# --------------------------------------------------------------------------- pendulum


@dataclass(frozen=True, slots=True)
class PendulumParams:
    """Parameters of the pendulum ``eqab``; each field a float or an array of shape (N,)."""

    m_kg: float | Array = 1.0
    l_m: float | Array = G_M_S2
    g_m_s2: float = G_M_S2


def pendulum_rhs(x: Array, u: Array, p: PendulumParams) -> Array:
    """Equation ``eqab``: ``theta'' = g/l sin(theta) + u/(m l^2)``; x (N, 2), u (N,) in N m."""
    u = np.reshape(u, (x.shape[0],))
    dx = np.empty_like(x)
    dx[:, 0] = x[:, 1]
    dx[:, 1] = p.g_m_s2 / p.l_m * np.sin(x[:, 0]) + u / (p.m_kg * p.l_m**2)
    return dx


# --------------------------------------------------------------------------- driver-load


@dataclass(frozen=True, slots=True)
class DriverLoadParams:
    """Drone (``M_kg``) and load (``m_kg``) masses and the cable length; floats or (N,) arrays."""

    M_kg: float | Array = 0.85
    m_kg: float | Array = 0.062
    l_m: float | Array = 0.5
    g_m_s2: float = G_M_S2

    @property
    def mass_ratio(self) -> float | Array:
        """``mu = m / (M + m)``, the one parameter Theorem 2 leaves in the normalized dynamics."""
        return self.m_kg / (self.M_kg + self.m_kg)


def driver_load_rhs(x: Array, u: Array, p: DriverLoadParams) -> Array:
    """Equations ``eq:qq1`` and ``eq:qq2`` solved for the accelerations.

    ``x = [theta, theta_dot, x, x_dot]`` (N, 4), ``u = F`` (N,) in N. Solving the
    2x2 linear system gives ``x'' = (F - m l sin(theta) theta'^2 - m g sin cos) /
    (M + m sin^2 theta)`` and ``theta'' = (cos theta x'' - g sin theta) / l``.
    """
    force = np.reshape(u, (x.shape[0],))
    th, thd = x[:, 0], x[:, 1]
    s, c = np.sin(th), np.cos(th)
    xdd = (force - p.m_kg * p.l_m * s * thd**2 - p.m_kg * p.g_m_s2 * s * c) / (
        p.M_kg + p.m_kg * s**2
    )
    dx = np.empty_like(x)
    dx[:, 0] = thd
    dx[:, 1] = (c * xdd - p.g_m_s2 * s) / p.l_m
    dx[:, 2] = x[:, 3]
    dx[:, 3] = xdd
    return dx


def driver_load_accel_rhs(x: Array, u: Array, p: DriverLoadParams) -> Array:
    """Driver-load with the drone's acceleration ``a`` (N,) in m/s^2 as the input.

    ``eq:qq2`` alone: ``theta'' = (cos theta a - g sin theta) / l``, ``x'' = a``;
    the masses drop out (the autopilot's position loop supplies the tension).
    """
    a = np.reshape(u, (x.shape[0],))
    th = x[:, 0]
    dx = np.empty_like(x)
    dx[:, 0] = x[:, 1]
    dx[:, 1] = (np.cos(th) * a - p.g_m_s2 * np.sin(th)) / p.l_m
    dx[:, 2] = x[:, 3]
    dx[:, 3] = a
    return dx


# --------------------------------------------------------------------------- 3-D slung load


@dataclass(frozen=True, slots=True)
class SlungLoadParams:
    """3-D quadrotor with a slung load. ``attitude_lag_s`` > 0 adds the thrust-lag state."""

    M_kg: float | Array = 0.85
    m_kg: float | Array = 0.062
    l_m: float | Array = 0.5
    g_m_s2: float = G_M_S2
    attitude_lag_s: float = 0.0

    @property
    def mass_ratio(self) -> float | Array:
        """``mu = m / (M + m)``."""
        return self.m_kg / (self.M_kg + self.m_kg)

    @property
    def n_state(self) -> int:
        """12 without the attitude lag, 15 with it."""
        return 15 if self.attitude_lag_s > 0.0 else 12


def _col(v: float | Array) -> float | Array:
    """Turn an (N,) parameter array into (N, 1) so that it broadcasts over xyz."""
    return v[:, None] if isinstance(v, np.ndarray) and v.ndim == 1 else v


def slung_load_rhs(x: Array, u: Array, p: SlungLoadParams) -> Array:
    """3-D drone + slung load, thrust-vector input ``u = f`` (N, 3) in N, NED.

    See the module docstring for the equations. With the attitude lag, the
    produced thrust ``x[:, 12:15]`` obeys ``f' = (u - f) / attitude_lag_s``.
    """
    M, m, l = _col(p.M_kg), _col(p.m_kg), _col(p.l_m)
    g = p.g_m_s2
    cmd = np.reshape(u, (x.shape[0], 3))
    f = x[:, 12:15] if p.attitude_lag_s > 0.0 else cmd
    v, n, nd = x[:, 3:6], x[:, 6:9], x[:, 9:12]
    nd2 = np.sum(nd * nd, axis=1, keepdims=True)
    fn = np.sum(f * n, axis=1, keepdims=True)
    tension = m * (M * l * nd2 - fn) / (M + m)
    dx = np.empty_like(x)
    dx[:, 0:3] = v
    dx[:, 3:6] = (f + tension * n) / M
    dx[:, 5] += g
    dx[:, 6:9] = nd
    dx[:, 9:12] = -(f - fn * n) / (M * l) - nd2 * n
    if p.attitude_lag_s > 0.0:
        dx[:, 12:15] = (cmd - f) / p.attitude_lag_s
    return dx


def slung_load_accel_rhs(x: Array, u: Array, p: SlungLoadParams) -> Array:
    """3-D slung load with the drone's acceleration ``a`` (N, 3) in m/s^2, NED, as input.

    ``n'' = -(I - n n^T)(a - g e_z) / l - |n'|^2 n``; no mass appears. With the
    attitude lag the produced acceleration ``x[:, 12:15]`` lags the command.
    """
    l = _col(p.l_m)
    cmd = np.reshape(u, (x.shape[0], 3))
    a = x[:, 12:15] if p.attitude_lag_s > 0.0 else cmd
    n, nd = x[:, 6:9], x[:, 9:12]
    nd2 = np.sum(nd * nd, axis=1, keepdims=True)
    spec = a.copy()
    spec[:, 2] -= p.g_m_s2
    sn = np.sum(spec * n, axis=1, keepdims=True)
    dx = np.empty_like(x)
    dx[:, 0:3] = x[:, 3:6]
    dx[:, 3:6] = a
    dx[:, 6:9] = nd
    dx[:, 9:12] = -(spec - sn * n) / l - nd2 * n
    if p.attitude_lag_s > 0.0:
        dx[:, 12:15] = (cmd - a) / p.attitude_lag_s
    return dx


def slung_load_state(
    pos_ned_m: Array,
    vel_ned_m_s: Array,
    cable_dir: Array,
    cable_dir_rate: Array,
    thrust_n: Array | None = None,
) -> Array:
    """Stack the parts of a 3-D state into (N, 12), or (N, 15) with a produced thrust."""
    parts = [pos_ned_m, vel_ned_m_s, cable_dir, cable_dir_rate]
    if thrust_n is not None:
        parts.append(thrust_n)
    return np.concatenate([np.atleast_2d(np.asarray(q, dtype=np.float64)) for q in parts], axis=1)


def project_cable(x: Array) -> Array:
    """Return x with ``n`` renormalized and ``n'`` made orthogonal to it (removes RK4 drift)."""
    out = x.copy()
    n = out[:, 6:9]
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    nd = out[:, 9:12]
    nd -= np.sum(nd * n, axis=1, keepdims=True) * n
    return out


def planar_to_slung_state(x_planar: Array, n_state: int = 12) -> Array:
    """Map driver-load states ``[theta, theta', x, x']`` to 3-D states in the x-z plane."""
    th, thd = x_planar[:, 0], x_planar[:, 1]
    out = np.zeros((x_planar.shape[0], n_state))
    out[:, 0] = x_planar[:, 2]
    out[:, 3] = x_planar[:, 3]
    out[:, 6] = -np.sin(th)
    out[:, 8] = np.cos(th)
    out[:, 9] = -np.cos(th) * thd
    out[:, 11] = -np.sin(th) * thd
    return out


def slung_to_planar_state(x3: Array) -> Array:
    """Inverse of :func:`planar_to_slung_state` for states in the x-z plane."""
    n, nd = x3[:, 6:9], x3[:, 9:12]
    th = np.arctan2(-n[:, 0], n[:, 2])
    # theta' from n' = (-cos th, 0, -sin th) theta'
    thd = -(np.cos(th) * nd[:, 0] + np.sin(th) * nd[:, 2])
    return np.stack([th, thd, x3[:, 0], x3[:, 3]], axis=1)


def altitude_hold_thrust(x: Array, horizontal_force_n: Array, p: SlungLoadParams) -> Array:
    """Thrust vector ``(F, 0, f_z)`` whose vertical part keeps the drone's altitude.

    Solves ``p_z'' = 0`` for ``f_z`` (linear, since the tension is linear in f):
    ``M g + f_z + T n_z = 0``. This is the constraint under which the 3-D model
    reduces to the driver-load of ``eq:qq1`` / ``eq:qq2`` (which has no vertical
    drone motion).
    """
    M, m, l, g = p.M_kg, p.m_kg, p.l_m, p.g_m_s2
    F = np.reshape(horizontal_force_n, (x.shape[0],))
    n, nd = x[:, 6:9], x[:, 9:12]
    nd2 = np.sum(nd * nd, axis=1)
    k = m / (M + m)
    # T = k (M l nd2 - F n_x - f_z n_z); M g + f_z + T n_z = 0
    nz = n[:, 2]
    fz = -(M * g + k * (M * l * nd2 - F * n[:, 0]) * nz) / (1.0 - k * nz**2)
    return np.stack([F, np.zeros_like(F), fz], axis=1)


# --------------------------------------------------------------------------- integration


def rk4_step(
    rhs: Rhs[ParamT],
    x: Array,
    u: Control,
    dt_s: float,
    params: ParamT,
    substeps: int = 1,
) -> Array:
    """Advance ``x`` by ``dt_s`` with ``substeps`` classical RK4 steps.

    ``u`` is either an input array held over the whole step (zero-order hold)
    or a callable ``u(x)`` evaluated at every RK4 stage (a continuous static
    feedback, the setting of Theorems 1 and 2).
    """
    if substeps < 1:
        raise ValueError(f"substeps must be >= 1, got {substeps}")
    h = dt_s / substeps
    feedback = callable(u)
    for _ in range(substeps):
        k1 = rhs(x, u(x) if feedback else u, params)  # type: ignore[operator,arg-type]
        x2 = x + 0.5 * h * k1
        k2 = rhs(x2, u(x2) if feedback else u, params)  # type: ignore[operator,arg-type]
        x3 = x + 0.5 * h * k2
        k3 = rhs(x3, u(x3) if feedback else u, params)  # type: ignore[operator,arg-type]
        x4 = x + h * k3
        k4 = rhs(x4, u(x4) if feedback else u, params)  # type: ignore[operator,arg-type]
        x = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return x


@dataclass(frozen=True, slots=True)
class Trajectory:
    """A simulated closed loop: ``t_s`` (T+1,), ``x`` (T+1, N, n_state), ``u`` (T, N, ...)."""

    t_s: Array
    x: Array
    u: Array


def simulate(
    rhs: Rhs[ParamT],
    x0: Array,
    controller: Callable[[Array], Array],
    dt_s: float,
    n_steps: int,
    params: ParamT,
    substeps: int = 4,
    zoh: bool = False,
    post_step: Callable[[Array], Array] | None = None,
) -> Trajectory:
    """Fly ``controller`` in closed loop for ``n_steps`` periods of ``dt_s``.

    ``zoh=False``: the controller is a continuous static feedback (evaluated at
    every RK4 stage). ``zoh=True``: it is sampled once per period and held, as a
    discrete-time RL agent is. ``u`` records the input at each sample instant.
    ``post_step`` (e.g. :func:`project_cable`) is applied after every period.
    """
    x = np.array(x0, dtype=np.float64, copy=True)
    xs = [x]
    us = []
    for _ in range(n_steps):
        u_k = controller(x)
        us.append(np.array(u_k, dtype=np.float64))
        x = rk4_step(rhs, x, u_k if zoh else controller, dt_s, params, substeps)
        if post_step is not None:
            x = post_step(x)
        xs.append(x)
    return Trajectory(
        t_s=np.arange(n_steps + 1, dtype=np.float64) * dt_s,
        x=np.stack(xs),
        u=np.stack(us) if us else np.zeros((0, x.shape[0])),
    )


class DelayLine:
    """Transport delay of a whole number of control periods in front of a model's input.

    ``push(u)`` returns the input commanded ``delay_steps`` periods earlier (the
    first ``delay_steps`` calls return ``initial``).
    """

    def __init__(self, delay_steps: int, initial: Array) -> None:
        if delay_steps < 0:
            raise ValueError(f"delay_steps must be >= 0, got {delay_steps}")
        self._buf: deque[Array] = deque(
            [np.array(initial, dtype=np.float64)] * delay_steps, maxlen=delay_steps + 1
        )
        self.delay_steps = delay_steps

    def push(self, u: Array) -> Array:
        """Enter the newest command, return the one that leaves the line now."""
        self._buf.append(np.array(u, dtype=np.float64))
        return self._buf.popleft()

"""Homogeneity shown by simulation: residuals between nominal and homogenized closed loops.

Each experiment flies one arbitrary nonlinear static policy ``pi_n`` twice:
once on the nominal system and once on a system with other parameters
through the homogeneity transformation (Theorem 1, Theorem 2 or its 3-D
extension), then compares the two in normalized coordinates at the same
scaled times ``tau``. The residual is the largest absolute difference of any
normalized state over the horizon. With the transformation it is round-off;
without it (the policy fed physical states, or the mass ratio changed, or a
discrete-time policy whose sample period is not scaled) it is not.

These functions back the tests (``tests/policies/test_homogeneity.py``) and
the ``policies demo`` command; they are pure and deterministic.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from policies import models as M
from policies.homogeneity import (
    ActionForm,
    DriverLoadHomogeneity,
    PendulumHomogeneity,
    SlungLoadHomogeneity,
    itae,
    wrap_angle,
)

Array = NDArray[np.float64]
Policy = Callable[[Array], Array]

DT_TAU: float = 0.05
"""Nominal sample period in scaled time (the paper's 0.05 s at l = g)."""
HORIZON_TAU: float = 20.0
"""Horizon in scaled time (the paper's 20 s episode at l = g)."""


def pendulum_policy(z: Array) -> Array:
    """An arbitrary nonlinear static policy in normalized units: energy pumping, then balance.

    At the nominal point (m = 1 kg, l = g) the normalized torque is in N m and
    the normalized dynamics read ``dz2/dtau = sin z1 + u_nd / g^2``; with the
    energy ``H = z2^2/2 + cos z1`` (1 upright), ``dH/dtau = z2 u_nd / g^2``, so
    ``u_nd ~ (1 - H) z2`` pumps energy in. Near upright a saturated linear
    feedback balances. Saturated at 30 (the training limit), in normalized units.
    """
    g2 = 9.81**2
    th = (z[:, 0] + np.pi) % (2.0 * np.pi) - np.pi
    energy = 0.5 * z[:, 1] ** 2 + np.cos(th)
    pump = 200.0 * (1.0 - energy) * z[:, 1]
    balance = -g2 * (2.2 * th + 1.6 * z[:, 1])
    u = np.where(np.abs(th) < 0.35, balance, pump)
    return np.clip(u, -30.0, 30.0)


def driver_load_policy(z: Array) -> Array:
    """An arbitrary nonlinear static policy over ``[theta, theta'_nd, x_nd, x'_nd]``."""
    return np.clip(
        2.0 * np.tanh(1.5 - z[:, 2] - 1.2 * z[:, 3]) - 0.8 * np.sin(z[:, 0]) + 0.3 * z[:, 1] * z[:, 3],
        -2.5,
        2.5,
    )


def slung_load_policy(z: Array) -> Array:
    """An arbitrary nonlinear static policy over the 3-D normalized state (12,), output (3,)."""
    u = np.empty((z.shape[0], 3))
    u[:, 0] = 1.5 * np.tanh(1.5 - z[:, 0] - 1.1 * z[:, 3]) + 0.7 * z[:, 6] - 0.2 * z[:, 9]
    u[:, 1] = -0.8 * np.tanh(z[:, 1] + z[:, 4]) + 0.5 * z[:, 7]
    u[:, 2] = -0.9 * np.tanh(z[:, 2] + 0.2 + 1.3 * z[:, 5]) + 0.3 * z[:, 0] * z[:, 6]
    return np.clip(u, -2.0, 2.0)


@dataclass(frozen=True, slots=True)
class Comparison:
    """Two closed loops in normalized coordinates at common scaled times."""

    tau: Array
    """(T,) scaled time."""
    z_nominal: Array
    """(T, n) normalized states of the nominal loop."""
    z_other: Array
    """(T, n) normalized states of the other loop."""
    t_other_s: Array
    """(T,) physical time of the other loop."""
    angle_columns: tuple[int, ...] = ()
    """Columns that are angles: their differences are wrapped to [-pi, pi)."""

    @property
    def residual(self) -> float:
        """Largest absolute difference of any normalized state over the horizon."""
        d = self.z_nominal - self.z_other
        for k in self.angle_columns:
            d[:, k] = wrap_angle(d[:, k])
        return float(np.max(np.abs(d)))


def _steps() -> int:
    return round(HORIZON_TAU / DT_TAU)


# --------------------------------------------------------------------------- Theorem 1


def pendulum_loop(
    m_kg: float,
    l_m: float,
    transform: bool = True,
    zoh_period_s: float | None = None,
    policy: Policy = pendulum_policy,
    z0: tuple[float, float] = (3.0, 0.0),
) -> Comparison:
    """Theorem 1: the pendulum at (m, l) under ``u = (m l/g) pi_n(theta, sqrt(l/g) theta')``.

    ``transform=False`` feeds the policy the physical state and applies its
    output as a torque unscaled. ``zoh_period_s`` makes the policy
    discrete-time (sampled and held) with that physical period instead of the
    continuous feedback; ``None`` with ``transform`` keeps it continuous.
    The nominal loop (m = 1, l = g) is continuous, or sampled at ``DT_TAU``
    when ``zoh_period_s`` is given.
    """
    PendulumHomogeneity(1.0, M.G_M_S2)
    h = PendulumHomogeneity(m_kg, l_m)
    x0_nd = np.array([z0])
    zoh = zoh_period_s is not None
    nom = M.simulate(
        M.pendulum_rhs, x0_nd, policy, DT_TAU, _steps(), M.PendulumParams(), substeps=8, zoh=zoh
    )

    def ctrl(x: Array) -> Array:
        if transform:
            return h.control_from_nd(policy(h.state_to_nd(x)))
        return policy(x)

    x0 = h.state_from_nd(x0_nd)
    params = M.PendulumParams(m_kg, l_m)
    dt_s = h.sample_period_s(DT_TAU)
    if zoh_period_s is None or abs(zoh_period_s - dt_s) < 1e-15:
        other = M.simulate(M.pendulum_rhs, x0, ctrl, dt_s, _steps(), params, substeps=8, zoh=zoh)
        z_other = h.state_to_nd(other.x[:, 0])
        t_other = other.t_s
    else:
        t_other, x_other = _zoh_on_grid(M.pendulum_rhs, x0, ctrl, zoh_period_s, dt_s, params)
        z_other = h.state_to_nd(x_other)
    z_other = z_other.copy()
    z_nom = nom.x[:, 0].copy()
    z_other[:, 0] = wrap_angle(z_other[:, 0])
    z_nom[:, 0] = wrap_angle(z_nom[:, 0])
    return Comparison(nom.t_s, z_nom, z_other, t_other, angle_columns=(0,))


def _zoh_on_grid(
    rhs: M.Rhs[M.PendulumParams],
    x0: Array,
    ctrl: Policy,
    period_s: float,
    record_dt_s: float,
    params: M.PendulumParams,
) -> tuple[Array, Array]:
    """A sampled-and-held loop with ``period_s``, its state recorded every ``record_dt_s``."""
    n = _steps()
    t_end = n * record_dt_s
    x = np.array(x0, dtype=np.float64)
    t = 0.0
    rec_t = np.arange(n + 1, dtype=np.float64) * record_dt_s
    out = np.empty((n + 1, x.shape[1]))
    out[0] = x[0]
    k_rec = 1
    u = ctrl(x)
    next_sample = period_s
    while k_rec <= n:
        t_next = min(next_sample, rec_t[k_rec], t_end)
        if t_next > t:
            x = M.rk4_step(rhs, x, u, t_next - t, params, substeps=2)
            t = t_next
        if abs(t - rec_t[k_rec]) < 1e-12:
            out[k_rec] = x[0]
            k_rec += 1
        if abs(t - next_sample) < 1e-12:
            u = ctrl(x)
            next_sample += period_s
    return rec_t, out


def pendulum_itae(m_kg: float, l_m: float, policy: Policy = pendulum_policy) -> float:
    """TS-ITAE (Corollary 2, equation ``itae``) of the homogenized pendulum's angle."""
    c = pendulum_loop(m_kg, l_m, policy=policy)
    return float(itae(c.tau, c.z_other[:, 0]))


# --------------------------------------------------------------------------- Theorem 2


def driver_load_loop(
    l_m: float,
    m_kg: float = 0.062,
    M_kg: float = 0.85,
    action: ActionForm = ActionForm.FORCE,
    transform: bool = True,
    nominal: DriverLoadHomogeneity | None = None,
    policy: Policy = driver_load_policy,
    z0: tuple[float, float, float, float] = (0.3, 0.0, 0.0, 0.0),
) -> Comparison:
    """Theorem 2: the driver-load at (l, m, M) under ``F = m g pi_n(z)`` (or ``a = g pi_n``).

    The nominal loop is the paper's experiment: l = 0.5 m, the QDrone's 0.85 kg
    and a 62 g load, unless ``nominal`` says otherwise. ``transform=False``
    runs the other system with the nominal system's transformation (the plain
    policy trained at 0.5 m, flown on another cable).
    """
    nominal = nominal or DriverLoadHomogeneity(0.5, 0.062, 0.85, action)
    h = DriverLoadHomogeneity(l_m, m_kg, M_kg, action)
    rhs = M.driver_load_rhs if action is ActionForm.FORCE else M.driver_load_accel_rhs
    z0a = np.array([z0])

    def loop(hh: DriverLoadHomogeneity, used: DriverLoadHomogeneity) -> tuple[Array, Array]:
        params = M.DriverLoadParams(hh.M_kg, hh.m_kg, hh.l_m)

        def ctrl(x: Array) -> Array:
            return used.control_from_nd(policy(used.state_to_nd(x)))

        x0 = hh.state_from_nd(z0a)
        tr = M.simulate(rhs, x0, ctrl, hh.sample_period_s(DT_TAU), _steps(), params, substeps=4)
        return tr.t_s, hh.state_to_nd(tr.x[:, 0])

    _, z_nom = loop(nominal, nominal)
    t_other, z_other = loop(h, h if transform else nominal)
    tau = np.arange(_steps() + 1, dtype=np.float64) * DT_TAU
    return Comparison(tau, z_nom, z_other, t_other)


def slung_load_loop(
    l_m: float,
    m_kg: float = 0.062,
    M_kg: float = 0.85,
    action: ActionForm = ActionForm.FORCE,
    transform: bool = True,
    lag_tau: float = 0.0,
    lag_fixed_s: float = 0.0,
    policy: Policy = slung_load_policy,
) -> Comparison:
    """The 3-D extension: slung load at (l, m, M) under ``f = m g (pi_n(z) + hover_nd)``.

    The policy acts around hover: the physical input adds the hover thrust
    ``-(M + m) g e_z`` (force form) or nothing (acceleration form: hover is
    ``a = 0``); both are homogeneous terms. ``lag_tau`` > 0 adds the thrust
    lag with time constant ``lag_tau / zeta`` (scaled, so still homogeneous);
    ``lag_fixed_s`` > 0 gives both loops the same physical lag instead, as a
    real autopilot's attitude loop has, which breaks exact homogeneity.
    """
    nominal = SlungLoadHomogeneity(0.5, 0.062, 0.85, action)
    h = SlungLoadHomogeneity(l_m, m_kg, M_kg, action)
    rhs = M.slung_load_rhs if action is ActionForm.FORCE else M.slung_load_accel_rhs
    n0 = np.array([0.25, -0.15, 1.0])
    n0 /= np.linalg.norm(n0)
    z0 = M.slung_load_state(np.zeros(3), np.zeros(3), n0, np.cross(n0, [0.2, 0.1, 0.0]))

    def loop(hh: SlungLoadHomogeneity, used: SlungLoadHomogeneity) -> tuple[Array, Array]:
        lag_s = hh.lag_s(lag_tau) if lag_tau > 0.0 else lag_fixed_s
        params = M.SlungLoadParams(hh.M_kg, hh.m_kg, hh.l_m, attitude_lag_s=lag_s)
        hover = np.zeros(3)
        if action is ActionForm.FORCE:
            hover[2] = -(hh.M_kg + hh.m_kg) * hh.g_m_s2

        def ctrl(x: Array) -> Array:
            return used.control_from_nd(policy(used.state_to_nd(x[:, :12]))) + hover

        x0 = hh.state_from_nd(z0)
        if lag_s > 0.0:
            x0 = np.concatenate([x0, hover[None, :]], axis=1)
        tr = M.simulate(
            rhs, x0, ctrl, hh.sample_period_s(DT_TAU), _steps(), params, substeps=3,
            post_step=M.project_cable,
        )
        return tr.t_s, hh.state_to_nd(tr.x[:, 0, :12])

    _, z_nom = loop(nominal, nominal)
    t_other, z_other = loop(h, h if transform else nominal)
    tau = np.arange(_steps() + 1, dtype=np.float64) * DT_TAU
    return Comparison(tau, z_nom, z_other, t_other)

"""Dual-scale homogeneity transformations (Theorems 1 and 2 and their 3-D extension).

Each transformation is a small frozen object built from the physical
parameters. It maps states to the normalized coordinates ``z`` the nominal
policy was trained in (``state_to_nd``) and back, physical time to scaled time
``tau = zeta t`` and back, and the policy's normalized action to the physical
input (``control_from_nd``, the homogenizing control ``u_scaled`` of the
paper). Everything is a pure function of numpy arrays; no torch.

A discrete-time policy trained with a sample period ``dt_tau`` in scaled time
must run with the physical period ``dt_tau / zeta``: :meth:`sample_period_s`.
Saturation limits are expressed in normalized units and scale with the
control (:meth:`control_limit`); saturating in normalized units before the
scaling is what keeps the closed loop homogeneous.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from policies.models import G_M_S2

Array = NDArray[np.float64]


class ActionForm(enum.Enum):
    """What the nominal policy's normalized action means physically."""

    FORCE = "force"
    """Theorem 2: horizontal force on the drone, ``F = m g u_nd`` (depends on mu)."""
    ACCELERATION = "acceleration"
    """The drone's acceleration, ``a = g u_nd``: the normalized dynamics hold no mass at all."""


def _positive(name: str, value: float) -> float:
    v = float(value)
    if not math.isfinite(v) or v <= 0.0:
        raise ValueError(f"{name} must be a positive finite number, got {value!r}")
    return v


class _DualScale:
    """Maps shared by every transformation: ``tau = zeta t`` and ``u = control_scale u_nd``.

    Subclasses provide ``zeta`` and ``control_scale`` (frozen dataclass fields or properties).
    """

    __slots__ = ()
    if TYPE_CHECKING:

        @property
        def zeta(self) -> float: ...

        @property
        def control_scale(self) -> float: ...

    def control_from_nd(self, u_nd: Array | float) -> Array:
        """Physical input from the normalized one (``u_scaled``: ``u = c_0 u_nd``)."""
        return np.asarray(u_nd, dtype=np.float64) * self.control_scale

    def control_to_nd(self, u: Array | float) -> Array:
        """Normalized input from the physical one."""
        return np.asarray(u, dtype=np.float64) / self.control_scale

    def time_to_nd(self, t_s: Array | float) -> Array:
        """``tau = zeta t``."""
        return np.asarray(t_s, dtype=np.float64) * self.zeta

    def time_from_nd(self, tau: Array | float) -> Array:
        """``t = tau / zeta``."""
        return np.asarray(tau, dtype=np.float64) / self.zeta

    def sample_period_s(self, dt_tau: float) -> float:
        """Physical sample period of a policy trained with period ``dt_tau`` in scaled time."""
        return _positive("dt_tau", dt_tau) / self.zeta

    def control_limit(self, limit_nd: float) -> float:
        """Physical input limit that corresponds to the normalized limit ``limit_nd``."""
        return _positive("limit_nd", limit_nd) * self.control_scale


class _SlungLoadScales(_DualScale):
    """Cable length, masses and action form shared by Theorem 2 and its 3-D extension."""

    __slots__ = ()
    l_m: float
    m_kg: float
    M_kg: float
    action: ActionForm
    g_m_s2: float

    def __post_init__(self) -> None:
        _positive("l_m", self.l_m)
        _positive("m_kg", self.m_kg)
        _positive("M_kg", self.M_kg)
        _positive("g_m_s2", self.g_m_s2)

    @property
    def zeta(self) -> float:
        """Time scale ``zeta = sqrt(g/l)``."""
        return math.sqrt(self.g_m_s2 / self.l_m)

    @property
    def mass_ratio(self) -> float:
        """``mu = m / (M + m)``."""
        return self.m_kg / (self.M_kg + self.m_kg)

    @property
    def control_scale(self) -> float:
        """``m g`` (N) for the force form, ``g`` (m/s^2) for the acceleration form."""
        if self.action is ActionForm.FORCE:
            return self.m_kg * self.g_m_s2
        return self.g_m_s2


@dataclass(frozen=True, slots=True)
class PendulumHomogeneity(_DualScale):
    """Theorem 1 for the pendulum ``eqab`` (nominal m = 1 kg, l = g).

    ``z1 = theta``, ``z2 = sqrt(l/g) theta'``, ``tau = sqrt(g/l) t`` and the
    homogenizing control ``u = (m l / g) pi_n(z)`` (equation ``homo_u``).
    """

    m_kg: float
    l_m: float
    g_m_s2: float = G_M_S2

    def __post_init__(self) -> None:
        _positive("m_kg", self.m_kg)
        _positive("l_m", self.l_m)
        _positive("g_m_s2", self.g_m_s2)

    @property
    def zeta(self) -> float:
        """Time scale ``zeta = sqrt(g/l)`` of ``tau = zeta t``."""
        return math.sqrt(self.g_m_s2 / self.l_m)

    @property
    def control_scale(self) -> float:
        """``c_0 = m l / g`` of equation ``homo_u`` (N m per normalized unit)."""
        return self.m_kg * self.l_m / self.g_m_s2

    def state_to_nd(self, x: Array) -> Array:
        """``[theta, theta'] -> [z1, z2] = [theta, sqrt(l/g) theta']``; shape (..., 2)."""
        z = np.array(x, dtype=np.float64, copy=True)
        z[..., 1] /= self.zeta
        return z

    def state_from_nd(self, z: Array) -> Array:
        """Inverse of :meth:`state_to_nd`."""
        x = np.array(z, dtype=np.float64, copy=True)
        x[..., 1] *= self.zeta
        return x



@dataclass(frozen=True, slots=True)
class DriverLoadHomogeneity(_SlungLoadScales):
    """Theorem 2 for the driver-load ``eq:qq1`` / ``eq:qq2``.

    ``z = [theta, sqrt(l/g) theta', x/l, x'/sqrt(l g)]``, ``tau = sqrt(g/l) t``;
    control ``F = m g u_nd`` (``ActionForm.FORCE``: the normalized dynamics keep
    the mass ratio mu) or ``x'' = g u_nd`` (``ActionForm.ACCELERATION``: they
    keep nothing). Positions are relative to an origin the caller subtracts.
    """

    l_m: float
    m_kg: float = 0.062
    M_kg: float = 0.85
    action: ActionForm = ActionForm.FORCE
    g_m_s2: float = G_M_S2


    def _scales(self) -> Array:
        return np.array(
            [1.0, 1.0 / self.zeta, 1.0 / self.l_m, 1.0 / math.sqrt(self.l_m * self.g_m_s2)]
        )

    def state_to_nd(self, x: Array) -> Array:
        """``[theta, theta', x, x'] -> z`` (Theorem 2, equations ``sub1`` and ``sub2``)."""
        return np.asarray(x, dtype=np.float64) * self._scales()

    def state_from_nd(self, z: Array) -> Array:
        """Inverse of :meth:`state_to_nd`."""
        return np.asarray(z, dtype=np.float64) / self._scales()



@dataclass(frozen=True, slots=True)
class SlungLoadHomogeneity(_SlungLoadScales):
    """The 3-D extension of Theorem 2 for the quadrotor with a slung load.

    State ``[p, v, n, n']`` (see :mod:`policies.models`): ``p/l``,
    ``v/sqrt(l g)``, ``n`` (already dimensionless), ``sqrt(l/g) n'``; time
    ``tau = sqrt(g/l) t``; input ``f = m g u_nd`` (force form; the normalized
    dynamics keep mu) or ``a = g u_nd`` (acceleration form). A thrust-lag state,
    when present, scales like the input. Positions are relative to an origin
    the caller subtracts. Gravity is part of the physical input: the hover
    thrust ``-(M + m) g e_z`` maps to ``-(1/mu) e_z`` in the force form.
    """

    l_m: float
    m_kg: float = 0.062
    M_kg: float = 0.85
    action: ActionForm = ActionForm.FORCE
    g_m_s2: float = G_M_S2


    def _scales(self, n_state: int) -> Array:
        s = np.empty(n_state)
        s[0:3] = 1.0 / self.l_m
        s[3:6] = 1.0 / math.sqrt(self.l_m * self.g_m_s2)
        s[6:9] = 1.0
        s[9:12] = 1.0 / self.zeta
        if n_state == 15:
            s[12:15] = 1.0 / self.control_scale
        elif n_state != 12:
            raise ValueError(f"a slung-load state has 12 or 15 entries, got {n_state}")
        return s

    def state_to_nd(self, x: Array) -> Array:
        """Physical 3-D state (..., 12 or 15) to normalized coordinates."""
        x = np.asarray(x, dtype=np.float64)
        return x * self._scales(x.shape[-1])

    def state_from_nd(self, z: Array) -> Array:
        """Inverse of :meth:`state_to_nd`."""
        z = np.asarray(z, dtype=np.float64)
        return z / self._scales(z.shape[-1])


    def lag_s(self, lag_tau: float) -> float:
        """Physical attitude-lag time constant that keeps a nominal lag ``lag_tau`` homogeneous."""
        return lag_tau / self.zeta


def itae(tau: Array, error: Array) -> Array:
    """TS-ITAE of Corollary 2, equation ``itae``: ``integral |z_i| tau dtau`` (trapezoid).

    ``tau`` (T,) scaled time; ``error`` (T,) or (T, k): one cost per column.
    Invariant with respect to the physical parameters for a homogenized loop.
    """
    tau = np.asarray(tau, dtype=np.float64)
    e = np.abs(np.asarray(error, dtype=np.float64))
    if e.shape[0] != tau.shape[0]:
        raise ValueError(f"tau has {tau.shape[0]} samples but error has {e.shape[0]}")
    w = e * (tau if e.ndim == 1 else tau[:, None])
    return np.asarray(np.trapezoid(w, tau, axis=0))


def wrap_angle(theta: Array | float) -> Array:
    """Wrap angles to [-pi, pi)."""
    return np.asarray((np.asarray(theta) + np.pi) % (2.0 * np.pi) - np.pi, dtype=np.float64)

"""Recursive least squares with a forgetting factor (the paper's equation ``rls``).

The estimator is a pure update :func:`rls_update` on a frozen :class:`RlsState`,
with a thin stateful wrapper :class:`Rls`. One update, for a regressor
``phi`` (n,) and a scalar output ``y``::

    L(t)   = P phi / (lambda + phi^T P phi)
    psi(t) = psi(t-1) + L(t) [y(t) - phi^T psi(t-1)]
    P(t)   = (P - P phi phi^T P / (lambda + phi^T P phi)) / lambda

Numerical guards
----------------
* ``P`` is re-symmetrized after every update.
* **Bounded covariance (no wind-up).** With ``lambda < 1`` and no excitation
  (``phi`` = 0, or ``phi`` confined to a subspace) the update divides ``P`` by
  ``lambda`` at every step, so the unexcited directions grow without bound and
  the next burst of excitation produces a huge, noisy gain. The chosen guard is
  a *Loewner-order bound* ``P <= P_max`` (by default the initial covariance
  ``P0``): after each update, ``P`` is whitened by the Cholesky factor of
  ``P_max``, its eigenvalues above 1 are clipped to 1, and it is mapped back.
  Only the directions that exceed the bound are touched, so an excited
  direction keeps forgetting at the full rate while an unexcited one stops
  growing at its prior size; the bound is scale-free (it lives in the metric of
  ``P_max``), which matters for badly scaled parameters such as the pendulum's
  ``1/(m l^2) ~ 0.01`` next to ``g/l ~ 1.4``. With ``lambda = 1`` and
  ``P_max = P0`` the bound is never active (``P`` only shrinks), so the
  estimator equals the batch least-squares answer with the prior ``(psi0, P0)``
  exactly: ``argmin sum (y - phi^T psi)^2 + (psi - psi0)^T P0^-1 (psi - psi0)``.
  A directional-forgetting scheme would also avoid wind-up, but it changes the
  paper's update in the excited directions too; the bound leaves it untouched.
* Non-finite inputs, wrong shapes and a forgetting factor outside (0, 1] raise
  :class:`ValueError` naming the offending input; a state is never corrupted.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from policies.smallvec import all_finite

Array = NDArray[np.float64]

_BOUND_TOL = 1e-12
"""Relative tolerance above the covariance bound before the clamp acts (round-off)."""


def _frozen(a: Array) -> Array:
    out = np.array(a, dtype=np.float64, copy=True)
    out.setflags(write=False)
    return out


def _seal(a: Array) -> Array:
    """Make a freshly computed array read-only without copying it."""
    a.setflags(write=False)
    return a


@dataclass(frozen=True, slots=True)
class RlsState:
    """State of a recursive least-squares estimator with ``n`` parameters.

    Attributes
    ----------
    theta:
        Parameter estimate ``psi_hat`` of the paper, shape (n,).
    cov:
        Covariance ``P``, shape (n, n), symmetric positive semi-definite.
    cov_max_chol:
        Lower Cholesky factor ``C`` of the covariance bound ``P_max = C C^T``, shape (n, n).
    cov_max_whiten:
        Its inverse ``C^-1``, shape (n, n).
    n_updates:
        Number of updates applied since :func:`rls_init`.
    last_error:
        A-priori prediction error ``y - phi^T theta`` of the last update (0 before any).
    """

    theta: Array
    cov: Array
    cov_max_chol: Array
    cov_max_whiten: Array
    n_updates: int = 0
    last_error: float = 0.0

    @property
    def n_params(self) -> int:
        """Number of estimated parameters."""
        return int(self.theta.shape[0])

    @property
    def cov_max(self) -> Array:
        """The covariance bound ``P_max = C C^T``, shape (n, n)."""
        c = self.cov_max_chol
        return np.asarray(c @ c.T, dtype=np.float64)

    def std(self) -> Array:
        """Square roots of the diagonal of ``P``, shape (n,) (scale them by the noise level)."""
        return np.asarray(np.sqrt(np.clip(np.diag(self.cov), 0.0, None)), dtype=np.float64)


def _finite_array(name: str, value: ArrayLike, shape: tuple[int, ...]) -> Array:
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {arr.shape}")
    if not all_finite(arr):
        raise ValueError(f"{name} must be finite, got {arr!r}")
    return arr


def _check_forgetting(forgetting: float) -> float:
    lam = float(forgetting)
    if not math.isfinite(lam) or not 0.0 < lam <= 1.0:
        raise ValueError(f"forgetting must be in (0, 1], got {forgetting!r}")
    return lam


def _spd(name: str, value: ArrayLike, n: int) -> Array:
    """Validate a symmetric positive-definite (n, n) matrix; a vector means its diagonal."""
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim == 1:
        arr = np.diag(arr)
    arr = _finite_array(name, arr, (n, n))
    if not np.allclose(arr, arr.T, rtol=1e-10, atol=0.0):
        raise ValueError(f"{name} must be symmetric")
    arr = 0.5 * (arr + arr.T)
    if np.min(np.linalg.eigvalsh(arr)) <= 0.0:
        raise ValueError(f"{name} must be positive definite")
    return arr


def rls_init(
    theta0: ArrayLike,
    cov0: ArrayLike,
    cov_max: ArrayLike | None = None,
) -> RlsState:
    """Initial state from a prior estimate ``theta0`` (n,) and covariance ``cov0``.

    ``cov0`` and ``cov_max`` are (n, n) symmetric positive-definite matrices or
    (n,) vectors of their diagonals; ``cov_max`` defaults to ``cov0`` (the
    covariance never grows beyond the prior in any direction).
    """
    theta = np.asarray(theta0, dtype=np.float64)
    if theta.ndim != 1 or theta.shape[0] < 1:
        raise ValueError(f"theta0 must be a non-empty vector, got shape {theta.shape}")
    theta = _finite_array("theta0", theta, theta.shape)
    n = theta.shape[0]
    cov = _spd("cov0", cov0, n)
    bound = cov if cov_max is None else _spd("cov_max", cov_max, n)
    chol = np.asarray(np.linalg.cholesky(bound), dtype=np.float64)
    whiten = np.asarray(np.linalg.inv(chol), dtype=np.float64)
    return RlsState(
        theta=_frozen(theta),
        cov=_frozen(cov),
        cov_max_chol=_frozen(chol),
        cov_max_whiten=_frozen(whiten),
    )


def _clamp_cov(cov: Array, chol: Array, whiten: Array) -> Array:
    """Project ``cov`` onto ``{P : 0 <= P <= C C^T}`` in the metric of the bound.

    ``whiten`` is ``C^-1``; in whitened coordinates the bound is the identity.
    """
    white = whiten @ cov @ whiten.T
    white = 0.5 * (white + white.T)
    n = white.shape[0]
    if float(white.trace()) <= 1.0 + _BOUND_TOL:  # the method np.trace calls, without its dispatch
        return cov  # P stays PSD under the update, and then max eigenvalue <= trace
    try:  # I - white positive definite means every eigenvalue is below 1
        np.linalg.cholesky((1.0 + _BOUND_TOL) * np.eye(n) - white)
        return cov
    except np.linalg.LinAlgError:
        pass
    w, v = np.linalg.eigh(white)
    w = np.clip(w, 0.0, 1.0)
    clamped = chol @ (v * w) @ v.T @ chol.T
    return np.asarray(0.5 * (clamped + clamped.T), dtype=np.float64)


def rls_update(state: RlsState, phi: ArrayLike, y: float, forgetting: float) -> RlsState:
    """One step of equation ``rls`` with forgetting factor ``forgetting`` in (0, 1].

    ``phi`` is the regressor (n,), ``y`` the measured scalar output. Returns the
    new state; ``state`` is not modified. Raises :class:`ValueError` for a
    non-finite or mis-shaped input or a forgetting factor outside (0, 1].
    A one-parameter estimator (the cable's ``1/l``) takes :func:`_update_scalar`,
    the same operations on floats, and falls back to the matrix form wherever the
    two could part (a covariance at its bound, a non-finite result).
    """
    lam = _check_forgetting(forgetting)
    n = state.n_params
    ph = _finite_array("phi", phi, (n,))
    if isinstance(y, float):  # a float or a numpy float64 (the usual output): no array needed
        yv = float(y)
    else:
        y_arr = np.asarray(y, dtype=np.float64)
        if y_arr.size != 1:
            raise ValueError(f"y must be a scalar, got shape {y_arr.shape}")
        yv = float(y_arr.reshape(()))
    if not math.isfinite(yv):
        raise ValueError(f"y must be finite, got {y!r}")
    if n == 1:
        scalar = _update_scalar(state, float(ph[0]), yv, lam)
        if scalar is not None:
            return scalar
    return _update_matrix(state, ph, yv, lam)


def _update_matrix(state: RlsState, ph: Array, yv: float, lam: float) -> RlsState:
    """:func:`rls_update` on validated inputs, in matrix form (any ``n``)."""
    p = state.cov
    p_phi = p @ ph
    denom = lam + float(ph @ p_phi)
    gain = p_phi / denom
    error = yv - float(ph @ state.theta)
    theta = state.theta + gain * error
    cov = (p - p_phi[:, None] * (p_phi[None, :] / denom)) / lam
    cov = 0.5 * (cov + cov.T)
    cov = _clamp_cov(cov, state.cov_max_chol, state.cov_max_whiten)
    if not (all_finite(theta) and all_finite(cov)):
        raise ValueError(
            f"rls update overflowed (phi={ph!r}, y={yv!r}); the inputs are badly scaled"
        )
    return RlsState(
        theta=_seal(theta),
        cov=_seal(cov) if cov is not state.cov else cov,
        cov_max_chol=state.cov_max_chol,
        cov_max_whiten=state.cov_max_whiten,
        n_updates=state.n_updates + 1,
        last_error=error,
    )


def _update_scalar(state: RlsState, ph: float, yv: float, lam: float) -> RlsState | None:
    """:func:`_update_matrix` for ``n = 1`` on floats, bit for bit; None where it would differ.

    Each (1, 1) matrix product there is one product of floats, each sum one sum, so the
    floats below are its arrays' elements. Its covariance clamp returns the matrix
    unchanged when the whitened covariance is at most ``1 + _BOUND_TOL`` (the trace test);
    above that (its eigendecomposition) and for a non-finite result this returns None,
    and the matrix form decides (and raises) as ever.
    """
    p = float(state.cov[0, 0])
    theta0 = float(state.theta[0])
    p_phi = p * ph
    denom = lam + ph * p_phi
    gain = p_phi / denom
    error = yv - ph * theta0
    theta = theta0 + gain * error
    cov = (p - p_phi * (p_phi / denom)) / lam
    cov = 0.5 * (cov + cov)
    whiten = float(state.cov_max_whiten[0, 0])
    white = (whiten * cov) * whiten
    white = 0.5 * (white + white)
    if not (white <= 1.0 + _BOUND_TOL and math.isfinite(theta) and math.isfinite(cov)):
        return None
    return RlsState(
        theta=_seal(np.array([theta])),
        cov=_seal(np.array([[cov]])),
        cov_max_chol=state.cov_max_chol,
        cov_max_whiten=state.cov_max_whiten,
        n_updates=state.n_updates + 1,
        last_error=error,
    )


class Rls:
    """Stateful wrapper around :func:`rls_update` with a fixed forgetting factor."""

    def __init__(
        self,
        theta0: ArrayLike,
        cov0: ArrayLike,
        forgetting: float = 1.0,
        cov_max: ArrayLike | None = None,
    ) -> None:
        self.forgetting = _check_forgetting(forgetting)
        self.state = rls_init(theta0, cov0, cov_max)

    @property
    def theta(self) -> Array:
        """Current parameter estimate (n,), read-only."""
        return self.state.theta

    @property
    def cov(self) -> Array:
        """Current covariance (n, n), read-only."""
        return self.state.cov

    def update(self, phi: ArrayLike, y: float) -> Array:
        """Apply one measurement and return the new estimate."""
        self.state = rls_update(self.state, phi, y, self.forgetting)
        return self.state.theta

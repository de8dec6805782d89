"""Numpy inference of a trained actor: the policy the companion flies (no torch).

    from policies.runtime import load_policy, Policy, PolicyManifest
    pol = load_policy("slung_load_accel")  # a name under policies/zoo/ or an artifact dir
    u = pol.act(obs)                        # (n_obs,) -> (n_act,) float64

``Policy.act`` runs the 400-300 actor in float32 on buffers allocated once at
load time: the observation is copied into a preallocated input vector and
every hidden layer writes into its own preallocated output (``ndarray.dot``
with ``out``; the bias folded into the product as a last weight row against a
constant 1 in the input; in-place ReLU); the output layer of a one-action
policy is a dot product and a float64 tanh. A call allocates no array but the small
float64 result it returns (a fresh array of shape (n_act,), safe to keep).
It equals the torch actor to 1e-6 in units of the action limit. The observation
must be finite and of the manifest's length, else ``ValueError``. The action
is bounded by ``manifest.action_limit_nd`` by construction (tanh).
:meth:`Policy.act_batch` evaluates many observations at once (allocating; for
offline evaluation). :func:`limit_blas_threads` keeps numpy's BLAS to one thread
in the onboard process (the daemon calls it at start).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray
from threadpoolctl import threadpool_limits

from policies.artifacts import ManifestError, PolicyManifest, load_layers, load_manifest

__all__ = ["ManifestError", "Policy", "PolicyManifest", "limit_blas_threads", "load_policy", "zoo_dir"]


def zoo_dir() -> Path:
    """The directory of the shipped artifacts (``policies/zoo``)."""
    return Path(__file__).resolve().parent / "zoo"


class Policy:
    """A loaded actor: :attr:`manifest` plus :meth:`act` (see the module docstring)."""

    def __init__(self, manifest: PolicyManifest,
                 layers: list[tuple[NDArray[np.float32], NDArray[np.float32]]]) -> None:
        self.manifest = manifest
        (w0, b0), (w1, b1), (self._w2, self._b2) = layers
        self.n_obs = w0.shape[0]
        self.n_act = self._w2.shape[1]
        self._limit = np.float32(manifest.action_limit_nd)
        self._limit_f = float(manifest.action_limit_nd)
        # the hidden layers' biases ride in their products: each input vector ends in a
        # constant 1 and each weight matrix in its bias row (two numpy calls fewer per act)
        self._w0a = np.ascontiguousarray(np.vstack([w0, b0[None, :]]), dtype=np.float32)
        self._w1a = np.ascontiguousarray(np.vstack([w1, b1[None, :]]), dtype=np.float32)
        self._xa = np.ones(self.n_obs + 1, dtype=np.float32)
        self._x = self._xa[: self.n_obs]
        self._h0a = np.ones(w0.shape[1] + 1, dtype=np.float32)
        self._h0 = self._h0a[: w0.shape[1]]
        self._h1 = np.zeros(w1.shape[1], dtype=np.float32)
        self._y = np.zeros(self.n_act, dtype=np.float32)
        # ReLU against preallocated zeros: a Python 0.0 would be converted on every call
        self._z0 = np.zeros_like(self._h0)
        self._z1 = np.zeros_like(self._h1)
        self._w2_col = np.ascontiguousarray(self._w2[:, 0]) if self.n_act == 1 else None
        self._b2_scalar = float(self._b2[0])
        self._out_template = np.zeros(1)  # the result's template: a copy is cheaper than np.array([v])

    def act(self, obs: ArrayLike) -> NDArray[np.float64]:
        """Action (n_act,) float64, a fresh array, for one observation (n_obs,)."""
        x = self._x
        try:
            x[:] = obs
        except (ValueError, TypeError) as exc:
            raise ValueError(f"observation must have {self.n_obs} numbers "
                             f"{self.manifest.observation}: {exc}") from exc
        total = sum(x.tolist())  # Python floats: cheaper than a numpy reduction, cannot overflow
        if total - total != 0.0:  # inf or nan somewhere
            raise ValueError(f"observation holds a non-finite value: {obs!r}")
        h0, h1 = self._h0, self._h1
        self._xa.dot(self._w0a, h0)  # W0 x + b0 (ndarray.dot, out positional: fewer checks than np.dot)
        np.maximum(h0, self._z0, out=h0)
        self._h0a.dot(self._w1a, h1)  # W1 h0 + b1
        np.maximum(h1, self._z1, out=h1)
        if self._w2_col is not None:  # one action: a dot product and a scalar tanh
            pre = float(h1.dot(self._w2_col)) + self._b2_scalar
            out: NDArray[np.float64] = self._out_template.copy()
            out[0] = math.tanh(pre) * self._limit_f
            return out
        y = self._y
        h1.dot(self._w2, y)
        np.add(y, self._b2, out=y)
        np.tanh(y, out=y)
        return y.astype(np.float64) * self._limit_f

    def act_batch(self, obs: ArrayLike) -> NDArray[np.float64]:
        """Actions (n, n_act) for observations (n, n_obs); allocates (offline evaluation)."""
        x = np.asarray(obs, dtype=np.float32)
        if x.ndim != 2 or x.shape[1] != self.n_obs:
            raise ValueError(f"observations must have shape (n, {self.n_obs}), got {x.shape}")
        w0a, w1a = self._w0a, self._w1a
        h = np.maximum(x @ w0a[:-1] + w0a[-1], 0.0)
        h = np.maximum(h @ w1a[:-1] + w1a[-1], 0.0)
        out: NDArray[np.float64] = (np.tanh(h @ self._w2 + self._b2)
                                    * self._limit).astype(np.float64)
        return out


def limit_blas_threads(n: int = 1) -> threadpool_limits:
    """Limit numpy's BLAS to ``n`` threads for this whole process (threadpoolctl).

    An action is two small matrix-vector products (5 x 400 and 401 x 300); OpenBLAS
    splits products of this size over its threads, and waking a second thread per call
    costs more than it saves: ``bench/policy_latency.py`` on the 2.25 GHz EPYC, median
    14.6 µs with one thread, 16-23 µs with two (and the second core stays free for
    the rest of the vehicle). The onboard daemon (``companion run``) calls this once at
    start. Returns the limiter; ``.restore_original_limits()`` undoes it.
    """
    if isinstance(n, bool) or not (isinstance(n, int) and n >= 1):
        raise ValueError(f"BLAS threads must be an integer >= 1, got {n!r}")
    return threadpool_limits(limits=n, user_api="blas")


def load_policy(name_or_path: str | Path) -> Policy:
    """Load an artifact: a directory path, or the name of one under ``policies/zoo/``."""
    p = Path(name_or_path)
    if not (p / "manifest.yaml").is_file():
        cand = zoo_dir() / str(name_or_path)
        if not (cand / "manifest.yaml").is_file():
            raise FileNotFoundError(f"no policy artifact at {p} nor {cand}")
        p = cand
    manifest = load_manifest(p)
    return Policy(manifest, load_layers(p, manifest))

"""Numpy inference of a trained actor: the policy the companion flies (no torch).

    from policies.runtime import load_policy, Policy, PolicyManifest
    pol = load_policy("slung_load_accel")  # a name under policies/zoo/ or an artifact dir
    u = pol.act(obs)                        # (n_obs,) -> (n_act,) float64

``Policy.act`` runs the 400-300 actor in float32 on buffers allocated once at
load time: the observation is copied into a preallocated input row and every
layer writes into its own preallocated output (``np.matmul(..., out=)``,
in-place ReLU/tanh), so a call allocates nothing but the small float64 result
it returns (a fresh array of shape (n_act,), safe to keep). The observation
must be finite and of the manifest's length, else ``ValueError``. The action
is bounded by ``manifest.action_limit_nd`` by construction (tanh).
:meth:`Policy.act_batch` evaluates many observations at once (allocating; for
offline evaluation).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from policies.artifacts import ManifestError, PolicyManifest, load_layers, load_manifest

__all__ = ["ManifestError", "Policy", "PolicyManifest", "load_policy", "zoo_dir"]


def zoo_dir() -> Path:
    """The directory of the shipped artifacts (``policies/zoo``)."""
    return Path(__file__).resolve().parent / "zoo"


class Policy:
    """A loaded actor: :attr:`manifest` plus :meth:`act` (see the module docstring)."""

    def __init__(self, manifest: PolicyManifest,
                 layers: list[tuple[NDArray[np.float32], NDArray[np.float32]]]) -> None:
        self.manifest = manifest
        (self._w0, self._b0), (self._w1, self._b1), (self._w2, self._b2) = layers
        self.n_obs = self._w0.shape[0]
        self.n_act = self._w2.shape[1]
        self._limit = np.float32(manifest.action_limit_nd)
        self._x = np.zeros((1, self.n_obs), dtype=np.float32)
        self._h0 = np.zeros((1, self._w0.shape[1]), dtype=np.float32)
        self._h1 = np.zeros((1, self._w1.shape[1]), dtype=np.float32)
        self._y = np.zeros((1, self.n_act), dtype=np.float32)

    def act(self, obs: ArrayLike) -> NDArray[np.float64]:
        """Action (n_act,) float64, a fresh array, for one observation (n_obs,)."""
        x = self._x
        try:
            x[0, :] = obs
        except (ValueError, TypeError) as exc:
            raise ValueError(f"observation must have {self.n_obs} numbers "
                             f"{self.manifest.observation}: {exc}") from exc
        if not np.isfinite(x).all():
            raise ValueError(f"observation holds a non-finite value: {obs!r}")
        h0, h1, y = self._h0, self._h1, self._y
        np.matmul(x, self._w0, out=h0)
        h0 += self._b0
        np.maximum(h0, 0.0, out=h0)
        np.matmul(h0, self._w1, out=h1)
        h1 += self._b1
        np.maximum(h1, 0.0, out=h1)
        np.matmul(h1, self._w2, out=y)
        y += self._b2
        np.tanh(y, out=y)
        y *= self._limit
        return y[0].astype(np.float64)

    def act_batch(self, obs: ArrayLike) -> NDArray[np.float64]:
        """Actions (n, n_act) for observations (n, n_obs); allocates (offline evaluation)."""
        x = np.asarray(obs, dtype=np.float32)
        if x.ndim != 2 or x.shape[1] != self.n_obs:
            raise ValueError(f"observations must have shape (n, {self.n_obs}), got {x.shape}")
        h = np.maximum(x @ self._w0 + self._b0, 0.0)
        h = np.maximum(h @ self._w1 + self._b1, 0.0)
        return (np.tanh(h @ self._w2 + self._b2) * self._limit).astype(np.float64)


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

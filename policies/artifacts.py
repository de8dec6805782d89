"""Policy artifacts: a directory with ``manifest.yaml`` and the actor's weights ``actor.npz``.

The manifest describes itself (``schema_version``, system, action form,
observation layout, limits in normalized units, the normalized sample period,
the validity range, and how the policy was made: command, seed, commit, wall
time, final evaluation). :func:`load_manifest` validates it into a frozen
:class:`PolicyManifest`: unknown keys are rejected and every error names its
key. numpy and PyYAML only (the runtime imports this module; torch never).

``actor.npz`` holds float32 ``w0, b0, w1, b1, w2, b2`` with ``w`` of shape
(inputs, outputs); the actor is ``tanh(relu(relu(o w0 + b0) w1 + b1) w2 + b2)``
times ``action_limit_nd``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np
import yaml
from numpy.typing import NDArray

SCHEMA_VERSION = 1
MANIFEST_FILE = "manifest.yaml"
WEIGHTS_FILE = "actor.npz"
SYSTEMS = ("pendulum", "slung-load")
ACTION_FORMS = ("torque", "force", "acceleration")
NOMINAL_KEYS = frozenset({"mass_kg", "cable_length_m", "drone_mass_kg", "load_mass_kg",
                          "mass_ratio", "g_m_s2", "torque_limit_nm", "accel_limit_g"})
VALIDITY_KEYS = frozenset({"cable_length_m", "mass_ratio", "mass_kg", "load_mass_kg"})
TASK_KEYS = frozenset({"episode_tau", "start_theta_rad", "step_nd", "swing_angle_deg",
                       "target_x_nd", "target_z_nd", "lag_tau_range"})
NETWORK_KEYS = frozenset({"hidden", "activation", "output", "weights"})
TRAINING_KEYS = frozenset({"command", "seed", "git_commit", "wall_time_s", "env_steps",
                           "updates", "checkpoint_env_step", "first_success_env_step",
                           "first_success_wall_s", "torch_version", "hyperparameters"})
TOP_KEYS = ("schema_version", "name", "system", "action_form", "homogeneous", "observation",
            "action_limit_nd", "dt_tau", "sample_period_s", "nominal", "validity", "task",
            "network", "training", "final_evaluation")


class ManifestError(ValueError):
    """A manifest that does not validate; the message names the offending key."""


@dataclass(frozen=True)
class PolicyManifest:
    """A validated ``manifest.yaml``. Mappings are read-only views."""

    schema_version: int
    name: str
    system: str
    """``"pendulum"`` or ``"slung-load"``."""
    action_form: str
    """``"torque"``, ``"force"`` (F/(m g)) or ``"acceleration"`` (x''/g)."""
    homogeneous: bool
    """True: observe z, run at ``dt_tau * sqrt(l/g)``; False: a physical baseline."""
    observation: tuple[str, ...]
    action_limit_nd: float
    """The actor's output bound (normalized units; N m for the DR pendulum)."""
    dt_tau: float
    """Normalized sample period."""
    sample_period_s: float | None
    """Fixed physical period of a baseline (None for homogeneous policies)."""
    nominal: Mapping[str, float]
    validity: Mapping[str, tuple[float, float]]
    task: Mapping[str, Any]
    network: Mapping[str, Any]
    training: Mapping[str, Any]
    final_evaluation: Mapping[str, Any]

    def to_dict(self) -> dict[str, Any]:
        """Plain YAML-ready data."""
        return {
            "schema_version": self.schema_version, "name": self.name, "system": self.system,
            "action_form": self.action_form, "homogeneous": self.homogeneous,
            "observation": list(self.observation), "action_limit_nd": self.action_limit_nd,
            "dt_tau": self.dt_tau, "sample_period_s": self.sample_period_s,
            "nominal": dict(self.nominal),
            "validity": {k: [float(v[0]), float(v[1])] for k, v in self.validity.items()},
            "task": _plain(self.task), "network": _plain(self.network),
            "training": _plain(self.training), "final_evaluation": _plain(self.final_evaluation),
        }


def _plain(obj: Any) -> Any:
    if isinstance(obj, Mapping):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_plain(v) for v in obj]
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, str):
        return str(obj)
    return obj


def _num(key: str, v: Any, positive: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(float(v)):
        raise ManifestError(f"key '{key}': expected a finite number, got {v!r}")
    if positive and float(v) <= 0.0:
        raise ManifestError(f"key '{key}': must be positive, got {v!r}")
    return float(v)


def _mapping(key: str, v: Any, allowed: frozenset[str] | None) -> dict[str, Any]:
    if not isinstance(v, Mapping):
        raise ManifestError(f"key '{key}': expected a mapping, got {type(v).__name__}")
    if allowed is not None:
        for k in v:
            if k not in allowed:
                raise ManifestError(f"key '{key}.{k}': unknown key (allowed: {sorted(allowed)})")
    return dict(v)


def manifest_from_dict(data: Any) -> PolicyManifest:
    """Validate parsed YAML into a :class:`PolicyManifest` (unknown keys rejected)."""
    if not isinstance(data, Mapping):
        raise ManifestError("manifest: expected a mapping at the top level")
    for k in data:
        if k not in TOP_KEYS:
            raise ManifestError(f"key '{k}': unknown key")
    for k in TOP_KEYS:
        if k not in data:
            raise ManifestError(f"key '{k}': missing")
    if data["schema_version"] != SCHEMA_VERSION:
        raise ManifestError(f"key 'schema_version': expected {SCHEMA_VERSION}, "
                            f"got {data['schema_version']!r}")
    if not isinstance(data["name"], str) or not data["name"]:
        raise ManifestError("key 'name': expected a non-empty string")
    if data["system"] not in SYSTEMS:
        raise ManifestError(f"key 'system': expected one of {SYSTEMS}, got {data['system']!r}")
    if data["action_form"] not in ACTION_FORMS:
        raise ManifestError(f"key 'action_form': expected one of {ACTION_FORMS}, "
                            f"got {data['action_form']!r}")
    if not isinstance(data["homogeneous"], bool):
        raise ManifestError("key 'homogeneous': expected true or false")
    obs = data["observation"]
    if (not isinstance(obs, list) or not obs
            or not all(isinstance(o, str) and o for o in obs)):
        raise ManifestError("key 'observation': expected a non-empty list of names")
    sp = data["sample_period_s"]
    sample_period = None if sp is None else _num("sample_period_s", sp, positive=True)
    if not data["homogeneous"] and sample_period is None:
        raise ManifestError("key 'sample_period_s': required for a non-homogeneous policy")
    nominal = {k: _num(f"nominal.{k}", v) for k, v in
               _mapping("nominal", data["nominal"], NOMINAL_KEYS).items()}
    validity: dict[str, tuple[float, float]] = {}
    for k, v in _mapping("validity", data["validity"], VALIDITY_KEYS).items():
        if not isinstance(v, list | tuple) or len(v) != 2:
            raise ManifestError(f"key 'validity.{k}': expected [lo, hi]")
        lo, hi = _num(f"validity.{k}", v[0]), _num(f"validity.{k}", v[1])
        if lo > hi:
            raise ManifestError(f"key 'validity.{k}': lo > hi ({lo} > {hi})")
        validity[k] = (lo, hi)
    network = _mapping("network", data["network"], NETWORK_KEYS)
    hidden = network.get("hidden")
    if (not isinstance(hidden, list) or len(hidden) != 2
            or not all(isinstance(h, int) and h > 0 for h in hidden)):
        raise ManifestError("key 'network.hidden': expected two positive integers")
    if network.get("weights", WEIGHTS_FILE) != WEIGHTS_FILE:
        raise ManifestError(f"key 'network.weights': expected {WEIGHTS_FILE!r}")
    return PolicyManifest(
        schema_version=SCHEMA_VERSION, name=data["name"], system=data["system"],
        action_form=data["action_form"], homogeneous=data["homogeneous"],
        observation=tuple(obs),
        action_limit_nd=_num("action_limit_nd", data["action_limit_nd"], positive=True),
        dt_tau=_num("dt_tau", data["dt_tau"], positive=True), sample_period_s=sample_period,
        nominal=MappingProxyType(nominal), validity=MappingProxyType(validity),
        task=MappingProxyType(_mapping("task", data["task"], TASK_KEYS)),
        network=MappingProxyType(network),
        training=MappingProxyType(_mapping("training", data["training"], TRAINING_KEYS)),
        final_evaluation=MappingProxyType(_mapping("final_evaluation",
                                                   data["final_evaluation"], None)),
    )


def load_manifest(artifact_dir: Path) -> PolicyManifest:
    """Read and validate ``artifact_dir/manifest.yaml``."""
    path = Path(artifact_dir) / MANIFEST_FILE
    try:
        data = yaml.safe_load(path.read_text())
    except (OSError, UnicodeDecodeError) as exc:
        raise ManifestError(f"{path}: cannot read ({exc})") from exc
    except yaml.YAMLError as exc:
        raise ManifestError(f"{path}: not valid YAML ({exc})") from exc
    try:
        return manifest_from_dict(data)
    except ManifestError as exc:
        raise ManifestError(f"{path}: {exc}") from exc


def load_layers(artifact_dir: Path, manifest: PolicyManifest) -> list[tuple[NDArray[np.float32],
                                                                           NDArray[np.float32]]]:
    """The three (weight, bias) pairs, checked against the manifest's shapes."""
    path = Path(artifact_dir) / WEIGHTS_FILE
    with np.load(path, allow_pickle=False) as npz:
        arrays = {k: np.asarray(npz[k]) for k in npz.files}
    h0, h1 = manifest.network["hidden"]
    n_obs = len(manifest.observation)
    shapes = {"w0": (n_obs, h0), "b0": (h0,), "w1": (h0, h1), "b1": (h1,), "w2": (h1, None),
              "b2": (None,)}
    layers = []
    for i in range(3):
        pair = []
        for key in (f"w{i}", f"b{i}"):
            if key not in arrays:
                raise ManifestError(f"{path}: array '{key}' missing")
            a = arrays[key]
            want = shapes[key]
            if a.ndim != len(want) or any(w is not None and s != w for s, w in zip(a.shape, want,
                                                                                   strict=True)):
                raise ManifestError(f"{path}: array '{key}' has shape {a.shape}, expected {want}")
            if not np.all(np.isfinite(a)):
                raise ManifestError(f"{path}: array '{key}' holds non-finite values")
            pair.append(np.ascontiguousarray(a, dtype=np.float32))
        layers.append((pair[0], pair[1]))
    if layers[2][0].shape[1] != layers[2][1].shape[0]:
        raise ManifestError(f"{path}: arrays 'w2' and 'b2' disagree on the action size")
    return layers


def save_artifact(artifact_dir: Path, manifest: PolicyManifest,
                  layers: Mapping[str, NDArray[np.float32]]) -> Path:
    """Write ``actor.npz`` (float32) and ``manifest.yaml``; validates the manifest first."""
    manifest_from_dict(manifest.to_dict())
    out = Path(artifact_dir)
    out.mkdir(parents=True, exist_ok=True)
    arrays: dict[str, Any] = {k: np.asarray(v, dtype=np.float32) for k, v in layers.items()}
    np.savez(out / WEIGHTS_FILE, **arrays)
    (out / MANIFEST_FILE).write_text(yaml.safe_dump(manifest.to_dict(), sort_keys=False))
    load_layers(out, manifest)
    return out

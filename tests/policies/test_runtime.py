"""The numpy runtime against torch, and the manifest's validation."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

from policies.artifacts import (
    SCHEMA_VERSION,
    ManifestError,
    PolicyManifest,
    load_manifest,
    manifest_from_dict,
    save_artifact,
)
from policies.ddpg import Actor
from policies.runtime import Policy, load_policy


def _manifest(n_obs: int, limit: float) -> PolicyManifest:
    return PolicyManifest(
        schema_version=SCHEMA_VERSION, name="random", system="slung-load",
        action_form="acceleration", homogeneous=True,
        observation=("theta", "theta_rate_nd", "x_nd", "x_rate_nd")[:n_obs],
        action_limit_nd=limit, dt_tau=0.0886, sample_period_s=None,
        nominal={"cable_length_m": 0.5}, validity={"cable_length_m": (0.1, 5.0)}, task={},
        network={"hidden": [400, 300], "activation": "relu", "output": "tanh",
                 "weights": "actor.npz"},
        training={"seed": 0}, final_evaluation={})


@pytest.fixture
def random_artifact(tmp_path: Path) -> tuple[Path, Actor]:
    torch.manual_seed(3)
    actor = Actor(4, 1, 0.5)
    # spread the last layer so that tanh is exercised away from zero
    with torch.no_grad():
        actor.l3.weight.mul_(300.0)
    save_artifact(tmp_path / "art", _manifest(4, 0.5), actor.layers_numpy())
    return tmp_path / "art", actor


def test_runtime_matches_torch(random_artifact: tuple[Path, Actor]) -> None:
    path, actor = random_artifact
    pol = load_policy(path)
    assert isinstance(pol, Policy)
    rng = np.random.default_rng(0)
    obs = rng.normal(0.0, 2.0, (500, 4)).astype(np.float32)
    with torch.no_grad():
        ref = actor(torch.from_numpy(obs)).numpy().astype(np.float64)
    single = np.stack([pol.act(o) for o in obs])
    assert single.dtype == np.float64 and single.shape == (500, 1)
    np.testing.assert_allclose(single, ref, atol=1e-6, rtol=0)
    np.testing.assert_allclose(pol.act_batch(obs), ref, atol=1e-6, rtol=0)
    assert np.abs(ref).max() > 0.1  # the test is not trivially near zero
    assert np.abs(single).max() <= 0.5


@pytest.mark.parametrize(("n_act", "limit"), [(1, 30.0), (2, 1.5)])
def test_runtime_matches_torch_in_units_of_the_limit(tmp_path: Path, n_act: int,
                                                     limit: float) -> None:
    torch.manual_seed(n_act)
    actor = Actor(2, n_act, limit)
    with torch.no_grad():
        actor.l3.weight.mul_(60.0)
    m = dataclasses.replace(_manifest(2, limit), system="pendulum", action_form="torque")
    save_artifact(tmp_path / "a", m, actor.layers_numpy())
    pol = load_policy(tmp_path / "a")
    obs = np.random.default_rng(1).normal(0.0, 2.0, (300, 2)).astype(np.float32)
    with torch.no_grad():
        ref = actor(torch.from_numpy(obs)).numpy().astype(np.float64)
    single = np.stack([pol.act(o) for o in obs])
    assert single.shape == (300, n_act)
    np.testing.assert_allclose(single / limit, ref / limit, atol=1e-6, rtol=0)
    assert np.abs(ref / limit).max() > 0.3


def test_act_returns_fresh_arrays(random_artifact: tuple[Path, Actor]) -> None:
    pol = load_policy(random_artifact[0])
    a = pol.act(np.zeros(4))
    b = pol.act(np.ones(4))
    assert a is not b and not np.shares_memory(a, b)


def test_act_rejects_bad_observations(random_artifact: tuple[Path, Actor]) -> None:
    """Bad observations raise and leave the preallocated buffers (with the constant 1 the
    biases ride on) as they were: the next action is the one of a fresh policy."""
    pol = load_policy(random_artifact[0])
    good = np.array([0.3, -0.2, 0.1, 0.4])
    before = pol.act(good)
    for bad in (np.zeros(3), np.zeros(5), [1.0, 2.0, "x", 3.0]):
        with pytest.raises(ValueError, match="4 numbers"):
            pol.act(bad)
    for bad in ([0.0, np.nan, 0.0, 0.0], [np.inf, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, -np.inf]):
        with pytest.raises(ValueError, match="non-finite"):
            pol.act(np.array(bad))
    np.testing.assert_array_equal(pol.act(good), before)
    np.testing.assert_array_equal(before, load_policy(random_artifact[0]).act(good))


def test_runtime_does_not_import_torch() -> None:
    import subprocess
    import sys

    code = ("import sys, policies.runtime, policies.artifacts; "
            "sys.exit(1 if 'torch' in sys.modules else 0)")
    assert subprocess.run([sys.executable, "-c", code], check=False).returncode == 0


def test_manifest_round_trip(random_artifact: tuple[Path, Actor]) -> None:
    m = load_manifest(random_artifact[0])
    assert m == manifest_from_dict(m.to_dict())
    assert m.validity["cable_length_m"] == (0.1, 5.0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        m.dt_tau = 1.0  # type: ignore[misc]


@pytest.mark.parametrize(
    ("edit", "key"),
    [
        (lambda d: d.update(colour="red"), "colour"),
        (lambda d: d.pop("dt_tau"), "dt_tau"),
        (lambda d: d.update(dt_tau=-1.0), "dt_tau"),
        (lambda d: d.update(system="boat"), "system"),
        (lambda d: d["validity"].update(wind=[0, 1]), "validity.wind"),
        (lambda d: d["validity"].update(cable_length_m=[2.0, 1.0]), "validity.cable_length_m"),
        (lambda d: d["nominal"].update(cable_length_m="long"), "nominal.cable_length_m"),
        (lambda d: d.update(homogeneous=False), "sample_period_s"),
        (lambda d: d.update(schema_version=99), "schema_version"),
    ],
)
def test_manifest_errors_name_the_key(random_artifact: tuple[Path, Actor], edit, key: str) -> None:  # type: ignore[no-untyped-def]
    path = random_artifact[0] / "manifest.yaml"
    data = yaml.safe_load(path.read_text())
    edit(data)
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ManifestError, match=f"'{key}'"):
        load_policy(random_artifact[0])


def test_weights_shape_checked(random_artifact: tuple[Path, Actor]) -> None:
    path = random_artifact[0]
    with np.load(path / "actor.npz") as npz:
        arrays = dict(npz)
    arrays["w1"] = arrays["w1"][:, :10]
    np.savez(path / "actor.npz", **arrays)
    with pytest.raises(ManifestError, match="'w1'"):
        load_policy(path)


def test_unknown_policy_name() -> None:
    with pytest.raises(FileNotFoundError):
        load_policy("no_such_policy_anywhere")


def test_limit_blas_threads_sets_and_restores_numpy_blas() -> None:
    """The daemon's one BLAS thread: numpy's BLAS reports 1 under the limit, its own
    count after ``restore_original_limits``; a count below 1 is refused."""
    from threadpoolctl import threadpool_info

    from policies.runtime import limit_blas_threads

    def counts() -> list[int]:
        return [b["num_threads"] for b in threadpool_info() if b["user_api"] == "blas"]

    before = counts()
    assert before, "numpy's BLAS is not visible to threadpoolctl"
    limiter = limit_blas_threads(1)
    try:
        assert counts() == [1] * len(before)
    finally:
        limiter.restore_original_limits()
    assert counts() == before
    for bad in (0, -1, 1.5, True):
        with pytest.raises(ValueError, match="BLAS threads"):
            limit_blas_threads(bad)  # type: ignore[arg-type]

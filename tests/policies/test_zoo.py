"""Every shipped artifact loads, describes how it was made, and passes a quick evaluation."""

from __future__ import annotations

import re

import numpy as np
import pytest

from policies.evaluation import (
    pendulum_grid,
    pendulum_summary,
    slung_load_lengths,
    spec_from_policy,
)
from policies.runtime import load_policy, zoo_dir

EXPECTED = ("pendulum", "pendulum_dr", "slung_load_force", "slung_load_accel", "slung_load_plain",
            "slung_load_dr")
SHIPPED = sorted(p.name for p in zoo_dir().iterdir() if (p / "manifest.yaml").is_file())


def _need(name: str) -> None:
    if name not in SHIPPED:
        pytest.fail(f"artifact {name!r} is not shipped under {zoo_dir()}")


def test_all_artifacts_are_shipped() -> None:
    assert set(EXPECTED) <= set(SHIPPED)


@pytest.mark.parametrize("name", SHIPPED)
def test_artifact_describes_itself(name: str) -> None:
    pol = load_policy(name)
    m = pol.manifest
    assert m.name == name
    assert str(m.training["command"]).startswith("policies train ")
    assert isinstance(m.training["seed"], int)
    assert re.fullmatch(r"[0-9a-f]{40}", str(m.training["git_commit"]))
    assert m.training["wall_time_s"] > 0 and m.final_evaluation
    assert len(m.observation) == pol.n_obs
    files = {p.name for p in (zoo_dir() / name).iterdir()}
    assert files <= {"manifest.yaml", "actor.npz", "train_log.csv"}, files
    assert m.homogeneous == (name in ("pendulum", "slung_load_force", "slung_load_accel"))


def test_pendulum_quick_grid() -> None:
    _need("pendulum")
    spec = spec_from_policy(load_policy("pendulum"))
    pts = [*pendulum_grid(spec, [0.5, 2.0], [1.0, 20.0])]
    assert all(p.success for p in pts), pts
    assert pendulum_summary(pts)["ts_itae_spread"] < 0.01


def test_pendulum_dr_quick_grid_runs() -> None:
    _need("pendulum_dr")
    pts = pendulum_grid(spec_from_policy(load_policy("pendulum_dr")), [0.5, 2.5], [6.0, 8.0])
    assert all(np.isfinite(p.ts_itae) and p.peak_torque_nm <= 30.0 * p.mass_kg * p.length_m
               / 9.81 + 1e-9 for p in pts)


@pytest.mark.parametrize("name", ["slung_load_accel", "slung_load_force"])
def test_homogeneous_slung_load_reaches_the_target_at_every_length(name: str) -> None:
    _need(name)
    pts = slung_load_lengths(spec_from_policy(load_policy(name)), [0.3, 0.5, 1.0, 2.0])
    d = np.array([p.closest_approach_nd for p in pts])
    # regression bound on what the shipped policies reach (0.085 l accel, 0.18 l force),
    # and the homogeneity: the same normalized closest approach at every cable length
    assert d.max() < 0.2, d
    np.testing.assert_allclose(d, d[0], atol=1e-6)


def test_plain_slung_load_works_at_its_length() -> None:
    _need("slung_load_plain")
    (p,) = slung_load_lengths(spec_from_policy(load_policy("slung_load_plain")), [0.5])
    assert p.closest_approach_nd < 0.1


def test_dr_slung_load_runs_inside_its_range() -> None:
    _need("slung_load_dr")
    pts = slung_load_lengths(spec_from_policy(load_policy("slung_load_dr")), [0.3, 1.0])
    assert all(np.isfinite(p.closest_approach_m) for p in pts)

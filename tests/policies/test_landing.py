"""The first-swing point of the shipped homogeneous policy, against the evaluation's metric."""

from __future__ import annotations

import math

import pytest

from policies.evaluation import slung_load_rollout, spec_from_policy
from policies.landing import first_swing_point
from policies.runtime import load_policy, zoo_dir


@pytest.mark.parametrize("name", ["slung_load_accel", "slung_load_force"])
def test_first_swing_point_agrees_with_the_evaluation(name):
    if not (zoo_dir() / name / "manifest.yaml").exists():
        pytest.skip(f"{name} is not shipped")
    pol = load_policy(name)
    p = first_swing_point(pol)
    ev = slung_load_rollout(spec_from_policy(pol), 0.5)
    # two implementations of the same closest approach (the evaluation's and this module's)
    assert p.miss_nd == pytest.approx(ev.closest_approach_nd, abs=1e-6)
    target = (1.5 + math.sin(math.pi / 4), math.cos(math.pi / 4))
    assert math.hypot(p.along_nd - target[0], p.down_nd - target[1]) == pytest.approx(p.miss_nd)
    assert 0.0 < p.tau < 10.0


def test_refuses_a_baseline():
    if not (zoo_dir() / "slung_load_plain" / "manifest.yaml").exists():
        pytest.skip("slung_load_plain is not shipped")
    with pytest.raises(ValueError, match="homogeneous"):
        first_swing_point(load_policy("slung_load_plain"))

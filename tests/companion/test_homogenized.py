"""The homogenized policy: Theorem 2's state, time and control scaling around a real artifact."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from companion.homogenized import PhysicalParams, PolicyLoadError, PolicyRunner, load_artifact
from companion.setpoints import driver_load_accel
from companion.supervisor import AbortReason
from policies.models import (
    G_M_S2,
    DriverLoadParams,
    driver_load_accel_rhs,
    driver_load_rhs,
    rk4_step,
)
from tests.companion.conftest import make_artifact, make_estimate

PHYS = PhysicalParams(drone_mass_kg=0.85, load_mass_kg=0.062)
AXIS = np.array([1.0, 0.0, 0.0])
ORIGIN = np.array([0.0, 0.0, -1.5])


def _fly(
    runner: PolicyRunner, l_m: float, frame_dt_s: float, n_frames: int, force: bool
) -> tuple[np.ndarray, np.ndarray]:
    """Closed loop on the driver-load with exact state estimates; states at every frame."""
    p = DriverLoadParams(M_kg=0.85, m_kg=0.062, l_m=l_m)
    x = np.array([[0.05, 0.0, 0.0, 0.0]])
    state = runner.begin(0.0, ORIGIN, l_m)
    xs, us = [], []
    for k in range(n_frames):
        t = k * frame_dt_s
        th, thd, pos, vel = x[0]
        est = make_estimate(
            t,
            pos=(pos, 0.0, -1.5),
            vel=(vel, 0.0, 0.0),
            swing=(th, 0.0),
            swing_rate=(thd, 0.0),
            cable_length_m=l_m,
        )
        state, cmd = runner.step(state, est, AXIS)
        xs.append(x[0].copy())
        us.append(cmd.u_nd)
        if force:
            x = rk4_step(driver_load_rhs, x, np.array([cmd.force_n]), frame_dt_s, p, substeps=2)
        else:
            x = rk4_step(
                driver_load_accel_rhs, x, np.array([cmd.accel_m_s2]), frame_dt_s, p, substeps=2
            )
    return np.array(xs), np.array(us)


@pytest.mark.parametrize("form", ["acceleration", "force"])
def test_theorem2_same_normalized_response_at_two_cable_lengths(tmp_path: Path, form: str) -> None:
    """l = 0.5 m and 2 m: sample periods of 5 and 10 frames; z(tau) agrees to round-off."""
    art = make_artifact(tmp_path, action_form=form, gain=40.0)
    runner = load_artifact(art.name, PHYS, zoo=tmp_path)
    assert runner.sample_period_s(0.5) == pytest.approx(0.02)
    assert runner.sample_period_s(2.0) == pytest.approx(0.04)
    dt = 0.004
    short, u_short = _fly(runner, 0.5, dt, 600, force=form == "force")
    long, u_long = _fly(runner, 2.0, 2 * dt, 600, force=form == "force")  # same tau grid
    assert np.abs(u_short).max() > 0.05  # the policy actually acts
    scale = {0.5: np.array([1, math.sqrt(0.5 / G_M_S2), 1 / 0.5, 1 / math.sqrt(0.5 * G_M_S2)]),
             2.0: np.array([1, math.sqrt(2.0 / G_M_S2), 1 / 2.0, 1 / math.sqrt(2.0 * G_M_S2)])}  # fmt: skip
    np.testing.assert_allclose(short * scale[0.5], long * scale[2.0], atol=1e-9)
    np.testing.assert_allclose(u_short, u_long, atol=1e-12)


def test_fixed_period_breaks_it(tmp_path: Path) -> None:
    """The control: the same policy sampled every 5 frames at both lengths does not agree."""
    art = make_artifact(tmp_path, gain=40.0)
    runner = load_artifact(art.name, PHYS, zoo=tmp_path)
    short, _ = _fly(runner, 0.5, 0.004, 600, force=False)
    runner_fixed = load_artifact(art.name, PHYS, zoo=tmp_path)
    runner_fixed.sample_period_s = lambda _l: 0.02  # type: ignore[method-assign]
    long, _ = _fly(runner_fixed, 2.0, 0.008, 600, force=False)
    assert np.abs(short[:, 0] - long[:, 0]).max() > 1e-4  # vs 1e-9 when the period scales


def test_hold_between_samples_and_skip_after_a_gap(tmp_path: Path) -> None:
    calls: list[np.ndarray] = []

    def act(z: np.ndarray) -> np.ndarray:
        calls.append(z.copy())
        return np.array([0.1 * len(calls)])

    art = make_artifact(tmp_path)
    manifest = load_artifact(art.name, PHYS, zoo=tmp_path).manifest
    runner = PolicyRunner(manifest, act, PHYS)
    state = runner.begin(1.0, ORIGIN, 0.5)  # period 0.02 s = 5 frames
    sampled = []
    for k in range(11):
        state, cmd = runner.step(state, make_estimate(1.0 + k * 0.004, pos=(0.1, 0.0, -1.5)), AXIS)
        sampled.append(cmd.sampled)
    assert sampled == [True, False, False, False, False, True, False, False, False, False, True]
    assert (
        len(calls) == 3
        and cmd.u_nd == pytest.approx(0.3)
        and cmd.accel_m_s2 == pytest.approx(0.3 * G_M_S2)
    )
    np.testing.assert_allclose(calls[0], [0.0, 0.0, 0.1 / 0.5, 0.0])
    state, cmd = runner.step(
        state, make_estimate(1.0 + 0.5, pos=(0.1, 0.0, -1.5)), AXIS
    )  # 0.5 s gap
    assert cmd.sampled and cmd.sample_index == 25 and len(calls) == 4


def test_saturation_in_normalized_units_and_non_finite_input(tmp_path: Path) -> None:
    art = make_artifact(tmp_path, action_form="force", action_limit_nd=7.0)
    manifest = load_artifact(art.name, PHYS, zoo=tmp_path).manifest
    runner = PolicyRunner(manifest, lambda z: np.array([1e3]), PHYS)
    state = runner.begin(0.0, ORIGIN, 0.8)
    _, cmd = runner.step(state, make_estimate(0.0, cable_length_m=0.8), AXIS)
    assert cmd.u_nd == 7.0
    assert cmd.force_n == pytest.approx(0.062 * G_M_S2 * 7.0)  # F = m g u_nd, limit scaled too
    assert cmd.accel_m_s2 == pytest.approx(
        driver_load_accel(cmd.force_n, 0.0, 0.0, 0.85, 0.062, 0.8)
    )
    assert cmd.fault == ""
    for bad in (math.nan, math.inf):
        nan_runner = PolicyRunner(manifest, lambda z, bad=bad: np.array([bad]), PHYS)
        _, cmd = nan_runner.step(nan_runner.begin(0.0, ORIGIN, 0.8), make_estimate(0.0), AXIS)
        assert cmd.u_nd == 0.0 and math.isfinite(cmd.force_n) and math.isfinite(cmd.accel_m_s2)
        assert cmd.fault.startswith("non-finite action")  # the supervisor aborts the swing on it
    calls: list[np.ndarray] = []
    spy = PolicyRunner(manifest, lambda z: calls.append(z) or np.array([1.0]), PHYS)
    state, cmd = spy.step(
        spy.begin(0.0, ORIGIN, 0.8), make_estimate(0.0, pos=(math.nan, 0, 0)), AXIS
    )
    assert cmd.u_nd == 0.0 and not calls  # a non-finite observation never reaches the network
    assert cmd.fault.startswith("non-finite observation")
    _, held = spy.step(state, make_estimate(0.001, pos=(math.nan, 0, 0)), AXIS)
    assert not held.sampled and held.fault == ""  # refused once, at its sample


def test_acceleration_form_force_is_the_model_inverse(tmp_path: Path) -> None:
    art = make_artifact(tmp_path)
    runner = load_artifact(art.name, PHYS, zoo=tmp_path)
    est = make_estimate(0.0, swing=(0.3, 0.0), swing_rate=(-1.2, 0.0))
    a, f = runner.command(0.2, est, 0.6)
    assert a == pytest.approx(0.2 * G_M_S2)
    assert driver_load_accel(f, 0.3, -1.2, 0.85, 0.062, 0.6) == pytest.approx(a, rel=1e-12)


def test_validity_checks_name_the_problem(tmp_path: Path) -> None:
    art = make_artifact(
        tmp_path,
        action_form="force",
        validity={"cable_length_m": (0.3, 1.0), "mass_ratio": (0.062 / 0.912, 0.062 / 0.912)},
    )
    runner = load_artifact(art.name, PHYS, zoo=tmp_path)
    assert runner.check(0.5, PHYS.mass_ratio) is None  # [mu, mu] admits mu
    bad = runner.check(1.5, PHYS.mass_ratio)
    assert (
        bad is not None
        and bad[0] is AbortReason.CABLE_OUT_OF_RANGE
        and "[0.300, 1.000] m, measured 1.500 m" in bad[1]
    )
    bad = runner.check(0.5, 0.2)
    assert bad is not None and bad[0] is AbortReason.MASS_RATIO_OUT_OF_RANGE and "0.2000" in bad[1]
    bad = runner.check(math.nan, PHYS.mass_ratio)
    assert bad is not None and bad[0] is AbortReason.CABLE_UNMEASURED
    assert runner.validity_range(0.1).cable_length_m == pytest.approx((0.37, 0.93))
    assert runner.check(0.32, PHYS.mass_ratio, margin=0.1) is not None
    assert runner.target_offset_nd == pytest.approx((1.5 + math.sqrt(0.5), math.sqrt(0.5)))


def test_baseline_observes_physical_values_at_its_fixed_period(tmp_path: Path) -> None:
    art = make_artifact(tmp_path, name="tiny_plain", homogeneous=False)
    runner = load_artifact(art.name, PHYS, zoo=tmp_path)
    assert runner.sample_period_s(0.5) == runner.sample_period_s(2.0) == 0.02
    state = runner.begin(0.0, ORIGIN, 1.0)
    est = make_estimate(
        0.0, pos=(0.3, 0.0, -1.5), vel=(0.2, 0, 0), swing=(0.1, 0), swing_rate=(0.4, 0)
    )
    np.testing.assert_allclose(
        runner.observe(est, state, AXIS, (2.2, 0.7)), [0.1, 0.4, 0.3, 0.2, 2.2, 0.7]
    )


def test_refuses_artifacts_it_cannot_fly(tmp_path: Path) -> None:
    with pytest.raises(PolicyLoadError, match="no policy artifact"):
        load_artifact("missing", PHYS, zoo=tmp_path)
    art = make_artifact(tmp_path)
    manifest = load_artifact(art.name, PHYS, zoo=tmp_path).manifest
    from dataclasses import replace

    with pytest.raises(PolicyLoadError, match="pendulum"):
        PolicyRunner(replace(manifest, system="pendulum"), lambda z: z, PHYS)
    with pytest.raises(PolicyLoadError, match="unknown to the companion"):
        PolicyRunner(replace(manifest, observation=("theta", "wind")), lambda z: z, PHYS)
    with pytest.raises(PolicyLoadError, match="torque"):
        PolicyRunner(replace(manifest, action_form="torque"), lambda z: z, PHYS)

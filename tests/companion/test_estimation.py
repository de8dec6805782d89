"""Estimation: filters on mocap time, swing angles in the paper's convention, validity flags."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from companion.estimation import (
    AlphaBetaState,
    EstimationParams,
    EstimatorState,
    abg_gains,
    alpha_beta_update,
    critical_beta,
    estimate_update,
    quat_to_rot,
    swing_angles,
    tilt_rad,
)
from policies.models import DriverLoadParams, driver_load_accel_rhs, rk4_step

DT = 1.0 / 250.0
Q0 = np.array([1.0, 0.0, 0.0, 0.0])


@pytest.mark.parametrize("gains", [(0.35, critical_beta(0.35), 0.0), abg_gains(0.3)])
def test_alpha_beta_tracks_a_ramp_exactly(gains: tuple[float, float, float]) -> None:
    state: AlphaBetaState | None = None
    for k in range(400):
        t = k * DT
        state = alpha_beta_update(state, np.array([0.3 * t + 1.0]), t, gains, 0.1)
    assert state is not None
    assert state.v[0] == pytest.approx(0.3, abs=1e-6)
    assert state.x[0] == pytest.approx(0.3 * 399 * DT + 1.0, abs=1e-8)


def test_abg_tracks_a_parabola_without_lag() -> None:
    state: AlphaBetaState | None = None
    for k in range(600):
        t = k * DT
        state = alpha_beta_update(state, np.array([2.0 * t * t]), t, abg_gains(0.3), 0.1)
    assert state is not None
    assert state.v[0] == pytest.approx(4.0 * 599 * DT, abs=1e-6)
    assert state.a[0] == pytest.approx(4.0, abs=1e-6)
    with pytest.raises(ValueError):
        abg_gains(1.0)


def test_alpha_beta_restarts_after_a_gap_or_time_going_back() -> None:
    s = alpha_beta_update(None, np.array([0.0]), 0.0, (0.5, 0.1, 0.0), 0.1)
    s = alpha_beta_update(s, np.array([1.0]), 0.004, (0.5, 0.1, 0.0), 0.1)
    assert s.v[0] != 0.0
    gap = alpha_beta_update(s, np.array([5.0]), 1.0, (0.5, 0.1, 0.0), 0.1)
    assert gap.x[0] == 5.0 and gap.v[0] == 0.0 and gap.n_updates == 1
    back = alpha_beta_update(s, np.array([2.0]), 0.001, (0.5, 0.1, 0.0), 0.1)
    assert back.x[0] == 2.0 and back.v[0] == 0.0


@given(st.floats(-1.4, 1.4), st.floats(-1.4, 1.4))
def test_swing_angles_invert_the_paper_convention(theta_a: float, yaw: float) -> None:
    """n = -sin(theta) e_a + cos(theta) e_z gives back theta along any horizontal axis."""
    axis = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    n = -math.sin(theta_a) * axis + math.cos(theta_a) * np.array([0.0, 0.0, 1.0])
    ang = swing_angles(n, axis)
    assert ang[0] == pytest.approx(theta_a, abs=1e-12)
    assert ang[1] == pytest.approx(0.0, abs=1e-12)


def test_across_axis_is_east_for_a_north_axis_and_behind_is_positive() -> None:
    axis = np.array([1.0, 0.0, 0.0])
    s = math.sin(0.2)
    n = np.array([0.0, -s, math.cos(0.2)])  # load west of the drone = behind along east
    assert swing_angles(n, axis)[1] == pytest.approx(0.2)


def _run(
    params: EstimationParams, frames: list[tuple[float, np.ndarray | None, np.ndarray | None]]
):
    state = EstimatorState()
    est = None
    for t, dp, lp in frames:
        state, est = estimate_update(state, t, dp, None if dp is None else Q0, lp, params)
    return state, est


def test_swing_rate_follows_the_driver_load_model() -> None:
    """The drone accelerates forward: the load lags (theta > 0) and the rates match the model."""
    p = DriverLoadParams(l_m=0.5)
    x = np.zeros((1, 4))
    frames = []
    truth = []
    for k in range(300):
        t = k * DT
        a = 2.0 if t < 0.3 else 0.0
        drone = np.array([x[0, 2], 0.0, -1.5])
        load = drone + np.array([-p.l_m * math.sin(x[0, 0]), 0.0, p.l_m * math.cos(x[0, 0])])
        frames.append((t, drone, load))
        truth.append(x[0].copy())
        x = rk4_step(driver_load_accel_rhs, x, np.array([a]), DT, p, substeps=2)
    _, est = _run(EstimationParams(), frames)
    assert est is not None and est.swing_valid and est.drone_vel_valid
    th, thd, _, xd = truth[-1]
    assert max(tr[0] for tr in truth) > 0.05  # accelerating forward, the load lags: theta > 0
    assert est.swing_rad[0] == pytest.approx(th, abs=2e-3)
    assert est.swing_rate_rad_s[0] == pytest.approx(thd, abs=0.05)
    assert est.drone_vel_ned_m_s[0] == pytest.approx(xd, abs=0.02)
    assert est.swing_rad[1] == pytest.approx(0.0, abs=1e-9)
    assert est.cable_dir_valid and np.linalg.norm(est.cable_dir_ned) == pytest.approx(1.0)


def test_attachment_offset_is_rotated_by_the_pose() -> None:
    yaw = math.pi / 2
    q = np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])
    params = EstimationParams(attachment_offset_body_m=np.array([0.1, 0.0, 0.05]))
    _, est = estimate_update(EstimatorState(), 0.0, np.array([1.0, 2.0, -1.0]), q, None, params)
    np.testing.assert_allclose(est.attach_ned_m, [1.0, 2.1, -0.95], atol=1e-12)
    assert est.tilt_rad == pytest.approx(0.0, abs=1e-7)


def test_tilt_and_rotation() -> None:
    q = np.array([math.cos(0.15), math.sin(0.15), 0.0, 0.0])  # 0.3 rad roll
    assert tilt_rad(q) == pytest.approx(0.3)
    r = quat_to_rot(q)
    np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-12)
    with pytest.raises(ValueError):
        quat_to_rot(np.zeros(4))


def test_missing_frames_coast_then_go_invalid_and_are_counted() -> None:
    params = EstimationParams(predict_frames=3)
    frames: list[tuple[float, np.ndarray | None, np.ndarray | None]] = []
    for k in range(200):
        d = np.array([0.5 * k * DT, 0.0, -1.0])
        frames.append((k * DT, d, d + np.array([0.0, 0.0, 0.5])))
    state, est = _run(params, frames)
    assert est.drone_valid and est.drone_stale_frames == 0
    for j in range(1, 6):
        t = (199 + j) * DT
        bad = np.array([math.nan, 0.0, 0.0]) if j == 2 else None
        state, est = estimate_update(state, t, bad, Q0, None, params)
        assert est.drone_stale_frames == j and est.load_stale_frames == j
        assert est.drone_valid == (j <= 3)
        # coasting at the filtered velocity
        assert est.drone_pos_ned_m[0] == pytest.approx(0.5 * t, abs=1e-3)
    assert not est.swing_valid
    assert state.last_good_drone_t_s == pytest.approx(199 * DT)
    # back in view: valid again at once
    state, est = estimate_update(
        state, 25 * DT, np.array([0.5 * 25 * DT, 0, -1.0]), Q0, None, params
    )
    assert est.drone_valid and est.drone_stale_frames == 0


def test_nothing_tracked_yet_is_invalid_not_a_crash() -> None:
    _, est = estimate_update(EstimatorState(), 0.0, None, None, None, EstimationParams())
    assert not est.drone_valid and not est.swing_valid and not est.cable_length_valid
    assert np.all(np.isnan(est.drone_pos_ned_m))


def test_cable_length_passes_through_with_its_validity() -> None:
    d = np.array([0.0, 0.0, -1.0])
    _, est = estimate_update(
        EstimatorState(), 0.0, d, Q0, None, EstimationParams(), (0.5, 0.001, True), 0.5, 0.51
    )
    assert (
        est.cable_length_valid and est.cable_length_m == 0.5 and est.cable_length_dynamic_m == 0.51
    )
    _, est = estimate_update(
        EstimatorState(), 0.0, d, Q0, None, EstimationParams(), (-1.0, 0.0, True)
    )
    assert not est.cable_length_valid
    assert est.mass_ratio == pytest.approx(0.062 / 0.912)

"""Setpoints: consistent references, the driver-load acceleration, limits, attitude targets."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from companion.estimation import quat_to_rot, tilt_rad
from companion.setpoints import (
    AttitudeParams,
    Limits,
    PositionTarget,
    Reference,
    TransferGains,
    attitude_setpoint,
    clamp_to_geofence,
    driver_load_accel,
    geofence_breached,
    hold_setpoint,
    limit_position_target,
    limit_tilt_accel,
    reference_step,
    rot_to_quat,
    swing_damping_accel,
    swing_reference_accel,
    thrust_to_attitude,
    trajectory_setpoint,
    transfer_accel,
    transfer_gains_for,
)
from policies.models import (
    G_M_S2,
    DriverLoadParams,
    driver_load_accel_rhs,
    driver_load_rhs,
    rk4_step,
)

AXIS = np.array([1.0, 0.0, 0.0])
LIMITS = Limits(
    fence_min_ned_m=np.array([-3.0, -3.0, -3.0]),
    fence_max_ned_m=np.array([3.0, 3.0, 0.5]),
    margin_m=0.1,
    tilt_max_rad=math.radians(35.0),
)


def _ref(pos: list[float], vel: list[float] | None = None, t: float = 0.0) -> Reference:
    return Reference(np.array(pos, dtype=float), np.array(vel or [0.0, 0.0, 0.0], dtype=float), t)


@given(st.floats(-1.2, 1.2), st.floats(-5, 5), st.floats(-20, 20))
def test_driver_load_accel_equals_the_model(theta: float, rate: float, force: float) -> None:
    p = DriverLoadParams(l_m=0.7)
    x = np.array([[theta, rate, 0.0, 0.0]])
    expected = driver_load_rhs(x, np.array([force]), p)[0, 3]
    assert driver_load_accel(force, theta, rate, 0.85, 0.062, 0.7) == pytest.approx(
        expected, rel=1e-12, abs=1e-12
    )


def test_reference_integration_is_consistent() -> None:
    """Position, velocity and acceleration agree: the reference is the exact integral."""
    ref = _ref([0.0, 0.0, -1.5])
    dt = 0.004
    accel = [2.0 * math.sin(0.7 * k) for k in range(500)]
    for k, a in enumerate(accel):
        ref = reference_step(ref, a * AXIS, (k + 1) * dt)
    v = sum(accel) * dt
    x = sum(a * dt * dt * (len(accel) - k - 0.5) for k, a in enumerate(accel))
    assert ref.vel_ned_m_s[0] == pytest.approx(v, abs=1e-12)
    assert ref.pos_ned_m[0] == pytest.approx(x, abs=1e-12)
    assert ref.pos_ned_m[2] == -1.5
    # time going backwards changes nothing but the stamp
    same = reference_step(ref, AXIS, ref.t_s - 1.0)
    np.testing.assert_array_equal(same.pos_ned_m, ref.pos_ned_m)


def test_swing_reference_holds_the_other_axes() -> None:
    ref = _ref([0.2, 0.1, -1.4], [0.5, 0.05, 0.0])
    acc = swing_reference_accel(1.5, AXIS, ref, np.array([0.0, 0.0, -1.5]), omega_rad_s=2.0)
    assert acc[0] == 1.5
    assert acc[1] == pytest.approx(4.0 * -0.1 - 4.0 * 0.05)
    assert acc[2] == pytest.approx(4.0 * -0.1)


def test_transfer_reaches_the_target_speed_limited() -> None:
    gains = TransferGains(max_speed_m_s=0.8, max_acc_m_s2=2.0, swing_damping=0.0)
    ref = _ref([0.0, 0.0, 0.0])
    target = np.array([2.0, -1.0, -1.5])
    peak = 0.0
    for k in range(2500):
        a = transfer_accel(ref, target, gains)
        assert np.linalg.norm(a) <= 2.0 + 1e-12
        ref = reference_step(ref, a, (k + 1) * 0.004)
        peak = max(peak, float(np.linalg.norm(ref.vel_ned_m_s)))
    np.testing.assert_allclose(ref.pos_ned_m, target, atol=1e-3)
    assert peak <= 0.8 + 0.05


def test_swing_damping_damps_the_pendulum() -> None:
    """Acceleration a = -2 zeta sqrt(g l) theta' on eq:qq2 decays the swing at zeta omega."""
    p = DriverLoadParams(l_m=0.5)
    x = np.array([[0.3, 0.0, 0.0, 0.0]])
    dt = 0.004
    for _ in range(int(3.0 / dt)):
        a = swing_damping_accel(np.array([x[0, 1], 0.0]), AXIS, 0.5, 0.5)[0]
        x = rk4_step(driver_load_accel_rhs, x, np.array([a]), dt, p)
    omega = math.sqrt(G_M_S2 / 0.5)
    assert abs(x[0, 0]) < 0.3 * math.exp(-0.5 * omega * 3.0) * 3.0
    across = swing_damping_accel(np.array([0.0, 1.0]), AXIS, 0.5, 0.5)
    assert across[0] == 0.0 and across[1] < 0.0  # east axis, sign as along


def test_tilt_limit_on_accelerations() -> None:
    a = limit_tilt_accel(np.array([30.0, 0.0, 0.0]), LIMITS)
    assert math.atan2(a[0], G_M_S2 - a[2]) == pytest.approx(math.radians(35.0))
    small = np.array([1.0, -1.0, 0.5])
    np.testing.assert_array_equal(limit_tilt_accel(small, LIMITS), small)


def test_geofence_clamp_stops_outward_motion() -> None:
    sp = PositionTarget(
        np.array([3.5, 0.0, -1.0]), np.array([1.0, 0.3, 0.0]), np.array([2.0, 0.0, 0.0]), 0.0
    )
    out = clamp_to_geofence(sp, LIMITS)
    assert out.pos_ned_m[0] == pytest.approx(2.9)
    assert out.vel_ned_m_s is not None and out.acc_ned_m_s2 is not None
    assert out.vel_ned_m_s[0] == 0.0 and out.vel_ned_m_s[1] == 0.3 and out.acc_ned_m_s2[0] == 0.0
    inward = PositionTarget(np.array([3.5, 0.0, -1.0]), np.array([-1.0, 0.0, 0.0]), None, 0.0)
    assert clamp_to_geofence(inward, LIMITS).vel_ned_m_s[0] == -1.0  # type: ignore[index]
    assert geofence_breached(np.array([0.0, 0.0, 0.6]), LIMITS)
    assert geofence_breached(np.array([math.nan, 0.0, 0.0]), LIMITS)
    assert not geofence_breached(np.array([0.0, 0.0, -1.0]), LIMITS)


def test_every_limited_target_is_inside_and_tilt_bounded() -> None:
    rng = np.random.default_rng(3)
    for _ in range(200):
        ref = _ref(list(rng.uniform(-6, 6, 3)), list(rng.uniform(-3, 3, 3)))
        sp = limit_position_target(trajectory_setpoint(ref, rng.uniform(-30, 30, 3), 0.0), LIMITS)
        assert not geofence_breached(
            sp.pos_ned_m, Limits(LIMITS.fence_min_ned_m + 0.1, LIMITS.fence_max_ned_m - 0.1, 0, 1)
        )
        acc = sp.acc_ned_m_s2
        assert acc is not None
        assert (
            math.hypot(acc[0], acc[1])
            <= max(G_M_S2 - acc[2], 0.1 * G_M_S2) * math.tan(LIMITS.tilt_max_rad) + 1e-9
        )


def test_hold_is_position_only_and_inside() -> None:
    h = hold_setpoint(np.array([9.0, 0.0, -1.0]), 0.3, LIMITS)
    assert h.is_hold and h.vel_ned_m_s is None and h.acc_ned_m_s2 is None
    assert h.pos_ned_m[0] == pytest.approx(2.9) and h.yaw_rad == 0.3


@given(st.floats(-3, 3), st.floats(-3, 3), st.floats(-math.pi, math.pi))
def test_thrust_to_attitude_points_the_body_up_axis_along_thrust(
    fx: float, fy: float, yaw: float
) -> None:
    f = np.array([fx, fy, -9.0])
    q = thrust_to_attitude(f, yaw)
    r = quat_to_rot(q)
    np.testing.assert_allclose(-r[:, 2], f / np.linalg.norm(f), atol=1e-9)
    np.testing.assert_allclose(rot_to_quat(r), q, atol=1e-9)


def test_attitude_setpoint_hover_and_force() -> None:
    p = AttitudeParams(M_kg=0.85, m_kg=0.062, hover_thrust_nd=0.5)
    ref = _ref([0.0, 0.0, -1.5])
    here = np.array([0.0, 0.0, -1.5])
    hover = attitude_setpoint(0.0, AXIS, ref, here, np.zeros(3), 0.0, p, LIMITS)
    assert hover.thrust_nd == pytest.approx(0.5)
    assert tilt_rad(hover.q_wxyz) == pytest.approx(0.0, abs=1e-9)
    fwd = attitude_setpoint(2.0, AXIS, ref, here, np.zeros(3), 0.0, p, LIMITS)
    r = quat_to_rot(fwd.q_wxyz)
    assert -r[0, 2] > 0  # thrust tilted forward
    assert math.tan(tilt_rad(fwd.q_wxyz)) == pytest.approx(2.0 / (0.912 * G_M_S2))
    big = attitude_setpoint(50.0, AXIS, ref, here, np.zeros(3), 0.0, p, LIMITS)
    assert tilt_rad(big.q_wxyz) == pytest.approx(math.radians(35.0))
    # below the reference: more thrust (hold the altitude), no along-axis hold term
    low = attitude_setpoint(
        0.0, AXIS, ref, here + np.array([0.5, 0.0, 0.1]), np.zeros(3), 0.0, p, LIMITS
    )
    assert low.thrust_nd > 0.5
    assert tilt_rad(low.q_wxyz) == pytest.approx(0.0, abs=1e-9)


def _settle_amplitude(gains: TransferGains, l_m: float, seconds: float) -> float:
    """The largest swing over the last 2 periods when the drone flies the transfer reference
    to where it already is (eq:qq2, acceleration input) from a 0.12 rad swing."""
    p = DriverLoadParams(l_m=l_m)
    x = np.array([[0.12, 0.0, 0.0, 0.0]])
    dt, period = 0.004, 2.0 * math.pi * math.sqrt(l_m / G_M_S2)
    tail = []
    for k in range(int(seconds / dt)):
        ref = _ref([x[0, 2], 0.0, 0.0], [x[0, 3], 0.0, 0.0])
        extra = swing_damping_accel(np.array([x[0, 1], 0.0]), AXIS, l_m, gains.swing_damping)
        a = transfer_accel(ref, np.zeros(3), transfer_gains_for(gains, l_m), extra)[0]
        x = rk4_step(driver_load_accel_rhs, x, np.array([a]), dt, p)
        if k * dt >= seconds - 2.0 * period:
            tail.append(abs(float(x[0, 0])))
    return max(tail)


def test_transfer_gains_keep_the_swing_damping_at_any_cable_length() -> None:
    gains = TransferGains()
    # the reference's pull is capped at 0.35 sqrt(g/l): 1.55 rad/s at 0.5 m, 0.77 at 2 m
    assert transfer_gains_for(gains, 0.3).omega_rad_s == gains.omega_rad_s
    assert transfer_gains_for(gains, 0.5).omega_rad_s == pytest.approx(0.35 * math.sqrt(G_M_S2 / 0.5))
    assert transfer_gains_for(gains, 2.0).omega_rad_s == pytest.approx(0.35 * math.sqrt(G_M_S2 / 2.0))
    assert transfer_gains_for(TransferGains(swing_damping=0.0), 2.0).omega_rad_s == gains.omega_rad_s
    assert transfer_gains_for(gains, math.nan) is gains
    # in normalized time the settling is the same for 0.5 m and 2 m (homogeneous) ...
    short = _settle_amplitude(gains, 0.5, 10.0 * 2.0 * math.pi * math.sqrt(0.5 / G_M_S2))
    long = _settle_amplitude(gains, 2.0, 10.0 * 2.0 * math.pi * math.sqrt(2.0 / G_M_S2))
    assert long < 0.01 and short < 0.01
    # ... where an uncapped 1.6 rad/s reference near the 2 m pendulum's 2.2 rad/s cancels it
    uncapped = TransferGains(omega_per_swing=math.inf)
    assert _settle_amplitude(uncapped, 2.0, 10.0 * 2.0 * math.pi * math.sqrt(2.0 / G_M_S2)) > 3 * long

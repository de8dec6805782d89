"""``sitl_mock``'s physics against ``policies``' driver-load model (eq:qq1 / eq:qq2), restricted to a plane.

The two were written independently (the mock imports nothing from
``policies``), so agreement here checks both. Two comparisons:

1. **Force input** (Theorem 2's setting): the same horizontal force ``F(t)``
   on the drone, altitude held. The mock gets the thrust vector ``(F, 0, f_z)``
   with ``f_z`` from ``policies.models.altitude_hold_thrust`` evaluated on the
   mock's own state once per 4 ms frame, no attitude lag, no drag;
   ``policies`` integrates ``driver_load_rhs``. The one modelling difference is
   that the mock holds that thrust over the frame (zero-order hold) while
   eq:qq1/qq2 keep the altitude exactly, so the disagreement must be small
   and shrink with the frame: the test measures it at 4 ms and 2 ms.
2. **Acceleration input** (the product's mode): the full QDrone mock, its
   cascaded controller flying an acceleration-feed-forward move with the
   attitude lag and delay on; ``driver_load_accel_rhs`` is driven by the
   acceleration the mock's drone actually had. eq:qq2 is then pure kinematics
   (no mass appears), so the load angle must follow; what is left is the
   drone's small vertical acceleration and the load's drag, bounded below.
   Driven by the *commanded* acceleration instead, the error is the
   autopilot's tracking lag, which the test measures and reports.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from policies import models as pm
from sitl_mock.control import CascadedController, Setpoint
from sitl_mock.geometry import q_from_body_z_yaw
from sitl_mock.physics import AttitudeCommand, PhysicsState, SlungLoadPhysics, hover_state
from sitl_mock.vehicle_config import VehicleConfig

FRAME_S = 0.004


def _theta(s: PhysicsState) -> tuple[float, float]:
    """The paper's swing angle and rate: load at (x - l sin th) horizontally, l cos th below."""
    d = s.load_pos_ned_m - s.drone_pos_ned_m
    w = s.load_vel_ned_m_s - s.drone_vel_ned_m_s
    th = math.atan2(-d[0], d[2])
    l = float(np.hypot(d[0], d[2]))
    thd = -(math.cos(th) * w[0] + math.sin(th) * w[2]) / l
    return th, thd


def _ideal(cfg: VehicleConfig) -> VehicleConfig:
    d, ld = cfg.drone, cfg.load
    return replace(
        cfg,
        drone=replace(
            d, attitude_time_constant_s=0.0, attitude_delay_s=0.0, thrust_time_constant_s=0.0,
            drag_linear_n_s_m=0.0, drag_quadratic_n_s2_m2=0.0, max_tilt_deg=89.0, thrust_to_weight=4.0,
        ),
        load=replace(ld, drag_quadratic_n_s2_m2=0.0),
    )


def _force_n(t_s: float) -> float:
    """A push forward, a brake, then coast: excites a large swing (~0.3 rad)."""
    if t_s < 0.6:
        return 2.0
    if t_s < 1.2:
        return -2.0
    return 0.0


def _force_input_error(frame_s: float, t_end_s: float = 4.0) -> tuple[float, float, float]:
    """Max |theta|, |x| difference and max altitude excursion of the mock, over ``t_end_s``."""
    cfg = _ideal(VehicleConfig.default())
    M, m, l, g = cfg.drone.mass_kg, cfg.load.mass_kg, cfg.load.cable_length_m, cfg.physics.gravity_m_s2
    sp = pm.SlungLoadParams(M_kg=M, m_kg=m, l_m=l, g_m_s2=g)
    dp = pm.DriverLoadParams(M_kg=M, m_kg=m, l_m=l, g_m_s2=g)
    ph = SlungLoadPhysics(cfg, np.random.default_rng(0), hover_state(cfg, (0.0, 0.0, -3.0)))
    x_ref = np.zeros((1, 4))
    s = ph.state
    worst_th = worst_x = worst_z = 0.0
    for k in range(round(t_end_s / frame_s)):
        force = _force_n(k * frame_s)
        # the mock: thrust vector from policies' altitude-hold formula on the mock's state
        d = (s.load_pos_ned_m - s.drone_pos_ned_m) / l
        dd = (s.load_vel_ned_m_s - s.drone_vel_ned_m_s) / l
        x3 = pm.slung_load_state(s.drone_pos_ned_m, s.drone_vel_ned_m_s, d, dd)
        f = pm.altitude_hold_thrust(x3, np.array([force]), sp)[0]
        thrust = float(np.linalg.norm(f))
        q = q_from_body_z_yaw(tuple(-f / thrust), 0.0)  # type: ignore[arg-type]
        s = ph.step(frame_s, AttitudeCommand(np.array(q), thrust / cfg.max_thrust_n))
        # policies: eq:qq1/qq2 under the same zero-order-held force
        x_ref = pm.rk4_step(pm.driver_load_rhs, x_ref, np.array([force]), frame_s, dp, substeps=2)
        th, _ = _theta(s)
        worst_th = max(worst_th, abs(th - x_ref[0, 0]))
        worst_x = max(worst_x, abs(s.drone_pos_ned_m[0] - x_ref[0, 2]))
        worst_z = max(worst_z, abs(s.drone_pos_ned_m[2] + 3.0))
    return worst_th, worst_x, worst_z


def test_same_force_same_trajectory() -> None:
    th4, x4, z4 = _force_input_error(0.004)
    th2, x2, _ = _force_input_error(0.002)
    print(f"force input, 4 ms frame: theta {th4:.2e} rad, x {x4:.2e} m, altitude {z4:.2e} m")
    # measured here at 4 ms: theta 2.5e-3 rad of a 0.3 rad swing (< 1 %), x 7e-5 m,
    # altitude 1.3e-3 m; the tolerances leave a factor of two
    assert th4 < 5e-3 and x4 < 2e-4 and z4 < 3e-3
    # the difference is the frame's zero-order hold: first order, it halves with the frame
    assert th2 < 0.6 * th4
    assert x2 < 0.6 * x4


def test_same_force_swing_is_large_enough_to_mean_something() -> None:
    cfg = VehicleConfig.default()
    dp = pm.DriverLoadParams(M_kg=cfg.drone.mass_kg, m_kg=cfg.load.mass_kg, l_m=cfg.load.cable_length_m)
    x = np.zeros((1, 4))
    peak = 0.0
    for k in range(1000):
        x = pm.rk4_step(pm.driver_load_rhs, x, np.array([_force_n(k * FRAME_S)]), FRAME_S, dp, substeps=2)
        peak = max(peak, abs(float(x[0, 0])))
    assert peak > 0.2


def _raised_cosine(t: float, dist_m: float, dur_s: float) -> tuple[float, float, float]:
    if t >= dur_s:
        return dist_m, 0.0, 0.0
    w = math.pi / dur_s
    return (dist_m * (1 - math.cos(w * t)) / 2, dist_m * w * math.sin(w * t) / 2, dist_m * w * w * math.cos(w * t) / 2)


def test_acceleration_input_through_the_autopilot() -> None:
    cfg = VehicleConfig.default()
    l, g = cfg.load.cable_length_m, cfg.physics.gravity_m_s2
    dp = pm.DriverLoadParams(M_kg=cfg.drone.mass_kg, m_kg=cfg.load.mass_kg, l_m=l, g_m_s2=g)
    ph = SlungLoadPhysics(cfg, np.random.default_rng(0), hover_state(cfg, (0.0, 0.0, -2.0)))
    ctl = CascadedController(cfg)
    s = ph.state
    x_meas, x_vert, x_cmd = np.zeros((1, 4)), np.zeros((1, 4)), np.zeros((1, 4))
    err_meas = err_vert = err_cmd = peak = 0.0
    for k in range(round(3.0 / FRAME_S)):
        x, v, a = _raised_cosine(k * FRAME_S, 0.75, 1.5)  # the paper's 0.75 m step
        sp = Setpoint(pos_ned_m=(x, 0.0, -2.0), vel_ned_m_s=(v, 0.0, 0.0), acc_ned_m_s2=(a, 0.0, 0.0))
        s = ph.step(FRAME_S, ctl.update(s, sp, FRAME_S))
        ax, az = float(s.drone_acc_ned_m_s2[0]), float(s.drone_acc_ned_m_s2[2])
        # eq:qq2 as it is (no vertical drone motion), with the drone's actual acceleration
        x_meas = pm.rk4_step(pm.driver_load_accel_rhs, x_meas, np.array([ax]), FRAME_S, dp, substeps=2)
        # the same with the pivot's vertical acceleration folded into gravity: exact kinematics
        dpz = replace(dp, g_m_s2=g - az)
        x_vert = pm.rk4_step(pm.driver_load_accel_rhs, x_vert, np.array([ax]), FRAME_S, dpz, substeps=2)
        # eq:qq2 with the commanded acceleration: what a policy assumes the autopilot delivers
        x_cmd = pm.rk4_step(pm.driver_load_accel_rhs, x_cmd, np.array([a]), FRAME_S, dp, substeps=2)
        th, _ = _theta(s)
        err_meas = max(err_meas, abs(th - x_meas[0, 0]))
        err_vert = max(err_vert, abs(th - x_vert[0, 0]))
        err_cmd = max(err_cmd, abs(th - x_cmd[0, 0]))
        peak = max(peak, abs(th))
    print(
        f"theta peak {peak:.3f} rad; max theta error: exact kinematics {err_vert:.4f}, "
        f"eq:qq2 with the drone's acceleration {err_meas:.4f}, with the commanded one {err_cmd:.4f}"
    )
    assert peak > 0.3  # a real swing (measured 0.40 rad)
    # measured 0.0033 rad: only the frame's zero-order hold of the mean acceleration and the
    # load's drag remain between the mock and the pivoted pendulum
    assert err_vert < 0.01
    # eq:qq2 leaves out the drone's vertical acceleration (|a_z| ~ 0.1 m/s^2 here, from the
    # swinging load's tension): measured 0.009 rad
    assert err_meas < 0.03
    # the commanded acceleration reaches the drone ~60 ms late (attitude lag + delay) and the
    # position loop corrects the load's pull: measured 0.13 rad, the autopilot's share of the error
    assert err_cmd > 5.0 * err_meas


@pytest.mark.parametrize("l_m", [0.5, 0.75])
def test_hover_swing_period_matches_the_linearized_driver_load(l_m: float) -> None:
    """Both models, free drone, no force: the same small-swing period 2 pi sqrt(l (1 - mu) / g)."""
    cfg = _ideal(VehicleConfig.default())
    cfg = replace(cfg, load=replace(cfg.load, cable_length_m=l_m, mass_kg=0.3))
    M, m, g = cfg.drone.mass_kg, cfg.load.mass_kg, cfg.physics.gravity_m_s2
    th0 = math.radians(3.0)
    st = hover_state(cfg, (0.0, 0.0, -3.0))
    st = st._replace(load_pos_ned_m=np.array([-l_m * math.sin(th0), 0.0, -3.0 + l_m * math.cos(th0)]))
    ph = SlungLoadPhysics(cfg, np.random.default_rng(0), st)
    dp = pm.DriverLoadParams(M_kg=M, m_kg=m, l_m=l_m, g_m_s2=g)
    x = np.array([[th0, 0.0, 0.0, 0.0]])
    mock, ref = [], []
    for _ in range(1500):
        s = ph.step(FRAME_S, AttitudeCommand.level(cfg.hover_thrust_nd))
        x = pm.rk4_step(pm.driver_load_rhs, x, np.zeros(1), FRAME_S, dp, substeps=2)
        mock.append(_theta(s)[0])
        ref.append(float(x[0, 0]))
    # the mock's vertical thrust is fixed (not altitude-holding), so only the small-swing
    # period is expected to agree: compare the angle to 5 % of the amplitude
    np.testing.assert_allclose(mock, ref, atol=0.05 * th0)

"""The PX4-like cascaded controller flying the mock's physics."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from sitl_mock.control import CascadedController, Setpoint
from sitl_mock.geometry import q_tilt_rad, q_yaw
from sitl_mock.physics import (
    AttitudeCommand,
    PhysicsState,
    SlungLoadPhysics,
    ground_state,
    hover_state,
)
from sitl_mock.vehicle_config import VehicleConfig

DT_S = 0.004


class Loop:
    """Controller + physics in lockstep at 250 Hz."""

    def __init__(self, cfg: VehicleConfig, state: PhysicsState) -> None:
        self.cfg = cfg
        self.ph = SlungLoadPhysics(cfg, np.random.default_rng(0), state)
        self.ctl = CascadedController(cfg)
        self.state = self.ph.state

    def fly(self, sp: Setpoint | AttitudeCommand, seconds: float) -> list[PhysicsState]:
        out = []
        for _ in range(round(seconds / DT_S)):
            self.state = self.ph.step(DT_S, self.ctl.update(self.state, sp, DT_S))
            out.append(self.state)
        return out


def _px4_defaults() -> VehicleConfig:
    base = VehicleConfig.default()
    return replace(base, controller=type(base.controller)())


def test_hover_thrust_estimate_converges_to_the_true_hover_thrust() -> None:
    """From PX4's default MPC_THR_HOVER = 0.5, the estimate finds (M + m) g / T_max."""
    cfg = _px4_defaults()
    loop = Loop(cfg, hover_state(cfg, (0.0, 0.0, -2.0)))
    assert loop.ctl.hover_thrust_nd == 0.5
    states = loop.fly(Setpoint(pos_ned_m=(0.0, 0.0, -2.0)), 10.0)
    assert loop.ctl.hover_thrust_nd == pytest.approx(cfg.hover_thrust_nd, rel=0.01)
    g = cfg.physics.gravity_m_s2
    assert states[-1].thrust_n == pytest.approx((cfg.drone.mass_kg + cfg.load.mass_kg) * g, rel=1e-3)
    assert states[-1].drone_pos_ned_m[2] == pytest.approx(-2.0, abs=0.01)


@pytest.mark.parametrize("cfg", [VehicleConfig.default(), _px4_defaults()], ids=["qdrone", "px4"])
def test_position_step(cfg: VehicleConfig) -> None:
    loop = Loop(cfg, hover_state(cfg, (0.0, 0.0, -2.0)))
    states = loop.fly(Setpoint(pos_ned_m=(1.0, 0.0, -2.0), yaw_rad=0.0), 10.0)
    x = np.array([s.drone_pos_ned_m[0] for s in states])
    assert x.max() < 1.15  # overshoot
    np.testing.assert_allclose(states[-1].drone_pos_ned_m, [1.0, 0.0, -2.0], atol=0.01)
    tilt = max(q_tilt_rad(tuple(s.drone_q_wxyz)) for s in states)  # type: ignore[arg-type]
    assert tilt <= math.radians(cfg.controller.tilt_max_deg) + 1e-6


def _raised_cosine(t: float, dist_m: float, dur_s: float) -> tuple[float, float, float]:
    if t >= dur_s:
        return dist_m, 0.0, 0.0
    w = math.pi / dur_s
    return (
        dist_m * (1.0 - math.cos(w * t)) / 2.0,
        dist_m * w * math.sin(w * t) / 2.0,
        dist_m * w * w * math.cos(w * t) / 2.0,
    )


def _track(cfg: VehicleConfig, feed_forward: bool) -> float:
    loop = Loop(cfg, hover_state(cfg, (0.0, 0.0, -2.0)))
    loop.fly(Setpoint(pos_ned_m=(0.0, 0.0, -2.0)), 1.0)
    worst = 0.0
    for k in range(round(3.0 / DT_S)):
        x, v, a = _raised_cosine(k * DT_S, 0.75, 1.5)
        if feed_forward:
            sp = Setpoint(pos_ned_m=(x, 0.0, -2.0), vel_ned_m_s=(v, 0.0, 0.0), acc_ned_m_s2=(a, 0.0, 0.0))
        else:
            sp = Setpoint(pos_ned_m=(x, 0.0, -2.0))
        loop.state = loop.ph.step(DT_S, loop.ctl.update(loop.state, sp, DT_S))
        worst = max(worst, abs(loop.state.drone_pos_ned_m[0] - x))
    return worst


def test_acceleration_feed_forward_tracking() -> None:
    """The product's setpoints: a 0.75 m raised-cosine move in 1.5 s (the paper's step size).

    The residual error is the attitude lag + delay (60 ms) times the speed
    (0.79 m/s peak); without the feed-forward terms the error is several times larger.
    """
    cfg = VehicleConfig.default()
    with_ff = _track(cfg, feed_forward=True)
    without = _track(cfg, feed_forward=False)
    assert with_ff < 0.05
    assert without > 3.0 * with_ff


def test_velocity_setpoint() -> None:
    cfg = VehicleConfig.default()
    loop = Loop(cfg, hover_state(cfg, (0.0, 0.0, -2.0)))
    states = loop.fly(Setpoint(vel_ned_m_s=(1.0, -0.5, 0.0)), 6.0)
    np.testing.assert_allclose(states[-1].drone_vel_ned_m_s, [1.0, -0.5, 0.0], atol=0.02)


def test_acceleration_setpoint_is_produced() -> None:
    """Acceleration-only setpoints are open loop: without drag the drone gets what it asks for."""
    base = VehicleConfig.default()
    cfg = replace(base, drone=replace(base.drone, drag_linear_n_s_m=0.0, drag_quadratic_n_s2_m2=0.0))
    loop = Loop(cfg, hover_state(cfg, (0.0, 0.0, -20.0)))
    loop.fly(Setpoint(pos_ned_m=(0.0, 0.0, -20.0)), 2.0)
    v0 = loop.state.drone_vel_ned_m_s.copy()
    states = loop.fly(Setpoint(acc_ned_m_s2=(1.0, 0.0, 0.0)), 2.0)
    mean_acc = (states[-1].drone_vel_ned_m_s - v0) / 2.0
    assert mean_acc[0] == pytest.approx(1.0, rel=0.05)  # less the 60 ms attitude lag and delay
    assert abs(mean_acc[2]) < 0.1


def test_tilt_limit_holds_for_a_huge_acceleration() -> None:
    cfg = VehicleConfig.default()
    loop = Loop(cfg, hover_state(cfg, (0.0, 0.0, -20.0)))
    states = loop.fly(Setpoint(pos_ned_m=(np.nan, np.nan, -20.0), acc_ned_m_s2=(50.0, 0.0, np.nan)), 1.0)
    tilt = max(q_tilt_rad(tuple(s.drone_q_wxyz)) for s in states)  # type: ignore[arg-type]
    assert tilt == pytest.approx(math.radians(cfg.controller.tilt_max_deg), abs=1e-3)


def test_yaw_setpoint_and_hold() -> None:
    cfg = VehicleConfig.default()
    loop = Loop(cfg, hover_state(cfg, (0.0, 0.0, -2.0), yaw_rad=0.3))
    loop.fly(Setpoint(pos_ned_m=(0.0, 0.0, -2.0)), 1.0)
    assert q_yaw(tuple(loop.state.drone_q_wxyz)) == pytest.approx(0.3, abs=1e-3)  # type: ignore[arg-type]
    loop.fly(Setpoint(pos_ned_m=(0.0, 0.0, -2.0), yaw_rad=-1.0), 1.0)
    assert q_yaw(tuple(loop.state.drone_q_wxyz)) == pytest.approx(-1.0, abs=1e-3)  # type: ignore[arg-type]


def test_attitude_command_passes_through() -> None:
    cfg = VehicleConfig.default()
    ctl = CascadedController(cfg)
    cmd = AttitudeCommand.level(0.42, yaw_rad=0.1)
    assert ctl.update(hover_state(cfg, (0.0, 0.0, -1.0)), cmd, DT_S) is cmd


def test_takeoff_from_the_ground_lifts_the_load() -> None:
    cfg = VehicleConfig.default()
    loop = Loop(cfg, ground_state(cfg))
    states = loop.fly(Setpoint(pos_ned_m=(0.0, 0.0, -1.5)), 10.0)
    assert states[0].landed and not states[-1].landed
    assert states[-1].drone_pos_ned_m[2] == pytest.approx(-1.5, abs=0.03)
    assert states[-1].cable_taut
    assert states[-1].load_pos_ned_m[2] == pytest.approx(-1.0, abs=0.03)


def test_px4_parameters_and_bad_setpoints() -> None:
    ctl = CascadedController(VehicleConfig.default())
    assert ctl.apply_px4_param("MPC_XY_P", 0.5)
    assert ctl.gains.xy_p == 0.5
    assert ctl.apply_px4_param("MPC_THR_HOVER", 0.6)
    assert ctl.hover_thrust_nd == 0.6
    assert not ctl.apply_px4_param("COM_OF_LOSS_T", 1.0)
    with pytest.raises(ValueError, match="finite"):
        ctl.apply_px4_param("MPC_XY_P", float("nan"))
    with pytest.raises(ValueError, match="infinite"):
        Setpoint(pos_ned_m=(math.inf, 0.0, 0.0))
    with pytest.raises(ValueError, match="3 components"):
        Setpoint(vel_ned_m_s=(1.0, 0.0))
    with pytest.raises(ValueError, match="needs a position"):
        Setpoint(yaw_rad=0.0)
    with pytest.raises(ValueError, match="yaw_rad"):
        Setpoint(pos_ned_m=(0.0, 0.0, 0.0), yaw_rad=math.nan)

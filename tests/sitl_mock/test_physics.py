"""The mock's slung-load physics: pendulum period, hover, slack cable, ground, limits, determinism."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sitl_mock.geometry import q_from_euler, q_tilt_rad
from sitl_mock.physics import (
    AttitudeCommand,
    PhysicsState,
    SlungLoadPhysics,
    ground_state,
    hover_state,
)
from sitl_mock.vehicle_config import VehicleConfig

DT_S = 0.004  # one 250 Hz mocap frame


def _no_drag(cfg: VehicleConfig, **load: float) -> VehicleConfig:
    return replace(
        cfg,
        drone=replace(cfg.drone, drag_linear_n_s_m=0.0, drag_quadratic_n_s2_m2=0.0),
        load=replace(cfg.load, drag_quadratic_n_s2_m2=0.0, **load),
    )


def _swing_start(cfg: VehicleConfig, theta0_rad: float, alt_m: float = -3.0) -> PhysicsState:
    """Hovering drone, load displaced north by theta0 on a taut cable, at rest."""
    l = cfg.load.cable_length_m
    st = hover_state(cfg, (0.0, 0.0, alt_m))
    return st._replace(load_pos_ned_m=np.array([l * math.sin(theta0_rad), 0.0, alt_m + l * math.cos(theta0_rad)]))


def _period_s(t_s: np.ndarray, x: np.ndarray) -> float:
    """Mean period from upward zero crossings (linear interpolation)."""
    i = np.where((x[:-1] < 0.0) & (x[1:] >= 0.0))[0]
    tc = t_s[i] + (0.0 - x[i]) / (x[i + 1] - x[i]) * (t_s[i + 1] - t_s[i])
    assert len(tc) >= 4, "too few swings to measure a period"
    return float(np.mean(np.diff(tc)))


def _fly(ph: SlungLoadPhysics, cmd: AttitudeCommand, seconds: float) -> list[PhysicsState]:
    return [ph.step(DT_S, cmd) for _ in range(round(seconds / DT_S))]


@pytest.mark.parametrize("l_m", [0.5, 1.0, 2.5])
def test_small_swing_period_with_the_drone_held(l_m: float) -> None:
    """The fixed-pivot pendulum: T = 2 pi sqrt(l / g) (the drone clamped in place).

    This is the textbook check of the cable model itself; the 2 deg amplitude
    adds only (theta0^2 / 16) = 8e-5 to the period.
    """
    cfg = _no_drag(VehicleConfig.default(), cable_length_m=l_m)
    ph = SlungLoadPhysics(cfg, np.random.default_rng(0), _swing_start(cfg, math.radians(2.0)))
    ph.set_drone_held(True)
    expected = 2.0 * math.pi * math.sqrt(l_m / cfg.physics.gravity_m_s2)
    states = _fly(ph, AttitudeCommand.level(cfg.hover_thrust_nd), 6.5 * expected)
    t = np.array([s.t_s for s in states])
    x = np.array([s.load_pos_ned_m[0] for s in states])
    assert _period_s(t, x) == pytest.approx(expected, rel=0.01)
    assert _period_s(t, x) == pytest.approx(expected, rel=1e-3)  # what it actually achieves
    r = np.linalg.norm(states[-1].cable_vector_ned_m)
    assert r == pytest.approx(l_m, abs=1e-9)
    assert all(s.cable_taut for s in states)


def test_small_swing_period_with_a_free_drone() -> None:
    """A free drone swings with the load: T = 2 pi sqrt(l (1 - mu) / g), mu = m / (M + m).

    Linearizing eq:qq1/qq2 with F = 0 gives theta'' = -g (M + m) / (M l) theta.
    With the paper's masses the difference to the fixed pivot is 3.5 %, so the
    two tests tell the two cases apart at the 1 % tolerance.
    """
    cfg = _no_drag(VehicleConfig.default(), mass_kg=0.3)  # a heavy load makes mu matter more
    cfg = replace(cfg, drone=replace(cfg.drone, attitude_time_constant_s=0.0, attitude_delay_s=0.0, thrust_time_constant_s=0.0))
    mu = cfg.load.mass_kg / (cfg.drone.mass_kg + cfg.load.mass_kg)
    ph = SlungLoadPhysics(cfg, np.random.default_rng(0), _swing_start(cfg, math.radians(2.0)))
    l = cfg.load.cable_length_m
    expected = 2.0 * math.pi * math.sqrt(l * (1.0 - mu) / cfg.physics.gravity_m_s2)
    states = _fly(ph, AttitudeCommand.level(cfg.hover_thrust_nd), 6.5 * expected)
    t = np.array([s.t_s for s in states])
    theta = np.array([math.atan2(s.cable_vector_ned_m[0], s.cable_vector_ned_m[2]) for s in states])
    assert _period_s(t, theta) == pytest.approx(expected, rel=0.01)
    fixed = 2.0 * math.pi * math.sqrt(l / cfg.physics.gravity_m_s2)
    assert abs(_period_s(t, theta) / fixed - 1.0) > 0.05
    # momentum: no horizontal force, so the centre of mass stays put
    M, m = cfg.drone.mass_kg, cfg.load.mass_kg
    com0 = (M * states[0].drone_pos_ned_m[0] + m * states[0].load_pos_ned_m[0]) / (M + m)
    com1 = (M * states[-1].drone_pos_ned_m[0] + m * states[-1].load_pos_ned_m[0]) / (M + m)
    assert com1 == pytest.approx(com0, abs=1e-6)


def test_hover_thrust_holds_drone_and_load() -> None:
    cfg = VehicleConfig.default()
    ph = SlungLoadPhysics(cfg, np.random.default_rng(0), hover_state(cfg, (1.0, 2.0, -3.0)))
    states = _fly(ph, AttitudeCommand.level(cfg.hover_thrust_nd), 2.0)
    last = states[-1]
    g = cfg.physics.gravity_m_s2
    assert last.thrust_n == pytest.approx((cfg.drone.mass_kg + cfg.load.mass_kg) * g, rel=1e-9)
    assert last.cable_tension_n == pytest.approx(cfg.load.mass_kg * g, rel=1e-9)
    np.testing.assert_allclose(last.drone_pos_ned_m, [1.0, 2.0, -3.0], atol=1e-9)
    np.testing.assert_allclose(last.load_pos_ned_m, [1.0, 2.0, -2.5], atol=1e-9)
    assert last.cable_taut and not last.landed


def test_free_fall_unloads_the_cable_and_braking_loads_it() -> None:
    cfg = _no_drag(VehicleConfig.default())
    ph = SlungLoadPhysics(cfg, np.random.default_rng(0), hover_state(cfg, (0.0, 0.0, -20.0)))
    falling = _fly(ph, AttitudeCommand.level(0.0), 0.4)
    # both fall at g once the (lagging) thrust has decayed: no tension, the geometry kept
    assert falling[-1].cable_tension_n < 1e-4
    assert falling[-1].drone_acc_ned_m_s2[2] == pytest.approx(cfg.physics.gravity_m_s2, rel=1e-4)
    assert float(np.linalg.norm(falling[-1].cable_vector_ned_m)) == pytest.approx(0.5, abs=1e-9)
    braking = _fly(ph, AttitudeCommand.level(1.0), 0.3)
    assert braking[-1].cable_taut
    assert braking[-1].cable_tension_n > cfg.load.mass_kg * cfg.physics.gravity_m_s2


def test_a_swing_over_the_top_goes_slack_where_the_tension_vanishes() -> None:
    """Fixed pivot, bottom speed sqrt(3.5 g l): tension m (v^2/l + g cos phi) reaches 0 at phi = 120 deg.

    From energy, v^2 = v0^2 - 2 g l (1 - cos phi); T = 0 gives cos phi = -0.5.
    The load then flies as a projectile on a slack cable until it snaps taut.
    """
    cfg = _no_drag(VehicleConfig.default())
    l, g = cfg.load.cable_length_m, cfg.physics.gravity_m_s2
    st = hover_state(cfg, (0.0, 0.0, -10.0))._replace(load_vel_ned_m_s=np.array([math.sqrt(3.5 * g * l), 0.0, 0.0]))
    ph = SlungLoadPhysics(cfg, np.random.default_rng(0), st)
    ph.set_drone_held(True)
    hover = AttitudeCommand.level(cfg.hover_thrust_nd)
    states = [ph.step(0.0005, hover) for _ in range(4000)]
    first_slack = next(s for s in states if not s.cable_taut)
    d = first_slack.cable_vector_ned_m
    phi = math.degrees(math.atan2(d[0], d[2]))  # from straight down
    assert phi == pytest.approx(120.0, abs=1.0)
    r = np.array([np.linalg.norm(s.cable_vector_ned_m) for s in states])
    assert r.max() <= l + 1e-9
    assert r.min() < 0.9 * l  # really slack, not only unloaded
    assert states[-1].cable_taut or any(s.cable_taut for s in states[states.index(first_slack) + 10 :])


@pytest.mark.parametrize("restitution", [0.0, 0.5])
def test_snap_conserves_momentum(restitution: float) -> None:
    """A load flung outward on a slack cable: the snap keeps the total momentum."""
    cfg = _no_drag(VehicleConfig.default(), cable_restitution=restitution)
    st = hover_state(cfg, (0.0, 0.0, -50.0))
    st = st._replace(
        load_pos_ned_m=np.array([0.3, 0.0, -50.0]),
        load_vel_ned_m_s=np.array([2.0, 0.0, 0.0]),
        thrust_n=0.0,
        cable_taut=False,
    )
    ph = SlungLoadPhysics(cfg, np.random.default_rng(0), st)
    M, m = cfg.drone.mass_kg, cfg.load.mass_kg
    p0 = m * 2.0
    states = _fly(ph, AttitudeCommand.level(0.0), 0.2)  # both fall at g: horizontal motion only
    p1 = M * states[-1].drone_vel_ned_m_s[0] + m * states[-1].load_vel_ned_m_s[0]
    assert p1 == pytest.approx(p0, rel=1e-9)
    v_rel = states[-1].load_vel_ned_m_s[0] - states[-1].drone_vel_ned_m_s[0]
    assert v_rel == pytest.approx(-restitution * 2.0, abs=1e-9)
    assert float(np.linalg.norm(states[-1].cable_vector_ned_m)) <= 0.5 + 1e-9


def test_ground_contact_and_takeoff() -> None:
    cfg = VehicleConfig.default()
    ph = SlungLoadPhysics(cfg, np.random.default_rng(0), ground_state(cfg))
    resting = _fly(ph, AttitudeCommand.level(0.3), 1.0)  # below the weight: stays down
    assert all(s.landed for s in resting)
    assert all(s.drone_pos_ned_m[2] == 0.0 for s in resting)
    tilted = _fly(ph, AttitudeCommand(np.array(q_from_euler(0.3, 0.0, 0.0)), 0.4), 0.5)
    assert all(s.landed for s in tilted)
    np.testing.assert_allclose(tilted[-1].drone_pos_ned_m, [0.0, 0.0, 0.0])  # no sliding
    climb = _fly(ph, AttitudeCommand.level(0.75), 1.5)
    assert not climb[-1].landed
    assert climb[-1].drone_pos_ned_m[2] < -0.5
    # the load left the ground when the cable came taut
    assert climb[-1].cable_taut and climb[-1].load_pos_ned_m[2] < 0.0
    # cut the thrust: it falls back and lands, never below the ground
    fall = _fly(ph, AttitudeCommand.level(0.0), 3.0)
    assert max(s.drone_pos_ned_m[2] for s in fall) <= 0.0
    assert max(s.load_pos_ned_m[2] for s in fall) <= 0.0
    assert fall[-1].landed


def test_attitude_follows_a_first_order_lag_after_the_delay() -> None:
    cfg = VehicleConfig.default()
    ph = SlungLoadPhysics(cfg, np.random.default_rng(0), hover_state(cfg, (0.0, 0.0, -5.0)))
    tilt_cmd = math.radians(10.0)
    cmd = AttitudeCommand(np.array(q_from_euler(tilt_cmd, 0.0, 0.0)), cfg.hover_thrust_nd)
    states = _fly(ph, cmd, 0.3)
    tau, delay = cfg.drone.attitude_time_constant_s, cfg.drone.attitude_delay_s
    delay_steps = math.ceil(delay / DT_S - 1e-9)
    for k, s in enumerate(states):
        t_applied = (k + 1 - delay_steps) * DT_S  # sub-steps under the new command
        expected = tilt_cmd * (1.0 - math.exp(-max(t_applied, 0.0) / tau))
        assert q_tilt_rad(tuple(s.drone_q_wxyz)) == pytest.approx(expected, abs=1e-6)  # type: ignore[arg-type]
    assert states[-1].drone_rates_rad_s[0] > 0.0  # rolling right, body x rate positive


def test_tilt_and_thrust_limits() -> None:
    cfg = VehicleConfig.default()
    ph = SlungLoadPhysics(cfg, np.random.default_rng(0), hover_state(cfg, (0.0, 0.0, -50.0)))
    states = _fly(ph, AttitudeCommand(np.array(q_from_euler(0.0, math.radians(85.0), 0.0)), 3.0), 1.0)
    assert q_tilt_rad(tuple(states[-1].drone_q_wxyz)) == pytest.approx(math.radians(60.0), abs=1e-6)  # type: ignore[arg-type]
    assert states[-1].thrust_n == pytest.approx(cfg.max_thrust_n, rel=1e-3)


def test_cable_length_change_in_flight() -> None:
    cfg = _no_drag(VehicleConfig.default())
    ph = SlungLoadPhysics(cfg, np.random.default_rng(0), hover_state(cfg, (0.0, 0.0, -10.0)))
    ph.set_drone_held(True)
    hover = AttitudeCommand.level(cfg.hover_thrust_nd)
    ph.set_cable_length(0.75)  # pays out at once: slack, then a snap at 0.75 m
    first = ph.step(DT_S, hover)
    assert not first.cable_taut
    states = _fly(ph, hover, 1.0)
    assert states[-1].cable_taut
    assert float(np.linalg.norm(states[-1].cable_vector_ned_m)) == pytest.approx(0.75, abs=1e-9)
    ph.set_cable_length(0.25)  # reels in at the configured rate
    states = _fly(ph, hover, 0.5)
    rate = cfg.load.cable_reel_rate_m_s
    assert states[-1].cable_length_m == pytest.approx(0.75 - rate * 0.5, abs=DT_S * rate + 1e-9)
    states = _fly(ph, hover, 1.0)
    assert states[-1].cable_length_m == 0.25
    assert float(np.linalg.norm(states[-1].cable_vector_ned_m)) == pytest.approx(0.25, abs=1e-6)
    with pytest.raises(ValueError, match="cable length"):
        ph.set_cable_length(float("nan"))


def test_load_mass_change_changes_the_hover_tension() -> None:
    cfg = VehicleConfig.default()
    ph = SlungLoadPhysics(cfg, np.random.default_rng(0), hover_state(cfg, (0.0, 0.0, -5.0)))
    ph.set_load_mass(0.3)
    thrust_nd = (cfg.drone.mass_kg + 0.3) * cfg.physics.gravity_m_s2 / cfg.max_thrust_n
    states = _fly(ph, AttitudeCommand.level(thrust_nd), 1.0)
    assert states[-1].cable_tension_n == pytest.approx(0.3 * cfg.physics.gravity_m_s2, rel=1e-3)
    assert ph.load_mass_kg == 0.3
    with pytest.raises(ValueError, match="load mass"):
        ph.set_load_mass(-1.0)


def test_wind_is_deterministic_with_the_seed() -> None:
    base = VehicleConfig.default()
    cfg = replace(base, wind=replace(base.wind, enabled=True, mean_ned_m_s=(2.0, 0.0, 0.0), gust_std_m_s=1.0))

    def run(seed: int) -> np.ndarray:
        ph = SlungLoadPhysics(cfg, np.random.default_rng(seed), hover_state(cfg, (0.0, 0.0, -5.0)))
        states = _fly(ph, AttitudeCommand.level(cfg.hover_thrust_nd), 1.0)
        return np.array([s.drone_pos_ned_m for s in states])

    a, b, c = run(7), run(7), run(8)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    assert a[-1, 0] > 0.01  # blown downwind (north)


def test_bad_input_is_rejected() -> None:
    cfg = VehicleConfig.default()
    ph = SlungLoadPhysics(cfg, np.random.default_rng(0))
    with pytest.raises(ValueError, match="thrust_nd"):
        AttitudeCommand(np.array([1.0, 0.0, 0.0, 0.0]), float("nan"))
    with pytest.raises(ValueError, match="quaternion"):
        AttitudeCommand(np.array([0.0, 0.0, 0.0, 0.0]), 0.5)
    with pytest.raises(ValueError, match="4 components"):
        AttitudeCommand(np.array([1.0, 0.0, 0.0]), 0.5)
    with pytest.raises(ValueError, match="dt_s"):
        ph.step(0.0, AttitudeCommand.level(0.5))
    with pytest.raises(ValueError, match="dt_s"):
        ph.step(float("nan"), AttitudeCommand.level(0.5))
    assert ph.state.t_s == 0.0


def test_snapshots_and_commands_are_immutable() -> None:
    """A state handed out cannot be changed by its reader, nor a command once validated."""
    cfg = VehicleConfig.default()
    ph = SlungLoadPhysics(cfg, np.random.default_rng(0), hover_state(cfg, (0.0, 0.0, -2.0)))
    st = ph.step(0.004, AttitudeCommand.level(cfg.hover_thrust_nd))
    for arr in (st.drone_pos_ned_m, st.drone_vel_ned_m_s, st.drone_q_wxyz, st.drone_rates_rad_s,
                st.load_pos_ned_m, st.load_vel_ned_m_s, st.drone_acc_ned_m_s2, st.wind_ned_m_s):
        with pytest.raises(ValueError, match="read-only"):
            arr[0] = 1.0
    with pytest.raises(AttributeError):
        st.t_s = 1.0
    before = st.drone_pos_ned_m.copy()
    ph.step(0.004, AttitudeCommand.level(1.0))
    np.testing.assert_array_equal(st.drone_pos_ned_m, before)  # the next step made a new snapshot
    cmd = AttitudeCommand((2.0, 0.0, 0.0, 0.0), 0.5)
    assert cmd.q_wxyz == (1.0, 0.0, 0.0, 0.0)  # normalized on creation
    with pytest.raises(AttributeError):
        cmd.thrust_nd = 0.9


@settings(max_examples=25, deadline=None)
@given(
    commands=st.lists(
        st.tuples(
            st.floats(-1.2, 1.2), st.floats(-1.2, 1.2), st.floats(-math.pi, math.pi), st.floats(0.0, 1.0)
        ),
        min_size=5,
        max_size=5,
    ),
    start_alt_m=st.floats(0.0, 3.0),
)
def test_invariants_under_arbitrary_commands(
    commands: list[tuple[float, float, float, float]], start_alt_m: float
) -> None:
    """Whatever is commanded: finite state, cable never longer than l, nothing below the ground."""
    cfg = VehicleConfig.default()
    start = hover_state(cfg, (0.0, 0.0, -start_alt_m - 0.5)) if start_alt_m > 0.0 else ground_state(cfg)
    ph = SlungLoadPhysics(cfg, np.random.default_rng(0), start)
    for roll, pitch, yaw, thrust in commands:
        cmd = AttitudeCommand(np.array(q_from_euler(roll, pitch, yaw)), thrust)
        for _ in range(50):
            s = ph.step(DT_S, cmd)
            assert np.all(np.isfinite(s.drone_pos_ned_m)) and np.all(np.isfinite(s.load_vel_ned_m_s))
            assert float(np.linalg.norm(s.cable_vector_ned_m)) <= cfg.load.cable_length_m + 1e-9
            assert s.drone_pos_ned_m[2] <= 0.0 and s.load_pos_ned_m[2] <= 0.0
            assert 0.0 <= s.thrust_n <= cfg.max_thrust_n + 1e-9

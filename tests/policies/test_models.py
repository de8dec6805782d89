"""The models against a scipy reference and against each other."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from policies import models as M


def _ref(rhs, x0, controller, params, t_end):
    """solve_ivp (DOP853, tight tolerances) of a single state with continuous feedback."""

    def f(_t, y):
        x = y[None, :]
        return rhs(x, controller(x), params)[0]

    sol = solve_ivp(f, (0.0, t_end), x0, method="DOP853", rtol=1e-12, atol=1e-12)
    return sol.y[:, -1]


def _pendulum_ctrl(x):
    return -3.0 * np.tanh(2.0 * x[:, 0] + 0.5 * x[:, 1])


def _driver_ctrl(x):
    return 0.4 * np.sin(x[:, 0]) - 0.3 * np.tanh(x[:, 2] - 1.0) - 0.2 * x[:, 3]


def _slung_ctrl(params):
    hover = (params.M_kg + params.m_kg) * params.g_m_s2

    def ctrl(x):
        f = np.zeros((x.shape[0], 3))
        f[:, 0] = -0.5 * np.tanh(x[:, 0] - 0.5) - 0.3 * x[:, 3] + 0.2 * x[:, 6]
        f[:, 1] = 0.3 * np.sin(x[:, 7]) - 0.2 * x[:, 4]
        f[:, 2] = -hover - 0.4 * (x[:, 2] + 0.3) - 0.3 * x[:, 5]
        return f

    return ctrl


@pytest.mark.parametrize("lag", [0.0, 0.08])
def test_rk4_matches_solve_ivp_for_every_model(lag):
    t_end, dt, sub = 2.0, 0.01, 10
    n = round(t_end / dt)
    cases = [
        (M.pendulum_rhs, np.array([2.5, -0.3]), _pendulum_ctrl, M.PendulumParams(1.3, 4.0)),
        (M.driver_load_rhs, np.array([0.4, 0.1, 0.0, 0.2]), _driver_ctrl, M.DriverLoadParams()),
        (M.driver_load_accel_rhs, np.array([0.4, 0.1, 0.0, 0.2]), _driver_ctrl, M.DriverLoadParams()),
    ]
    sp = M.SlungLoadParams(attitude_lag_s=lag)
    n0 = np.array([0.3, -0.2, 1.0])
    n0 /= np.linalg.norm(n0)
    nd0 = np.cross(n0, [0.1, 0.4, 0.0])
    x3 = M.slung_load_state(
        np.zeros(3), np.array([0.1, 0.0, 0.0]), n0, nd0,
        None if lag == 0 else np.array([0.0, 0.0, -(sp.M_kg + sp.m_kg) * sp.g_m_s2]),
    )[0]
    cases.append((M.slung_load_rhs, x3, _slung_ctrl(sp), sp))
    cases.append((M.slung_load_accel_rhs, x3, lambda x: 0.2 * np.tanh(x[:, 6:9]), sp))
    for rhs, x0, ctrl, params in cases:
        traj = M.simulate(rhs, x0[None, :], ctrl, dt, n, params, substeps=sub)
        ref = _ref(rhs, x0, ctrl, params, t_end)
        np.testing.assert_allclose(traj.x[-1, 0], ref, atol=1e-8, rtol=0, err_msg=rhs.__name__)


def test_batched_equals_one_by_one():
    rng = np.random.default_rng(0)
    x0 = rng.normal(size=(64, 4))
    p = M.DriverLoadParams(l_m=rng.uniform(0.3, 2.0, 64))
    u = rng.normal(size=64)
    batch = M.rk4_step(M.driver_load_rhs, x0, u, 0.02, p, substeps=3)
    for i in range(0, 64, 9):
        pi = M.DriverLoadParams(l_m=float(p.l_m[i]))
        one = M.rk4_step(M.driver_load_rhs, x0[i : i + 1], u[i : i + 1], 0.02, pi, substeps=3)
        np.testing.assert_allclose(batch[i], one[0], rtol=1e-13, atol=1e-13)


def test_3d_in_a_plane_with_altitude_hold_is_the_driver_load():
    """The 3-D model restricted to the x-z plane reproduces eq:qq1/eq:qq2."""
    p3 = M.SlungLoadParams(M_kg=0.85, m_kg=0.062, l_m=0.75)
    p2 = M.DriverLoadParams(M_kg=0.85, m_kg=0.062, l_m=0.75)
    x2 = np.array([[0.6, -0.4, 0.0, 0.3], [-1.0, 0.8, 0.5, -0.2]])

    def ctrl2(x):
        return 0.8 * np.sin(3.0 * x[:, 0]) - 0.5 * np.tanh(x[:, 2]) - 0.3 * x[:, 3]

    def ctrl3(x):
        return M.altitude_hold_thrust(x, ctrl2(M.slung_to_planar_state(x)), p3)

    t2 = M.simulate(M.driver_load_rhs, x2, ctrl2, 0.01, 300, p2, substeps=16)
    t3 = M.simulate(M.slung_load_rhs, M.planar_to_slung_state(x2), ctrl3, 0.01, 300, p3, substeps=16)
    planar = np.stack([M.slung_to_planar_state(x) for x in t3.x])
    np.testing.assert_allclose(planar, t2.x, atol=1e-9)
    # the drone's altitude and the y axis really stayed still
    np.testing.assert_allclose(t3.x[:, :, [1, 2, 4, 5, 7, 10]], 0.0, atol=1e-9)


def test_hanging_load_hovers_and_tension_is_weight():
    p = M.SlungLoadParams()
    x = M.slung_load_state(np.zeros(3), np.zeros(3), np.array([0, 0, 1.0]), np.zeros(3))
    f = np.array([[0.0, 0.0, -(p.M_kg + p.m_kg) * p.g_m_s2]])
    np.testing.assert_allclose(M.slung_load_rhs(x, f, p), 0.0, atol=1e-12)


def test_small_swing_period_of_the_driver_load():
    """Free (F = 0) small swings of the driver-load: omega^2 = g / (l (1 - mu))."""
    p = M.DriverLoadParams(l_m=0.5)
    x0 = np.array([[0.01, 0.0, 0.0, 0.0]])
    traj = M.simulate(M.driver_load_rhs, x0, lambda x: np.zeros(x.shape[0]), 0.001, 4000, p)
    th = traj.x[:, 0, 0]
    up = np.where((th[:-1] < 0) & (th[1:] >= 0))[0]
    period = np.mean(np.diff(up)) * 0.001
    mu = p.mass_ratio
    expected = 2 * np.pi * np.sqrt(p.l_m * (1 - mu) / p.g_m_s2)
    assert period == pytest.approx(expected, rel=2e-3)


def test_delay_line_and_bad_substeps():
    d = M.DelayLine(2, np.zeros(1))
    outs = [float(d.push(np.array([k]))[0]) for k in range(1, 6)]
    assert outs == [0.0, 0.0, 1.0, 2.0, 3.0]
    assert float(M.DelayLine(0, np.zeros(1)).push(np.array([7.0]))[0]) == 7.0
    with pytest.raises(ValueError):
        M.rk4_step(M.pendulum_rhs, np.zeros((1, 2)), np.zeros(1), 0.1, M.PendulumParams(), 0)
    with pytest.raises(ValueError):
        M.DelayLine(-1, np.zeros(1))

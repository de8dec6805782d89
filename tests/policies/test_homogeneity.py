"""Homogeneity proved by simulation (issue: Foundation, item 5), not by restatement."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from policies import proofs as P
from policies.homogeneity import (
    ActionForm,
    DriverLoadHomogeneity,
    PendulumHomogeneity,
    SlungLoadHomogeneity,
    itae,
    wrap_angle,
)

EXACT = 1e-6  # the bar; the measured residuals are round-off (~1e-14)
FEW = settings(max_examples=6, deadline=None, derandomize=True)
masses = st.floats(0.2, 5.0)
lengths = st.floats(0.3, 25.0)


@FEW
@given(m=masses, l=lengths)
def test_pendulum_homogenized_equals_nominal_in_scaled_time(m, l):
    assert P.pendulum_loop(m, l).residual < EXACT


@pytest.mark.parametrize(("m", "l"), [(2.0, 3.0), (0.5, 2.0), (1.0, 1.0)])
def test_pendulum_without_transformation_differs(m, l):
    assert P.pendulum_loop(m, l, transform=False).residual > 0.1


@FEW
@given(l=st.floats(0.2, 3.0), m=st.floats(0.01, 0.5))
def test_driver_load_homogeneous_for_any_length_at_fixed_mass_ratio(l, m):
    mu = 0.062 / 0.912
    big_m = m * (1.0 - mu) / mu  # keep mu = m / (M + m) at the nominal value
    assert P.driver_load_loop(l, m_kg=m, M_kg=big_m).residual < EXACT


def test_driver_load_breaks_when_mass_ratio_changes_and_says_by_how_much():
    residuals = {m: P.driver_load_loop(1.0, m_kg=m).residual for m in (0.03, 0.062, 0.15, 0.3)}
    assert residuals[0.062] < EXACT
    # the further mu is from nominal, the larger the loss of homogeneity
    assert 1e-3 < residuals[0.15] < residuals[0.3]
    assert residuals[0.03] > 1e-3
    assert P.driver_load_loop(1.0, transform=False).residual > 0.1


@FEW
@given(l=st.floats(0.2, 3.0), m=st.floats(0.01, 0.5))
def test_acceleration_action_is_homogeneous_for_any_length_and_any_mass(l, m):
    assert P.driver_load_loop(l, m_kg=m, action=ActionForm.ACCELERATION).residual < EXACT
    assert P.slung_load_loop(l, m_kg=m, action=ActionForm.ACCELERATION).residual < EXACT


@FEW
@given(l=st.floats(0.2, 3.0))
def test_3d_homogeneous_for_any_length_at_fixed_mass_ratio(l):
    assert P.slung_load_loop(l).residual < EXACT


def test_3d_breaks_with_mass_ratio_plain_policy_or_unscaled_lag():
    assert P.slung_load_loop(1.2, m_kg=0.3).residual > 1e-2
    assert P.slung_load_loop(1.2, transform=False).residual > 0.1
    # a lag scaled with sqrt(l/g) keeps it exact; the same lag in seconds does not
    assert P.slung_load_loop(1.2, lag_tau=0.3).residual < EXACT
    assert P.slung_load_loop(1.2, lag_fixed_s=0.07).residual > 1e-3


@pytest.mark.parametrize("l", [1.0, 4.0, 20.0])
def test_discrete_policy_matches_only_with_scaled_sample_period(l):
    scaled = PendulumHomogeneity(0.7, l).sample_period_s(P.DT_TAU)
    assert scaled == pytest.approx(P.DT_TAU * math.sqrt(l / 9.81))
    assert P.pendulum_loop(0.7, l, zoh_period_s=scaled).residual < EXACT
    assert P.pendulum_loop(0.7, l, zoh_period_s=0.05).residual > 1e-2


def test_ts_itae_is_the_same_for_all_parameters():
    ref = P.pendulum_itae(1.0, 9.81)
    assert ref > 1.0
    for m, l in [(0.5, 1.0), (2.0, 7.0), (3.0, 20.0)]:
        assert P.pendulum_itae(m, l) == pytest.approx(ref, rel=1e-9)


# ----------------------------------------------------------------- the maps themselves


@settings(max_examples=50, deadline=None)
@given(
    m=masses,
    l=lengths,
    x=st.lists(st.floats(-10, 10), min_size=2, max_size=2),
    u=st.floats(-50, 50),
)
def test_pendulum_maps_invert(m, l, x, u):
    h = PendulumHomogeneity(m, l)
    xa = np.array(x)
    np.testing.assert_allclose(h.state_from_nd(h.state_to_nd(xa)), xa, rtol=1e-12, atol=1e-12)
    assert float(h.control_to_nd(h.control_from_nd(u))) == pytest.approx(u, rel=1e-12, abs=1e-12)
    assert float(h.time_from_nd(h.time_to_nd(3.0))) == pytest.approx(3.0)
    assert h.control_limit(30.0 / (1 * 9.81 / 9.81)) == pytest.approx(30.0 * m * l / 9.81)


@settings(max_examples=50, deadline=None)
@given(l=st.floats(0.1, 5.0), x=st.lists(st.floats(-10, 10), min_size=15, max_size=15))
def test_driver_load_and_3d_maps_invert(l, x):
    for form in ActionForm:
        h2 = DriverLoadHomogeneity(l, action=form)
        h3 = SlungLoadHomogeneity(l, action=form)
        x4, x12, x15 = np.array(x[:4]), np.array(x[:12]), np.array(x)
        np.testing.assert_allclose(h2.state_from_nd(h2.state_to_nd(x4)), x4, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(h3.state_from_nd(h3.state_to_nd(x12)), x12, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(h3.state_from_nd(h3.state_to_nd(x15)), x15, rtol=1e-12, atol=1e-12)


def test_theorem_2_scalings_are_the_papers():
    h = DriverLoadHomogeneity(2.0, m_kg=0.1, M_kg=0.9)
    z = h.state_to_nd(np.array([0.3, 1.0, 4.0, 2.0]))
    np.testing.assert_allclose(z, [0.3, math.sqrt(2 / 9.81), 2.0, 2.0 / math.sqrt(2 * 9.81)])
    assert float(h.control_from_nd(1.0)) == pytest.approx(0.1 * 9.81)
    assert h.mass_ratio == pytest.approx(0.1)
    acc = DriverLoadHomogeneity(2.0, action=ActionForm.ACCELERATION)
    assert float(acc.control_from_nd(1.0)) == pytest.approx(9.81)


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), float("inf")])
def test_bad_parameters_are_refused_with_the_name(bad):
    with pytest.raises(ValueError, match="l_m"):
        PendulumHomogeneity(1.0, bad)
    with pytest.raises(ValueError, match="m_kg"):
        DriverLoadHomogeneity(0.5, m_kg=bad)
    with pytest.raises(ValueError, match="dt_tau"):
        SlungLoadHomogeneity(0.5).sample_period_s(bad)
    with pytest.raises(ValueError, match="12 or 15"):
        SlungLoadHomogeneity(0.5).state_to_nd(np.zeros(5))


def test_itae_and_wrap():
    tau = np.linspace(0.0, 2.0, 2001)
    assert float(itae(tau, np.ones_like(tau))) == pytest.approx(2.0, rel=1e-6)
    np.testing.assert_allclose(itae(tau, np.stack([tau, -tau], 1)), [8 / 3, 8 / 3], rtol=1e-6)
    with pytest.raises(ValueError):
        itae(tau, np.ones(3))
    np.testing.assert_allclose(wrap_angle(np.array([np.pi + 0.1, -np.pi - 0.1, 0.2])), [-np.pi + 0.1, np.pi - 0.1, 0.2])

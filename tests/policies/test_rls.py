"""RLS with forgetting (equation ``rls``): batch equivalence, wind-up guard, bad input."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from policies.rls import Rls, RlsState, rls_init, rls_update


def _lstsq_with_prior(phi, y, theta0, cov0, weights=None):
    """Batch answer of RLS: argmin sum w (y - phi psi)^2 + (psi - psi0)^T P0^-1 (psi - psi0)."""
    w = np.ones(len(y)) if weights is None else weights
    root = np.linalg.cholesky(np.linalg.inv(cov0)).T  # R^T R = P0^-1
    a = np.vstack([phi * np.sqrt(w)[:, None], root])
    b = np.concatenate([y * np.sqrt(w), root @ theta0])
    return np.linalg.lstsq(a, b, rcond=None)[0]


def _run(state, phi, y, lam):
    for k in range(len(y)):
        state = rls_update(state, phi[k], y[k], lam)
    return state


@settings(max_examples=40, deadline=None)
@given(
    n=st.integers(1, 4),
    n_samples=st.integers(5, 60),
    seed=st.integers(0, 2**31 - 1),
    scale=st.floats(0.1, 10.0),
)
def test_forgetting_one_equals_lstsq(n, n_samples, seed, scale):
    rng = np.random.default_rng(seed)
    phi = rng.normal(0.0, scale, (n_samples, n))
    y = phi @ rng.normal(0.0, 3.0, n) + rng.normal(0.0, 0.1, n_samples)
    theta0 = rng.normal(0.0, 1.0, n)
    cov0 = 1e6 * np.eye(n)
    state = _run(rls_init(theta0, cov0), phi, y, 1.0)
    expected = _lstsq_with_prior(phi, y, theta0, cov0)
    np.testing.assert_allclose(state.theta, expected, rtol=1e-7, atol=1e-7)
    assert state.n_updates == n_samples


def test_large_prior_is_plain_lstsq():
    rng = np.random.default_rng(3)
    phi = rng.normal(size=(200, 3))
    y = phi @ np.array([1.0, -2.0, 0.5]) + rng.normal(0.0, 0.05, 200)
    state = _run(rls_init(np.zeros(3), 1e10 * np.eye(3)), phi, y, 1.0)
    plain = np.linalg.lstsq(phi, y, rcond=None)[0]
    np.testing.assert_allclose(state.theta, plain, rtol=1e-8, atol=1e-8)
    # and the covariance is (Phi^T Phi + P0^-1)^-1
    np.testing.assert_allclose(
        state.cov, np.linalg.inv(phi.T @ phi + 1e-10 * np.eye(3)), rtol=1e-5, atol=1e-8
    )


def test_forgetting_equals_exponentially_weighted_lstsq():
    rng = np.random.default_rng(4)
    n_samples, lam = 300, 0.98
    phi = rng.normal(size=(n_samples, 2))
    y = phi @ np.array([0.3, 1.7]) + rng.normal(0.0, 0.2, n_samples)
    theta0, cov0 = np.array([1.0, 1.0]), np.diag([1e4, 1e4])
    # a bound far above the prior: never active here, so the update is the paper's exactly
    state = _run(rls_init(theta0, cov0, cov_max=1e12 * np.eye(2)), phi, y, lam)
    w = lam ** np.arange(n_samples - 1, -1, -1)
    expected = _lstsq_with_prior(phi, y, theta0, cov0 * lam**-n_samples, w)
    np.testing.assert_allclose(state.theta, expected, rtol=1e-6, atol=1e-8)


def test_tracks_a_step_in_the_parameters():
    rng = np.random.default_rng(5)
    est = Rls(np.zeros(2), np.diag([100.0, 100.0]), forgetting=0.95)
    for k in range(400):
        truth = np.array([1.0, 2.0]) if k < 200 else np.array([1.5, 1.0])
        phi = rng.normal(size=2)
        est.update(phi, float(phi @ truth))
    # the old data keep a weight 0.95^200 ~ 4e-5 of the information
    np.testing.assert_allclose(est.theta, [1.5, 1.0], atol=2e-4)


def test_zero_excitation_keeps_estimate_and_covariance_bounded():
    rng = np.random.default_rng(6)
    cov0 = np.diag([1e-4, 1.0])  # badly scaled, as the pendulum's [1/(m l^2), g/l]
    state = rls_init([0.01, 1.4], cov0)
    for _ in range(200):
        phi = rng.normal(size=2) * [50.0, 1.0]
        state = rls_update(state, phi, float(phi @ [0.012, 1.2]), 0.998)
    theta_excited = state.theta.copy()
    for _ in range(20_000):  # 0.998^-20000 ~ e^40 without the guard
        state = rls_update(state, np.zeros(2), 0.0, 0.998)
    np.testing.assert_allclose(state.theta, theta_excited)
    assert np.all(np.isfinite(state.cov))
    eig = np.linalg.eigvalsh(np.linalg.solve(np.linalg.cholesky(cov0), state.cov))
    assert np.max(np.abs(eig)) <= 1.0 + 1e-9
    np.testing.assert_allclose(state.cov, state.cov.T, atol=0.0)
    assert np.min(np.linalg.eigvalsh(state.cov)) >= -1e-15


def test_excitation_in_one_direction_bounds_only_the_other():
    state = rls_init(np.zeros(2), np.eye(2))
    for k in range(5000):
        state = rls_update(state, np.array([1.0, 0.0]), 0.7 + 0.0 * k, 0.99)
    np.testing.assert_allclose(state.theta[0], 0.7, atol=1e-9)
    assert state.cov[1, 1] == pytest.approx(1.0)  # unexcited: held at the bound
    assert state.cov[0, 0] < 0.02  # excited: still forgets at the paper's rate
    assert state.cov[0, 0] == pytest.approx(1.0 - 0.99, rel=1e-6)


def test_prediction_after_bursts_is_not_wound_up():
    """A burst after a long quiet spell must not overshoot the estimate."""
    rng = np.random.default_rng(7)
    state = rls_init(np.zeros(1), np.array([10.0]))
    for _ in range(50):
        phi = rng.normal(size=1)
        state = rls_update(state, phi, float(2.0 * phi[0]), 0.99)
    for _ in range(10_000):
        state = rls_update(state, np.array([1e-9]), 0.0, 0.99)
    assert state.cov[0, 0] <= 10.0 + 1e-9
    state = rls_update(state, np.array([1.0]), 2.0 + 0.1, 0.99)  # one noisy sample
    assert abs(state.theta[0] - 2.0) <= 0.1 + 1e-6


@pytest.mark.parametrize(
    ("phi", "y", "lam", "match"),
    [
        ([np.nan, 1.0], 1.0, 0.99, "phi"),
        ([np.inf, 1.0], 1.0, 0.99, "phi"),
        ([1.0, 1.0], np.nan, 0.99, "y"),
        ([1.0, 1.0], -np.inf, 0.99, "y"),
        ([1.0, 1.0, 1.0], 1.0, 0.99, "phi must have shape"),
        ([[1.0, 1.0]], 1.0, 0.99, "phi must have shape"),
        ([1.0, 1.0], [1.0, 2.0], 0.99, "y must be a scalar"),
        ([1.0, 1.0], 1.0, 0.0, "forgetting"),
        ([1.0, 1.0], 1.0, 1.0001, "forgetting"),
        ([1.0, 1.0], 1.0, -0.5, "forgetting"),
        ([1.0, 1.0], 1.0, np.nan, "forgetting"),
    ],
)
def test_bad_update_input_is_a_clear_error(phi, y, lam, match):
    state = rls_init(np.zeros(2), np.eye(2))
    with pytest.raises(ValueError, match=match):
        rls_update(state, phi, y, lam)


@pytest.mark.parametrize(
    ("theta0", "cov0", "match"),
    [
        ([np.nan, 0.0], np.eye(2), "theta0"),
        ([], np.eye(0), "theta0"),
        ([0.0, 0.0], np.eye(3), "cov0 must have shape"),
        ([0.0, 0.0], [[1.0, 0.5], [0.0, 1.0]], "cov0 must be symmetric"),
        ([0.0, 0.0], [1.0, -1.0], "cov0 must be positive definite"),
        ([0.0, 0.0], [[1.0, np.inf], [np.inf, 1.0]], "cov0 must be finite"),
    ],
)
def test_bad_initial_state_is_a_clear_error(theta0, cov0, match):
    with pytest.raises(ValueError, match=match):
        rls_init(theta0, cov0)


def test_state_is_immutable_and_update_is_pure():
    state = rls_init([1.0, 2.0], np.eye(2))
    new = rls_update(state, [1.0, 0.5], 3.0, 0.99)
    np.testing.assert_array_equal(state.theta, [1.0, 2.0])
    assert isinstance(new, RlsState) and new is not state
    with pytest.raises(ValueError):
        new.theta[0] = 5.0  # read-only array
    with pytest.raises(AttributeError):
        new.n_updates = 3  # type: ignore[misc]
    assert Rls([0.0], [1.0], forgetting=0.9).forgetting == 0.9
    with pytest.raises(ValueError, match="forgetting"):
        Rls([0.0], [1.0], forgetting=1.5)


def _same_state(a: RlsState, b: RlsState) -> bool:
    return (
        a.theta.tobytes() == b.theta.tobytes()
        and a.cov.tobytes() == b.cov.tobytes()
        and a.n_updates == b.n_updates
        and np.float64(a.last_error).tobytes() == np.float64(b.last_error).tobytes()
        and not a.theta.flags.writeable
        and not a.cov.flags.writeable
    )


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    lam=st.sampled_from([1.0, 0.999, 0.99, 0.9]),
    prior=st.floats(1e-6, 1e6),
    scale=st.floats(1e-6, 1e3),
)
def test_the_one_parameter_path_is_the_matrix_form_bit_for_bit(seed, lam, prior, scale):
    """n = 1 takes the float path; it must give the matrix form's floats exactly, also while
    the covariance bound clamps (regressors near zero let P grow by 1/lambda per update)."""
    _run_both(seed, lam, prior, scale)  # asserts after every update


def _run_both(seed: int, lam: float, prior: float, scale: float) -> int:
    """200 updates by both paths, compared after each; returns how many ended at the bound."""
    from policies.rls import _update_matrix

    rng = np.random.default_rng(seed)
    fast = slow = rls_init([rng.normal()], [prior])
    clamped = 0
    for k in range(200):
        phi = float(rng.normal(0.0, scale)) if k % 3 else float(rng.normal(0.0, 1e-9))
        y = float(rng.normal(0.0, 2.0 * scale))
        fast = rls_update(fast, [phi], y, lam)
        slow = _update_matrix(slow, np.array([phi]), y, lam)
        assert _same_state(fast, slow), f"update {k}"
        clamped += bool(fast.cov[0, 0] == fast.cov_max[0, 0])
    return clamped


def test_the_one_parameter_path_falls_back_at_the_covariance_bound():
    # regressors of 1e-6 barely shrink P, forgetting 0.9 grows it: the bound clamps it
    assert _run_both(seed=3, lam=0.9, prior=1.0, scale=1e-6) > 100


def test_the_one_parameter_path_raises_as_the_matrix_form_does():
    state = rls_init([1.0], [1.0])
    huge = rls_init([1.0], [1e300])
    with pytest.warns(RuntimeWarning), pytest.raises(ValueError, match="overflowed"):
        rls_update(huge, [1e-100], 1e250, 0.5)  # the gain times the error: inf
    with pytest.raises(ValueError, match="phi must be finite"):
        rls_update(state, [float("nan")], 1.0, 0.99)
    with pytest.raises(ValueError, match="y must be finite"):
        rls_update(state, [1.0], float("inf"), 0.99)
    with pytest.raises(ValueError, match="y must be a scalar"):
        rls_update(state, [1.0], np.array([1.0, 2.0]), 0.99)
    assert rls_update(state, [1.0], np.float64(2.0), 0.99).n_updates == 1

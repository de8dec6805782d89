"""policies.smallvec: the same answers as numpy's generic functions, bit for bit."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from policies.smallvec import all_finite, norm


def test_norm_is_numpy_norm_bit_for_bit() -> None:
    rng = np.random.default_rng(0)
    for _ in range(20_000):
        v = rng.normal(size=int(rng.integers(1, 6))) * 10.0 ** rng.uniform(-150, 150)
        assert norm(v) == float(np.linalg.norm(v))
        assert type(norm(v)) is float


def test_norm_of_extremes_matches_numpy() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # the overflow numpy warns about too
        for v in ([1e200, 1e200], [np.nan, 0.0], [np.inf, 1.0], [0.0, -0.0], [5e-324, 0.0]):
            a, b = norm(np.array(v)), float(np.linalg.norm(np.array(v)))
            assert a == b or (np.isnan(a) and np.isnan(b))


@pytest.mark.parametrize(
    "values",
    [
        [1.0, 2.0, 3.0],
        [1.0, np.nan, 2.0],
        [np.inf, 0.0, 0.0],
        [-np.inf],
        [1e308, -1e308],
        [],
        [1, 2, 3],
        np.zeros((2, 3)),
        np.array([[1.0, np.nan], [0.0, 0.0]]),
        np.array([1.0, np.inf], dtype=np.float32),
    ],
)
def test_all_finite_is_numpy_isfinite_all(values: object) -> None:
    assert all_finite(values) is bool(np.all(np.isfinite(values)))  # type: ignore[call-overload]

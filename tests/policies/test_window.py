"""Rolling windows and their robust statistics, against a deque and np.median as the oracle."""

from __future__ import annotations

import math
from collections import deque

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from policies.window import (
    RobustWindow,
    RollingWindow,
    median,
    robust_location,
    sorted_robust_location,
)

finite = st.floats(-1e6, 1e6, allow_nan=False)


@given(st.lists(finite, min_size=1, max_size=400))
def test_median_equals_numpy_bit_for_bit(values: list[float]) -> None:
    a = np.array(values)
    assert median(a) == float(np.median(a))


def test_median_of_an_empty_window_is_an_error() -> None:
    with pytest.raises(ValueError, match="empty"):
        median(np.empty(0))


def test_robust_location_is_median_and_floored_mad() -> None:
    a = np.array([1.0, 2.0, 3.0, 4.0, 100.0])
    med, spread = robust_location(a, 0.0)
    assert med == 3.0 and spread == pytest.approx(1.4826 * 1.0)
    assert robust_location(np.full(9, 0.5), 1e-3) == (0.5, 1e-3)


@settings(max_examples=200)
@given(
    st.integers(1, 40),
    st.lists(st.tuples(st.sampled_from(["append", "drop", "clear"]), finite), max_size=300),
)
def test_bounded_window_behaves_like_a_deque_with_maxlen(
    maxlen: int, ops: list[tuple[str, float]]
) -> None:
    w, ref = RollingWindow(maxlen=maxlen), deque[float](maxlen=maxlen)
    for op, x in ops:
        if op == "append":
            w.append(x)
            ref.append(x)
        elif op == "drop" and ref:
            w.drop_front()
            ref.popleft()
        elif op == "clear":
            w.clear()
            ref.clear()
        assert len(w) == len(ref) and bool(w) == bool(ref)
        assert w.values.tolist() == list(ref)


@given(st.lists(st.floats(0.0, 1.0), min_size=1, max_size=600), st.floats(0.0, 1.0))
def test_unbounded_rows_grow_and_drop_older_by_time(steps: list[float], keep: float) -> None:
    w = RollingWindow(width=3, capacity=4)
    t, ts = 0.0, []
    for dt in steps:
        t += dt + 1e-3  # strictly increasing, as the estimators' frames are
        w.append(np.array([t, 2.0 * t, -t]))
        ts.append(t)
    assert len(w) == len(ts) and w.values[:, 0].tolist() == ts
    np.testing.assert_array_equal(w.values[:, 1], 2.0 * w.values[:, 0])
    cutoff = t - keep
    w.drop_older(0, cutoff)
    assert w.values[:, 0].tolist() == [x for x in ts if x >= cutoff]


def test_bad_maxlen_is_an_error() -> None:
    with pytest.raises(ValueError, match="maxlen"):
        RollingWindow(maxlen=0)


@given(st.lists(st.floats(0.0, 1.0), min_size=1, max_size=200), st.integers(0, 50))
def test_robust_window_statistics_follow_every_change(values: list[float], drop: int) -> None:
    w = RobustWindow(maxlen=64, min_spread=1e-3)
    for x in values:
        w.append(x)
        assert w.stats() == robust_location(w.values, 1e-3)
        assert w.stats() is w.stats()  # asked twice, computed once
    if drop < len(w):
        w.drop_front(drop)
        assert w.stats() == robust_location(w.values, 1e-3)


@given(
    st.lists(
        st.one_of(
            st.tuples(st.just("add"), st.sampled_from([0.0, 0.25, 0.5, 0.5, 1.0, -0.5, 1e-9, 3.0])),
            st.tuples(st.just("add"), st.floats(-10.0, 10.0)),
            st.tuples(st.just("drop"), st.integers(0, 5)),
        ),
        max_size=300,
    )
)
def test_robust_window_sorted_statistics_are_robust_location_bit_for_bit(
    ops: list[tuple[str, float]],
) -> None:
    """Ties, a full window (the oldest leaves), drops: the sorted-list statistics stay equal
    to the two partitions over the samples, float for float."""
    w = RobustWindow(maxlen=9, min_spread=0.0)
    for op, x in ops:
        if op == "add":
            w.append(x)
        else:
            w.drop_front(int(x))
        if w:
            assert w.stats() == robust_location(w.values, 0.0)


def test_sorted_robust_location_matches_partitions_on_random_windows() -> None:
    rng = np.random.default_rng(5)
    for n in [*range(1, 40), 249, 250, 500, 1000]:
        for _ in range(20):
            a = rng.normal(0.5, 1e-3, n)
            if n > 3:
                a[rng.integers(0, n, n // 4)] = a[0]  # ties
            assert sorted_robust_location(sorted(a.tolist()), 1e-6) == robust_location(a, 1e-6)


def test_robust_window_takes_finite_samples_only() -> None:
    w = RobustWindow(maxlen=8, min_spread=0.0)
    w.append(1.0)
    for bad in (math.nan, math.inf, -math.inf):
        with pytest.raises(ValueError, match="finite"):
            w.append(bad)
    assert len(w) == 1 and w.stats() == (1.0, 0.0)


def test_sorted_robust_location_of_nothing_is_an_error() -> None:
    with pytest.raises(ValueError, match="empty"):
        sorted_robust_location([], 0.0)

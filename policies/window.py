"""Rolling sample windows in preallocated arrays, and the robust statistics taken over them.

The cable estimators (:mod:`policies.cable`) keep seconds of mocap-rate samples and take a
median and a MAD over them on every frame. Kept in a ``deque`` and copied out with
``np.fromiter`` each time, and reduced with ``np.median`` (whose generic machinery costs
four times the partition it does), those statistics were most of the companion's frame
time. :class:`RollingWindow` keeps the samples contiguous in one array, so a window is a
view, and :func:`median` is ``np.median`` through one ``np.partition``: the same value,
bit for bit. :class:`RobustWindow` also keeps its samples sorted (a sample in or out is
a bisection and a move of the list), so its median and MAD are read off in a few dozen
steps (:func:`sorted_robust_location`) instead of two partitions of the whole window.
"""

from __future__ import annotations

import math
from bisect import bisect_left, insort
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


def median(a: Array) -> float:
    """``np.median`` of a non-empty 1-D array of finite values, via one partition.

    Equal to ``float(np.median(a))`` (the mean of the two middle values for an even size).
    """
    n = int(a.shape[0])
    if n == 0:
        raise ValueError("median of an empty window")
    k = n // 2
    if n % 2:
        return float(np.partition(a, k)[k])
    p = np.partition(a, (k - 1, k))
    return 0.5 * (float(p[k - 1]) + float(p[k]))


def robust_location(d: Array, min_spread: float) -> tuple[float, float]:
    """Median and robust sigma (1.4826 MAD, floored at ``min_spread``) of the samples ``d``."""
    med = median(d)
    spread = 1.4826 * median(np.abs(d - med))
    return med, max(spread, min_spread)


def _kth_deviation(s: Sequence[float], split: int, m: float, k: int) -> float:
    """The ``k``-th smallest (from 0) of ``|x - m|`` over the sorted samples ``s``.

    ``split`` is ``bisect_left(s, m)``: left of it the deviations ``m - x`` grow leftwards,
    from it on ``x - m`` grow rightwards (``m - x`` is ``-(x - m)`` exactly, so each is the
    ``abs(x - m)`` numpy computes). The two ascending runs are merged by bisecting on how
    many of the ``k + 1`` smallest come from the left one.
    """
    n_left, n_right = split, len(s) - split
    lo, hi = max(0, k + 1 - n_right), min(k + 1, n_left)
    while lo <= hi:
        i = (lo + hi) // 2  # taken from the left run; j = k + 1 - i from the right one
        j = k + 1 - i
        if i < n_left and j > 0 and s[split + j - 1] - m > m - s[split - 1 - i]:
            lo = i + 1  # the right run's last taken exceeds the left run's next: take more left
        elif i > 0 and j < n_right and m - s[split - i] > s[split + j] - m:
            hi = i - 1  # the left run's last taken exceeds the right run's next: take fewer
        else:
            left = m - s[split - i] if i > 0 else -math.inf
            right = s[split + j - 1] - m if j > 0 else -math.inf
            return left if left > right else right
    raise ValueError(f"no {k}-th deviation among {len(s)} samples (not sorted, or not finite)")


def sorted_robust_location(s: Sequence[float], min_spread: float) -> tuple[float, float]:
    """:func:`robust_location` of the samples whose sorted values are ``s``, bit for bit.

    The median and the MAD are order statistics (of the samples, and of their absolute
    deviations from the median), which do not depend on how they are found: the same
    middle values, combined by the same formula, give the same floats.
    """
    n = len(s)
    if n == 0:
        raise ValueError("median of an empty window")
    k = n // 2
    med = s[k] if n % 2 else 0.5 * (s[k - 1] + s[k])
    split = bisect_left(s, med)
    if n % 2:
        mad = _kth_deviation(s, split, med, k)
    else:
        mad = 0.5 * (_kth_deviation(s, split, med, k - 1) + _kth_deviation(s, split, med, k))
    return med, max(1.4826 * mad, min_spread)


class RollingWindow:
    """A FIFO of float64 rows (scalars when ``width`` is None) in one preallocated array.

    ``append`` adds at the back (dropping the oldest row when ``maxlen`` is reached),
    ``drop_front`` removes from the front, and :attr:`values` is a view of the rows in
    order, valid until the next ``append``. The storage is twice the capacity: when the
    back reaches its end the live rows move to the front, once per capacity appends.
    Without ``maxlen`` the capacity doubles as needed.
    """

    __slots__ = ("_buf", "_hi", "_lo", "_maxlen")

    def __init__(
        self, maxlen: int | None = None, width: int | None = None, capacity: int = 256
    ) -> None:
        if maxlen is not None and maxlen < 1:
            raise ValueError(f"maxlen must be >= 1, got {maxlen}")
        self._maxlen = maxlen
        cap = maxlen if maxlen is not None else max(1, capacity)
        shape: tuple[int, ...] = (2 * cap,) if width is None else (2 * cap, width)
        self._buf: Array = np.empty(shape, np.float64)
        self._lo = 0
        self._hi = 0

    def __len__(self) -> int:
        return self._hi - self._lo

    def __bool__(self) -> bool:
        return self._hi > self._lo

    @property
    def values(self) -> Array:
        """The rows, oldest first (a view)."""
        return self._buf[self._lo : self._hi]

    def append(self, row: Array | float) -> None:
        """Add a row at the back (the oldest one leaves when the window is full)."""
        if self._maxlen is not None and self._hi - self._lo >= self._maxlen:
            self._lo += 1
        if self._hi == self._buf.shape[0]:
            n = self._hi - self._lo
            if self._maxlen is None and 2 * n > self._buf.shape[0]:
                grown = np.empty((2 * self._buf.shape[0], *self._buf.shape[1:]), np.float64)
                grown[:n] = self._buf[self._lo : self._hi]
                self._buf = grown
            else:
                self._buf[:n] = self._buf[self._lo : self._hi]
            self._lo, self._hi = 0, n
        self._buf[self._hi] = row
        self._hi += 1

    def drop_front(self, count: int = 1) -> None:
        """Remove the ``count`` oldest rows (all of them if fewer)."""
        self._lo = min(self._lo + max(0, count), self._hi)

    def drop_older(self, column: int | None, before: float) -> None:
        """Remove the leading rows whose value (or ``column``) is below ``before``: for a
        window ordered by time, everything older than ``before``."""
        v = self.values if column is None else self.values[:, column]
        self._lo += int(np.searchsorted(v, before, side="left"))

    def clear(self) -> None:
        """Remove every row."""
        self._lo = self._hi = 0


class RobustWindow:
    """A window of finite scalar samples with its median and robust sigma (:func:`robust_location`),
    computed at most once per change of the window, however often they are asked for.

    The cable estimators gate each new distance on the window's statistics and then use
    the statistics of the window with it: while the window is unchanged between the two
    (a rejected sample, or the next frame's gate), the second asks cost nothing. Beside
    the samples in arrival order it keeps them sorted, from which the statistics are read
    (:func:`sorted_robust_location`, the same floats as :func:`robust_location`).
    """

    __slots__ = ("_maxlen", "_sorted", "_stats", "min_spread", "window")

    def __init__(self, maxlen: int, min_spread: float) -> None:
        self.window = RollingWindow(maxlen=maxlen)
        self._maxlen = maxlen
        self.min_spread = min_spread
        self._sorted: list[float] = []
        self._stats: tuple[float, float] | None = None

    def __len__(self) -> int:
        return len(self.window)

    def __bool__(self) -> bool:
        return bool(self.window)

    @property
    def values(self) -> Array:
        """The samples, oldest first (a view)."""
        return self.window.values

    def stats(self) -> tuple[float, float]:
        """Median and robust sigma of the samples now (the window must not be empty)."""
        if self._stats is None:
            self._stats = sorted_robust_location(self._sorted, self.min_spread)
        return self._stats

    def append(self, x: float) -> None:
        """Add a finite sample (the oldest leaves when full); ValueError for NaN or inf."""
        if not math.isfinite(x):
            raise ValueError(f"a robust window takes finite samples, got {x!r}")
        window = self.window
        if len(window) >= self._maxlen:
            self._unsort(window.values[:1].tolist())
        window.append(x)
        insort(self._sorted, float(window.values[-1]))  # the value as stored (float64)
        self._stats = None

    def drop_front(self, count: int) -> None:
        """Remove the ``count`` oldest samples."""
        if count > 0:
            self._unsort(self.window.values[:count].tolist())
            self.window.drop_front(count)
            self._stats = None

    def _unsort(self, leaving: list[float]) -> None:
        s = self._sorted
        for v in leaving:
            del s[bisect_left(s, v)]

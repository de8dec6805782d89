"""Rolling sample windows in preallocated arrays, and the robust statistics taken over them.

The cable estimators (:mod:`policies.cable`) keep seconds of mocap-rate samples and take a
median and a MAD over them on every frame. Kept in a ``deque`` and copied out with
``np.fromiter`` each time, and reduced with ``np.median`` (whose generic machinery costs
four times the partition it does), those statistics were most of the companion's frame
time. :class:`RollingWindow` keeps the samples contiguous in one array, so a window is a
view, and :func:`median` is ``np.median`` through one ``np.partition``: the same value,
bit for bit.
"""

from __future__ import annotations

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
    """A window of scalar samples with its median and robust sigma (:func:`robust_location`),
    computed at most once per change of the window, however often they are asked for.

    The cable estimators gate each new distance on the window's statistics and then use
    the statistics of the window with it: while the window is unchanged between the two
    (a rejected sample, or the next frame's gate), the second asks cost nothing.
    """

    __slots__ = ("_stats", "min_spread", "window")

    def __init__(self, maxlen: int, min_spread: float) -> None:
        self.window = RollingWindow(maxlen=maxlen)
        self.min_spread = min_spread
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
            self._stats = robust_location(self.window.values, self.min_spread)
        return self._stats

    def append(self, x: float) -> None:
        """Add a sample (the oldest leaves when full)."""
        self.window.append(x)
        self._stats = None

    def drop_front(self, count: int) -> None:
        """Remove the ``count`` oldest samples."""
        if count > 0:
            self.window.drop_front(count)
            self._stats = None

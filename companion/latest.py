"""The latest value of a stream, with its timestamp: how companion tasks share state.

A :class:`Latest` holds one value, the injected clock's time it was set and a
sequence number, so a reader can always measure staleness (``age_s``) instead of
draining an unbounded queue. ``await latest.wait_next(timeout_s)`` wakes on the next
``set``; every wait is bounded. ``set`` must be called from the event loop's thread
(a thread hands values over with ``loop.call_soon_threadsafe(latest.set, value)``).
"""

from __future__ import annotations

import asyncio
import math
import time
from collections.abc import Callable
from typing import Generic, TypeVar

T = TypeVar("T")

Clock = Callable[[], float]
"""A monotonic clock in seconds (``time.monotonic`` on a vehicle, a lockstep clock in tests)."""


class Latest(Generic[T]):
    """One value with the time it was set (``stamp_s``, on ``clock``) and a sequence number."""

    __slots__ = ("_clock", "_event", "_seq", "_stamp_s", "_value")

    def __init__(self, clock: Clock = time.monotonic, value: T | None = None) -> None:
        self._clock = clock
        self._value: T | None = None
        self._stamp_s = math.nan
        self._seq = 0
        self._event: asyncio.Event | None = None
        if value is not None:
            self.set(value)

    def set(self, value: T, stamp_s: float | None = None) -> None:
        """Store ``value`` stamped ``stamp_s`` (default: now on the clock) and wake waiters."""
        self._value = value
        self._stamp_s = self._clock() if stamp_s is None else float(stamp_s)
        self._seq += 1
        event = self._event
        if event is not None:
            self._event = None
            event.set()

    @property
    def value(self) -> T | None:
        """The latest value, or ``None`` before the first ``set``."""
        return self._value

    def get(self) -> T:
        """The latest value; :class:`LookupError` before the first ``set``."""
        if self._value is None:
            raise LookupError("no value has been set yet")
        return self._value

    @property
    def stamp_s(self) -> float:
        """Clock time of the last ``set`` (NaN before the first)."""
        return self._stamp_s

    @property
    def seq(self) -> int:
        """How many times a value was set."""
        return self._seq

    @property
    def has_value(self) -> bool:
        """Whether a value was ever set."""
        return self._seq > 0

    def age_s(self, now_s: float | None = None) -> float:
        """Seconds since the last ``set`` (``inf`` before the first)."""
        if self._seq == 0:
            return math.inf
        now = self._clock() if now_s is None else now_s
        return now - self._stamp_s

    def is_fresh(self, max_age_s: float, now_s: float | None = None) -> bool:
        """Whether a value exists and is at most ``max_age_s`` old."""
        return self.age_s(now_s) <= max_age_s

    async def wait_next(self, timeout_s: float) -> T:
        """The next value set after this call; :class:`TimeoutError` after ``timeout_s``."""
        if not timeout_s >= 0.0:
            raise ValueError(f"timeout_s must be >= 0, got {timeout_s!r}")
        if self._event is None:
            self._event = asyncio.Event()
        event = self._event
        async with asyncio.timeout(timeout_s):
            await event.wait()
        return self.get()

    async def wait_value(self, timeout_s: float) -> T:
        """The current value if one exists, else the first one set within ``timeout_s``."""
        if self._value is not None:
            return self._value
        return await self.wait_next(timeout_s)

    def __repr__(self) -> str:
        return f"Latest(seq={self._seq}, stamp_s={self._stamp_s:.6f}, value={self._value!r})"

"""Latest[T]: value, stamp, age on the injected clock, bounded waits for the next value."""

from __future__ import annotations

import asyncio
import math

import pytest

from companion.latest import Latest


class FakeClock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def test_value_stamp_age() -> None:
    clock = FakeClock()
    latest: Latest[int] = Latest(clock)
    assert latest.value is None and not latest.has_value and latest.seq == 0
    assert latest.age_s() == math.inf and not latest.is_fresh(10.0)
    with pytest.raises(LookupError):
        latest.get()
    latest.set(5)
    clock.t = 100.25
    assert latest.get() == 5 and latest.stamp_s == 100.0 and latest.seq == 1
    assert latest.age_s() == pytest.approx(0.25)
    assert latest.is_fresh(0.3) and not latest.is_fresh(0.2)
    latest.set(6, stamp_s=99.0)
    assert latest.age_s(now_s=100.0) == pytest.approx(1.0)


async def test_wait_next_wakes_and_times_out() -> None:
    latest: Latest[str] = Latest(FakeClock())
    with pytest.raises(TimeoutError):
        await latest.wait_next(0.01)
    loop = asyncio.get_running_loop()
    loop.call_soon(latest.set, "a")
    assert await latest.wait_next(1.0) == "a"
    assert await latest.wait_value(0.0) == "a"  # current value, no wait
    waiters = [asyncio.create_task(latest.wait_next(1.0)) for _ in range(3)]
    await asyncio.sleep(0)
    latest.set("b")
    assert await asyncio.gather(*waiters) == ["b", "b", "b"]
    with pytest.raises(ValueError):
        await latest.wait_next(float("nan"))


async def test_thread_handoff() -> None:
    latest: Latest[int] = Latest(FakeClock())
    loop = asyncio.get_running_loop()
    waiter = asyncio.create_task(latest.wait_next(2.0))
    await asyncio.sleep(0)
    await asyncio.to_thread(loop.call_soon_threadsafe, latest.set, 42)
    assert await waiter == 42

"""Request/answer exchanges with the vehicle: COMMAND_LONG -> COMMAND_ACK, PARAM -> PARAM_VALUE.

One :class:`CommandChannel` per link serializes the exchanges (one outstanding command
at a time, as MAVLink expects of a sender), resends after ``timeout_s`` with the
confirmation field incremented, stops resending once the vehicle answers IN_PROGRESS
(waiting, bounded, for the final result), and counts retries and timeouts. Every wait
is bounded by ``tries x timeout_s`` (plus at most 10 timeouts after IN_PROGRESS).
"""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import Callable, Sequence
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from companion.link.base import CommandRejectedError, CommandTimeoutError, LinkError

MAV_RESULT_ACCEPTED = 0
MAV_RESULT_IN_PROGRESS = 5
_MAX_IN_PROGRESS_WAITS = 10


def enum_name(enum: str, value: int) -> str:
    """The MAVLink enum entry's name (``MAV_CMD_NAV_TAKEOFF``), or ``ENUM(value)``."""
    entry = mavlink2.enums.get(enum, {}).get(value)
    return entry.name if entry is not None else f"{enum}({value})"


class CommandChannel:
    """COMMAND_LONG and parameter exchanges over ``send(msg) -> bool``."""

    def __init__(
        self,
        mav: Any,
        send: Callable[[Any], bool],
        target: Callable[[], tuple[int, int]],
        source_system: int,
        timeout_s: float,
        retries: int,
    ) -> None:
        self._mav = mav
        self._send = send
        self._target = target
        self._source_system = source_system
        self.timeout_s = timeout_s
        self.retries = retries
        self._lock = asyncio.Lock()
        self._ack_waiter: tuple[int, asyncio.Future[int]] | None = None
        self._in_progress = False
        self._param_waiters: dict[str, asyncio.Future[tuple[float, int]]] = {}
        self.param_types: dict[str, int] = {}
        """MAV_PARAM_TYPE of every parameter the vehicle has reported."""
        self.retries_sent = 0
        self.timeouts = 0

    # ---------------------------------------------------------------- answers (from the receive path)
    def on_command_ack(self, msg: Any) -> None:
        waiter = self._ack_waiter
        if waiter is None or msg.command != waiter[0] or waiter[1].done():
            return
        if getattr(msg, "target_system", 0) not in (0, self._source_system):
            return
        if msg.result == MAV_RESULT_IN_PROGRESS:
            self._in_progress = True
            return
        waiter[1].set_result(int(msg.result))

    def on_param_value(self, msg: Any) -> None:
        name = str(msg.param_id)
        self.param_types[name] = int(msg.param_type)
        fut = self._param_waiters.get(name)
        if fut is not None and not fut.done():
            fut.set_result((float(msg.param_value), int(msg.param_type)))

    def cancel_all(self) -> None:
        """Fail every pending wait with :class:`LinkError` (the link is closing)."""
        if self._ack_waiter is not None and not self._ack_waiter[1].done():
            self._ack_waiter[1].set_exception(
                LinkError("the link closed while waiting for a COMMAND_ACK")
            )
        for name, fut in self._param_waiters.items():
            if not fut.done():
                fut.set_exception(LinkError(f"the link closed while waiting for parameter {name}"))

    # ---------------------------------------------------------------- exchanges
    async def command_long(
        self,
        command: int,
        params: Sequence[float] = (),
        *,
        timeout_s: float | None = None,
        retries: int | None = None,
    ) -> None:
        """Send COMMAND_LONG until its ACCEPTED ack; CommandRejectedError / CommandTimeoutError otherwise."""
        name = enum_name("MAV_CMD", command)
        p = [*map(float, params), *([0.0] * 7)][:7]
        per_try_s = self.timeout_s if timeout_s is None else timeout_s
        tries = 1 + (self.retries if retries is None else retries)
        async with self._lock:
            fut: asyncio.Future[int] = asyncio.get_running_loop().create_future()
            self._ack_waiter = (command, fut)
            try:
                result: int = await self._exchange(
                    fut,
                    lambda n: self._send(
                        self._mav.command_long_encode(*self._target(), command, n, *p)
                    ),
                    per_try_s,
                    tries,
                    name,
                )
            finally:
                self._ack_waiter = None
        if result != MAV_RESULT_ACCEPTED:
            raise CommandRejectedError(name, result, enum_name("MAV_RESULT", result))

    async def param(self, name: str, make_msg: Callable[[], Any]) -> tuple[float, int]:
        """Send ``make_msg()`` (PARAM_REQUEST_READ or PARAM_SET) until PARAM_VALUE ``name`` answers."""
        if not 0 < len(name) <= 16 or not name.isascii():
            raise ValueError(f"a MAVLink parameter name is 1..16 ASCII characters, got {name!r}")
        async with self._lock:
            fut: asyncio.Future[tuple[float, int]] = asyncio.get_running_loop().create_future()
            self._param_waiters[name] = fut
            try:
                result: tuple[float, int] = await self._exchange(
                    fut,
                    lambda _n: self._send(make_msg()),
                    self.timeout_s,
                    1 + self.retries,
                    f"parameter {name}",
                )
            finally:
                self._param_waiters.pop(name, None)
                with contextlib.suppress(asyncio.CancelledError):
                    fut.cancel()
        return result

    async def _exchange(
        self,
        fut: asyncio.Future[Any],
        send: Callable[[int], bool],
        per_try_s: float,
        tries: int,
        what: str,
    ) -> Any:
        attempt = 0
        in_progress_waits = 0
        self._in_progress = False
        send(attempt)
        while True:
            try:
                async with asyncio.timeout(per_try_s):
                    return await asyncio.shield(fut)
            except TimeoutError:
                # once the vehicle said IN_PROGRESS, wait (bounded) instead of resending
                if self._in_progress and in_progress_waits < _MAX_IN_PROGRESS_WAITS:
                    in_progress_waits += 1
                    continue
                attempt += 1
                if attempt >= tries:
                    self.timeouts += 1
                    raise CommandTimeoutError(
                        f"{what}: no answer from the vehicle after {tries} tries of {per_try_s:g} s"
                    ) from None
                self.retries_sent += 1
                send(attempt)

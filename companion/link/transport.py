"""The MAVLink datagram endpoint: bytes in, decoded messages out, never a crash.

:class:`MavlinkDatagramProtocol` feeds each UDP datagram to the codec's
``parse_buffer`` on the event loop (no blocking receive anywhere), counts what it
drops (malformed bytes, bad or replayed signatures, unsigned frames while a key is
configured, truncated frames; a MAVLink frame never spans datagrams, so leftovers are
discarded rather than glued to the next datagram), taps every accepted frame in and
out into an optional :class:`FrameSink` (the ``.tlog`` writer) and hands each
message to a callback.
"""

from __future__ import annotations

import asyncio
import logging
import struct
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol, cast

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from companion.link.codec import HardenedMAVLink

log = logging.getLogger(__name__)

Address = tuple[str, int]


class FrameSink(Protocol):
    """Takes raw MAVLink frames with a unix-time microsecond stamp; must not block."""

    def write(self, t_us: int, frame: bytes) -> bool: ...


@dataclass(slots=True)
class RawCounters:
    """Mutable counters owned by the protocol (snapshot them into LinkStats)."""

    rx: int = 0
    tx: int = 0
    bad_data: int = 0
    unknown_msgid: int = 0
    tx_no_peer: int = 0
    tx_errors: int = 0
    handler_errors: int = 0
    tlog_dropped: int = 0


class MavlinkDatagramProtocol(asyncio.DatagramProtocol):
    """UDP endpoint around a :class:`HardenedMAVLink` codec."""

    def __init__(
        self,
        mav: HardenedMAVLink,
        on_message: Callable[[Any, Address], None],
        sink: FrameSink | None = None,
        wall_clock: Callable[[], float] = time.time,
    ) -> None:
        self.mav = mav
        self.on_message = on_message
        self.sink = sink
        self.wall_clock = wall_clock
        self.counters = RawCounters()
        self.transport: asyncio.DatagramTransport | None = None
        self.peer: Address | None = None

    # asyncio callbacks -------------------------------------------------
    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = cast(asyncio.DatagramTransport, transport)

    def connection_lost(self, exc: Exception | None) -> None:
        self.transport = None

    def error_received(self, exc: Exception) -> None:
        self.counters.tx_errors += 1
        log.debug("MAVLink socket error: %s", exc)

    def datagram_received(self, data: bytes, addr: Address) -> None:
        mav = self.mav
        try:
            msgs = mav.parse_buffer(data)
        except Exception as exc:  # the codec must never take the loop down
            self.counters.bad_data += 1
            log.debug("MAVLink parse error from %s: %s", addr, exc)
            msgs = None
            self._reset_parser()
        if mav.buf_len() > 0:
            self.counters.bad_data += 1
            self._reset_parser()
        if not msgs:
            return
        for msg in msgs:
            msg_type = msg.get_type()
            if msg_type == "BAD_DATA":
                if getattr(msg, "reason", "") != "Invalid signature":
                    self.counters.bad_data += 1
                continue
            if msg_type.startswith("UNKNOWN_"):
                self.counters.unknown_msgid += 1
            self.counters.rx += 1
            self._tap(msg.get_msgbuf())
            try:
                self.on_message(msg, addr)
            except Exception:
                self.counters.handler_errors += 1
                log.exception("MAVLink handler failed on %s", msg_type)

    # sending -------------------------------------------------------------
    def send(self, msg: Any, addr: Address | None = None) -> bool:
        """Encode ``msg`` and send it to ``addr`` (default: the peer); False if nowhere to send."""
        dest = addr if addr is not None else self.peer
        transport = self.transport
        if dest is None or transport is None or transport.is_closing():
            self.counters.tx_no_peer += 1
            return False
        mav = self.mav
        try:
            buf = msg.pack(mav)
        except (struct.error, TypeError, ValueError, OverflowError) as exc:
            raise ValueError(f"cannot encode {msg.get_type()}: {exc}") from exc
        mav.seq = (mav.seq + 1) % 256
        try:
            transport.sendto(buf, dest)
        except OSError:
            self.counters.tx_errors += 1
            return False
        self.counters.tx += 1
        self._tap(buf)
        return True

    # internals -------------------------------------------------------------
    def _tap(self, frame: bytes | bytearray) -> None:
        sink = self.sink
        if sink is not None and not sink.write(int(self.wall_clock() * 1e6), bytes(frame)):
            self.counters.tlog_dropped += 1

    def _reset_parser(self) -> None:
        mav = self.mav
        mav.buf = bytearray()
        mav.buf_index = 0
        mav.expected_length = mavlink2.HEADER_LEN_V1 + 2
        mav.have_prefix_error = False

    def signature_counts(self) -> tuple[int, int, int]:
        """(bad_signature, replayed, unsigned_dropped) so far."""
        mav = self.mav
        if mav.signing.secret_key is None and mav.signing.reject_count == 0:
            return mav.bad_hash, mav.replayed, 0
        unsigned = mav.signing.reject_count - mav.bad_hash - mav.replayed
        return mav.bad_hash, mav.replayed, max(unsigned, 0)

"""MAVLink 2 over UDP for the mock vehicle: an asyncio datagram endpoint with pymavlink's codec.

This module owns the socket side of the vehicle's MAVLink link and nothing of
its meaning: datagrams in, decoded messages out to a callback; messages in,
packed frames out. Like PX4 SITL, the vehicle binds one UDP port (default
127.0.0.1:14580) and sends to a configured peer (default 127.0.0.1:14540, the
offboard API port) and to whoever last sent to it. Decoding is pymavlink's
``MAVLink.parse_buffer`` with robust parsing (one parser per peer address),
inside :class:`asyncio.DatagramProtocol` callbacks, or in
:meth:`MavlinkEndpoint.receive_pending` for datagrams already waiting (the
lockstep clock's fast path): nothing blocks. Garbage
bytes, bad CRCs and undecodable frames are counted and dropped, never raised.
The link's faults (down, loss, corruption, delay on the simulation clock) are
applied in both directions by a :class:`~sitl_mock.faults.LinkFaultInjector`.
With a signing key the vehicle signs what it sends (MAVLink 2 signing, link 0)
and refuses unsigned or wrongly signed frames (counted as ``rx.bad_signature``)
unless ``accept_unsigned``.
"""

from __future__ import annotations

import asyncio
import os
import socket
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, cast

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mavlink

import sitl_mock.protocol_version  # noqa: F401  (registers PROTOCOL_VERSION)
from sitl_mock.events import EventLog
from sitl_mock.faults import LinkFaultInjector

Address = tuple[str, int]
MAX_PEERS = 16


def _reset_parser(parser: mavlink.MAVLink) -> None:
    """Drop a parser's partial frame (the fields pymavlink's constructor sets)."""
    parser.buf = bytearray()
    parser.buf_index = 0
    parser.expected_length = mavlink.HEADER_LEN_V1 + 2
    parser.have_prefix_error = False


@dataclass(frozen=True, slots=True)
class MavlinkConfig:
    """Where the vehicle listens and whom it talks to (port 0: an ephemeral port)."""

    host: str = "127.0.0.1"
    bind_port: int = 14580
    target_port: int | None = 14540
    system_id: int = 1
    component_id: int = 1
    signing_key: bytes | None = None
    accept_unsigned: bool = False
    signing_timestamp: int = 0

    def __post_init__(self) -> None:
        if self.signing_key is not None and len(self.signing_key) != 32:
            raise ValueError(f"signing_key must be 32 bytes, got {len(self.signing_key)}")


def signing_timestamp_now(unix_time_s: float) -> int:
    """A MAVLink 2 signing timestamp (10 us units since 2015-01-01) for a wall-clock time."""
    return max(0, int((unix_time_s - 1_420_070_400) * 100_000))


def setup_signing(mav: mavlink.MAVLink, key: bytes, timestamp: int, accept_unsigned: bool) -> None:
    """Sign outgoing frames with ``key``; accept unsigned incoming ones only if ``accept_unsigned``."""
    mav.signing.secret_key = key
    mav.signing.sign_outgoing = True
    mav.signing.link_id = 0
    mav.signing.timestamp = timestamp
    mav.signing.allow_unsigned_callback = (lambda _mav, _msg_id: True) if accept_unsigned else None


_V2_OVERHEAD = mavlink.HEADER_LEN_V2 + 2  # header + CRC
_SIGNATURE_LEN = mavlink.MAVLINK_SIGNATURE_BLOCK_LEN
_MAX_DATAGRAM = 65536  # above any UDP payload


def parse_datagram(parser: mavlink.MAVLink, data: bytes) -> list[Any]:
    """The messages of one datagram: ``parser.parse_buffer(data)``, faster for the usual datagram.

    A datagram holding exactly one whole MAVLink 2 frame (what every sender
    here sends) is handed to ``parser.decode`` at once, with the parser's
    counters and state as ``parse_buffer`` leaves them (a refused frame becomes
    the same BAD_DATA message); anything else goes through ``parse_buffer``.
    """
    n = len(data)
    if n >= _V2_OVERHEAD and data[0] == mavlink.PROTOCOL_MARKER_V2 and len(parser.buf) == parser.buf_index:
        flags = data[2]
        if not flags & ~mavlink.MAVLINK_IFLAG_SIGNED and n == _V2_OVERHEAD + data[1] + (
            _SIGNATURE_LEN if flags & mavlink.MAVLINK_IFLAG_SIGNED else 0
        ):
            parser.have_prefix_error = False
            parser.expected_length = _V2_OVERHEAD
            parser.total_bytes_received += n
            frame = bytearray(data)
            try:
                msg = parser.decode(frame)
            except mavlink.MAVError as reason:
                parser.total_receive_errors += 1
                msg = mavlink.MAVLink_bad_data(frame, reason.message)
            parser.total_packets_received += 1
            return [msg]
    return parser.parse_buffer(data) or []


async def _bound_socket(loop: asyncio.AbstractEventLoop, host: str, port: int) -> socket.socket:
    """A non-blocking UDP socket bound to the first of ``host``'s addresses that binds (as asyncio binds)."""
    error: OSError | None = None
    for family, kind, proto, _, local in await loop.getaddrinfo(
        host, port, type=socket.SOCK_DGRAM, proto=socket.IPPROTO_UDP
    ):
        sock = socket.socket(family, kind, proto)
        try:
            sock.setblocking(False)
            sock.bind(local)
        except OSError as exc:
            sock.close()
            error = exc
            continue
        return sock
    raise error if error is not None else OSError(f"no address to bind for {host!r}")


class MavlinkEndpoint(asyncio.DatagramProtocol):
    """The vehicle's UDP MAVLink endpoint; see the module docstring.

    ``on_message(msg, addr)`` receives every well-formed message (not the
    vehicle's own echoes), after the injected delay; ``on_arrival(msg)`` sees it
    on arrival (the lockstep clock's cue); ``now_s()`` is the simulation clock.
    """

    def __init__(
        self,
        cfg: MavlinkConfig,
        on_message: Callable[[Any, Address], None],
        log: EventLog,
        faults: LinkFaultInjector,
        now_s: Callable[[], float],
    ) -> None:
        self.cfg = cfg
        self._on_message = on_message
        self._log = log
        self._faults = faults
        self._now_s = now_s
        self._transport: asyncio.DatagramTransport | None = None
        self._sock: socket.socket | None = None
        self.mav = mavlink.MAVLink(None, srcSystem=cfg.system_id, srcComponent=cfg.component_id)
        if cfg.signing_key is not None:
            setup_signing(self.mav, cfg.signing_key, cfg.signing_timestamp, cfg.accept_unsigned)
        self._parsers: dict[Address, mavlink.MAVLink] = {}
        self.target: Address | None = (cfg.host, cfg.target_port) if cfg.target_port else None
        self.last_peer: Address | None = None
        self.local_address: Address | None = None
        self.on_send: Callable[[bytes], None] | None = None
        self.on_arrival: Callable[[Any], None] | None = None

    # ------------------------------------------------------------------ lifecycle

    @classmethod
    async def open(
        cls,
        cfg: MavlinkConfig,
        on_message: Callable[[Any, Address], None],
        log: EventLog,
        faults: LinkFaultInjector,
        now_s: Callable[[], float],
    ) -> MavlinkEndpoint:
        """Bind the UDP socket and return the running endpoint."""
        loop = asyncio.get_running_loop()
        sock = await _bound_socket(loop, cfg.host, cfg.bind_port)  # kept, for receive_pending
        try:
            _, proto = await loop.create_datagram_endpoint(lambda: cls(cfg, on_message, log, faults, now_s), sock=sock)
        except BaseException:
            sock.close()
            raise
        proto._sock = sock
        return proto

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self._transport = cast(asyncio.DatagramTransport, transport)
        sock = transport.get_extra_info("sockname")
        self.local_address = (str(sock[0]), int(sock[1]))

    def error_received(self, exc: Exception) -> None:
        self._log.count("link.socket_error")

    def close(self) -> None:
        """Close the socket (idempotent)."""
        if self._transport is not None:
            self._transport.close()
            self._transport = None
        self._sock = None

    # ------------------------------------------------------------------ receive

    def datagram_received(self, data: bytes, addr: Address) -> None:
        self._log.count("rx.datagrams")
        admitted = self._faults.admit(bytes(data))
        if admitted is not None:
            self._decode(admitted, addr)

    def receive_pending(self, until: Callable[[], bool] | None = None, limit: int = 64) -> int:
        """Handle the datagrams already waiting on the socket, at most ``limit``, without waiting.

        Each goes through :meth:`datagram_received`, as when the event loop reads
        it: the same faults, counters and callbacks. The lockstep clock calls this
        after a frame, when the peer has usually answered already, so an answered
        frame needs no pass of the event loop. ``until()``, checked after each
        datagram, ends the read once true: the clock stops at its answer, and what
        came after it stays queued, in order, for the next read (this spares the
        ``recvfrom`` that would only find the socket empty). Returns how many were
        read; 0 once closed. A socket error is counted (``link.socket_error``) and
        ends the read; an error in the handling of a datagram is counted
        (``rx.handler_error``).
        """
        n = 0
        sock = self._sock
        if sock is None or self._transport is None:
            return 0
        while n < limit:
            try:
                data, addr = sock.recvfrom(_MAX_DATAGRAM)
            except (BlockingIOError, InterruptedError):
                break
            except OSError as exc:
                self.error_received(exc)
                break
            n += 1
            try:
                self.datagram_received(data, addr)
            except Exception as exc:  # counted, as the event loop would log it: the simulation goes on
                self._count_handler_error(exc)
            if until is not None and until():
                break
        return n

    def _parser_for(self, addr: Address) -> mavlink.MAVLink:
        parser = self._parsers.get(addr)
        if parser is None:
            if len(self._parsers) >= MAX_PEERS:
                self._parsers.pop(next(iter(self._parsers)))
            parser = mavlink.MAVLink(None)
            parser.robust_parsing = True
            if self.cfg.signing_key is not None:
                setup_signing(parser, self.cfg.signing_key, 0, self.cfg.accept_unsigned)
            self._parsers[addr] = parser
        return parser

    def _decode(self, data: bytes, addr: Address) -> None:
        parser = self._parser_for(addr)
        try:
            msgs = parse_datagram(parser, data)
        except Exception:  # the codec raised on a malformed frame: count it, keep going
            self._log.count("rx.garbage")
            self._parsers.pop(addr, None)
            return
        if parser.buf_len() > 0:
            # A datagram carries whole frames: a partial frame at its end is garbage and
            # must not swallow the start of the next datagram.
            self._log.count("rx.garbage")
            _reset_parser(parser)
        good = False
        for msg in msgs:
            if msg.get_type() in ("BAD_DATA", "UNKNOWN") or msg.get_msgId() < 0:
                if "signature" in str(getattr(msg, "reason", "")):
                    self._log.count("rx.bad_signature")  # unsigned or wrongly signed: refused
                else:
                    self._log.count("rx.garbage")
                continue
            if msg.get_srcSystem() == self.cfg.system_id and msg.get_srcComponent() == self.cfg.component_id:
                self._log.count("rx.own_echo")
                continue
            good = True
            self._log.count("rx.messages")
            if self.on_arrival is not None:
                self.on_arrival(msg)
            faults = self._faults
            # no link delay (the usual case): no held item built, no clock read
            if faults.faults.delay_s <= 0.0 or not faults.hold(("rx", msg, addr), self._now_s()):
                self._dispatch(msg, addr)
        if good:
            self.last_peer = addr

    def _dispatch(self, msg: Any, addr: Address) -> None:
        try:
            self._on_message(msg, addr)
        except Exception as exc:  # a handler bug must not kill the link: count it
            self._count_handler_error(exc)

    def _count_handler_error(self, exc: Exception) -> None:
        self._log.count("rx.handler_error")
        self._log.count(f"rx.handler_error.{type(exc).__name__}")

    def release_delayed(self) -> None:
        """Deliver received messages and send datagrams whose injected delay has elapsed."""
        for item in self._faults.release(self._now_s()):
            direction, payload, addr = cast(tuple[str, Any, Address], item)
            if direction == "rx":
                self._dispatch(payload, addr)
            else:
                self._sendto(payload, addr)

    # ------------------------------------------------------------------ send

    @property
    def has_destination(self) -> bool:
        """True when :meth:`send` would send somewhere (an open socket and a target or a peer)."""
        return self._transport is not None and (self.target is not None or self.last_peer is not None)

    def destinations(self) -> list[Address]:
        """The configured target and the last peer (once each)."""
        out: list[Address] = []
        if self.target is not None:
            out.append(self.target)
        if self.last_peer is not None and self.last_peer not in out:
            out.append(self.last_peer)
        return out

    def _sendto(self, data: bytes, addr: Address) -> None:
        if self._transport is None:
            return
        try:
            self._transport.sendto(data, addr)
            self._log.count("tx.datagrams")
        except OSError:
            self._log.count("link.socket_error")

    def send(self, msg: Any) -> None:
        """Pack ``msg`` with the vehicle's ids and send it to every destination (faults applied)."""
        if self._transport is None:
            return
        data = msg.pack(self.mav)
        if self.on_send is not None:
            self.on_send(data)
        now_s = self._now_s()
        for addr in self.destinations():
            admitted = self._faults.admit(data)
            if admitted is not None and not self._faults.hold(("tx", admitted, addr), now_s):
                self._sendto(admitted, addr)

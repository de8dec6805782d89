"""A small asyncio MAVLink ground-side client (pymavlink codec): for conformance, tests, benches.

This module owns the *other* end of a vehicle link, written only against
MAVLink (it knows nothing of the mock's internals), so the conformance check
can face any vehicle. It binds a UDP port, either sends to a known vehicle
address (``udpout``-style) or learns the vehicle from its first message
(``udpin``-style), keeps the latest message of each type, and offers bounded
waits: :meth:`MavlinkClient.wait_message`, :meth:`command_long` (ACK with
retries), :meth:`param_set` / :meth:`param_read`, plus setpoint senders.
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import socket
import struct
from collections import Counter
from collections.abc import Callable, Sequence
from typing import Any

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mavlink

import sitl_mock.protocol_version  # noqa: F401  (decode PROTOCOL_VERSION too)
from sitl_mock.mavlink_io import parse_datagram

Address = tuple[str, int]
Predicate = Callable[[Any], bool]

MAV_PARAM_TYPE_INT32 = 6


def encode_param(value: float, param_type: int) -> float:
    """PX4 bytewise encoding: an INT32 travels as the float with the same bytes."""
    if param_type == MAV_PARAM_TYPE_INT32:
        return float(struct.unpack("<f", struct.pack("<i", int(value)))[0])
    return float(value)


def decode_param(value: float, param_type: int) -> float:
    """Inverse of :func:`encode_param`."""
    if param_type == MAV_PARAM_TYPE_INT32:
        return float(struct.unpack("<i", struct.pack("<f", value))[0])
    return float(value)


class MavlinkClient:
    """See the module docstring. Build with :meth:`open`; ``close()`` when done.

    The socket is read by a non-blocking reader that drains every queued
    datagram per event-loop wake-up (asyncio's datagram transport reads one),
    so a burst (a parameter list, a telemetry frame) is in :attr:`latest`
    after a single loop iteration.
    """

    def __init__(self, vehicle: Address | None, system_id: int, component_id: int) -> None:
        self.vehicle = vehicle
        self.mav = mavlink.MAVLink(None, srcSystem=system_id, srcComponent=component_id)
        self._parser = mavlink.MAVLink(None)
        self._parser.robust_parsing = True
        self._sock: socket.socket | None = None
        self._waiters: list[tuple[str, Predicate | None, asyncio.Future[Any]]] = []
        self.latest: dict[str, Any] = {}
        self.counts: Counter[str] = Counter()
        self.arrival_times: dict[str, list[float]] = {}
        self.track_times: set[str] = {"HEARTBEAT"}
        self.target_system = 1
        self.target_component = 1
        self.local_address: Address | None = None
        self.on_message: Callable[[Any], None] | None = None

    @classmethod
    async def open(
        cls,
        vehicle: Address | None = None,
        *,
        host: str = "127.0.0.1",
        port: int = 0,
        system_id: int = 255,
        component_id: int = 190,
        signing_key: bytes | None = None,
        signing_timestamp: int = 0,
    ) -> MavlinkClient:
        """Bind ``host:port`` (0: ephemeral); with ``vehicle`` given, talk to it first.

        With ``signing_key`` every frame sent is signed (MAVLink 2 signing, link 0).
        """
        client = cls(vehicle, system_id, component_id)
        if signing_key is not None:
            client.mav.signing.secret_key = signing_key
            client.mav.signing.sign_outgoing = True
            client.mav.signing.timestamp = signing_timestamp
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.setblocking(False)
        try:
            sock.bind((host, port))
        except OSError:
            sock.close()
            raise
        name = sock.getsockname()
        client.local_address = (str(name[0]), int(name[1]))
        client._sock = sock
        asyncio.get_running_loop().add_reader(sock.fileno(), client._on_readable)
        return client

    def _on_readable(self) -> None:
        sock = self._sock
        for _ in range(4096):
            if sock is None:
                return
            try:
                data, addr = sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                self.counts["socket_error"] += 1
                return
            self.datagram_received(data, (str(addr[0]), int(addr[1])))

    def close(self) -> None:
        """Close the socket and fail pending waits."""
        if self._sock is not None:
            with contextlib.suppress(Exception):
                asyncio.get_running_loop().remove_reader(self._sock.fileno())
            self._sock.close()
            self._sock = None
        for _, _, fut in self._waiters:
            if not fut.done():
                fut.cancel()
        self._waiters.clear()

    # ------------------------------------------------------------------ receive

    def datagram_received(self, data: bytes, addr: Address) -> None:
        try:
            msgs = parse_datagram(self._parser, data)
        except Exception:
            self.counts["garbage"] += 1
            self._parser = mavlink.MAVLink(None)
            self._parser.robust_parsing = True
            return
        if self._parser.buf_len() > 0:  # a partial frame at a datagram's end is garbage
            self.counts["garbage"] += 1
            self._parser = mavlink.MAVLink(None)
            self._parser.robust_parsing = True
        now = asyncio.get_running_loop().time()
        for msg in msgs:
            kind = msg.get_type()
            if kind in ("BAD_DATA", "UNKNOWN"):
                self.counts["garbage"] += 1
                continue
            if self.vehicle is None and kind == "HEARTBEAT":
                self.vehicle = addr
            self.counts[kind] += 1
            self.latest[kind] = msg
            if kind in self.track_times:
                self.arrival_times.setdefault(kind, []).append(now)
            if self.on_message is not None:
                self.on_message(msg)
            for entry in list(self._waiters):
                want, pred, fut = entry
                if want == kind and not fut.done() and (pred is None or pred(msg)):
                    fut.set_result(msg)
                    self._waiters.remove(entry)

    async def wait_message(self, kind: str, predicate: Predicate | None = None, timeout_s: float = 2.0) -> Any:
        """The next ``kind`` message (matching ``predicate``) to arrive; TimeoutError after ``timeout_s``."""
        fut: asyncio.Future[Any] = asyncio.get_running_loop().create_future()
        entry = (kind, predicate, fut)
        self._waiters.append(entry)
        try:
            async with asyncio.timeout(timeout_s):
                return await fut
        finally:
            if entry in self._waiters:
                self._waiters.remove(entry)

    # ------------------------------------------------------------------ send

    def send(self, msg: Any) -> None:
        """Pack and send to the vehicle (dropped while the vehicle is unknown)."""
        if self.vehicle is not None:
            self._sendto(msg.pack(self.mav))

    def _sendto(self, data: bytes) -> None:
        if self._sock is None or self.vehicle is None:
            return
        try:
            self._sock.sendto(data, self.vehicle)
        except OSError:  # a full send buffer on loopback: the datagram is lost, as UDP would lose it
            self.counts["send_error"] += 1

    def send_raw(self, data: bytes) -> None:
        """Send raw bytes to the vehicle (for garbage tests)."""
        self._sendto(data)

    def heartbeat(self) -> None:
        """Send one GCS heartbeat."""
        self.send(mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3))

    async def command_long(
        self, command: int, params: Sequence[float] = (), *, timeout_s: float = 1.0, retries: int = 3
    ) -> Any:
        """Send COMMAND_LONG and return its COMMAND_ACK (TimeoutError after ``retries`` tries)."""
        p = [*params, *([0.0] * (7 - len(params)))]
        for attempt in range(retries):
            waiter = asyncio.ensure_future(
                self.wait_message("COMMAND_ACK", lambda m: m.command == command, timeout_s)
            )
            await asyncio.sleep(0)
            self.send(
                mavlink.MAVLink_command_long_message(
                    self.target_system, self.target_component, command, attempt, *p
                )
            )
            try:
                return await waiter
            except TimeoutError:
                continue
        raise TimeoutError(f"no COMMAND_ACK for command {command}")

    async def command_int(
        self, command: int, params: Sequence[float] = (), x: int = 0, y: int = 0, z: float = 0.0,
        *, frame: int = 0, timeout_s: float = 1.0,
    ) -> Any:
        """Send COMMAND_INT once and return its COMMAND_ACK."""
        p = [*params, *([0.0] * (4 - len(params)))]
        waiter = asyncio.ensure_future(self.wait_message("COMMAND_ACK", lambda m: m.command == command, timeout_s))
        await asyncio.sleep(0)
        self.send(
            mavlink.MAVLink_command_int_message(
                self.target_system, self.target_component, frame, command, 0, 0, *p, x, y, z
            )
        )
        return await waiter

    async def set_mode(self, main: int, sub: int = 0, timeout_s: float = 1.0) -> Any:
        """DO_SET_MODE with a PX4 custom mode; returns the ACK."""
        return await self.command_long(
            mavlink.MAV_CMD_DO_SET_MODE, [mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, main, sub], timeout_s=timeout_s
        )

    async def arm(self, force: bool = False, timeout_s: float = 1.0) -> Any:
        """COMPONENT_ARM_DISARM(1); returns the ACK."""
        return await self.command_long(
            mavlink.MAV_CMD_COMPONENT_ARM_DISARM, [1.0, 21196.0 if force else 0.0], timeout_s=timeout_s
        )

    async def disarm(self, force: bool = False, timeout_s: float = 1.0) -> Any:
        """COMPONENT_ARM_DISARM(0); returns the ACK."""
        return await self.command_long(
            mavlink.MAV_CMD_COMPONENT_ARM_DISARM, [0.0, 21196.0 if force else 0.0], timeout_s=timeout_s
        )

    async def param_read(self, name: str, timeout_s: float = 1.0) -> Any:
        """PARAM_REQUEST_READ by name; returns the PARAM_VALUE."""
        waiter = asyncio.ensure_future(self.wait_message("PARAM_VALUE", lambda m: _pname(m) == name, timeout_s))
        await asyncio.sleep(0)
        self.send(mavlink.MAVLink_param_request_read_message(
            self.target_system, self.target_component, name.encode("ascii"), -1
        ))
        return await waiter

    async def param_set(self, name: str, value: float, param_type: int, timeout_s: float = 1.0) -> Any:
        """PARAM_SET (bytewise for INT32); returns the vehicle's PARAM_VALUE echo."""
        waiter = asyncio.ensure_future(self.wait_message("PARAM_VALUE", lambda m: _pname(m) == name, timeout_s))
        await asyncio.sleep(0)
        self.send(mavlink.MAVLink_param_set_message(
            self.target_system, self.target_component, name.encode("ascii"), encode_param(value, param_type), param_type
        ))
        return await waiter

    def position_target(
        self,
        time_boot_ms: int,
        pos_ned_m: Sequence[float] | None = None,
        vel_ned_m_s: Sequence[float] | None = None,
        acc_ned_m_s2: Sequence[float] | None = None,
        yaw_rad: float | None = None,
        yaw_rate_rad_s: float | None = None,
    ) -> None:
        """Send SET_POSITION_TARGET_LOCAL_NED with the type_mask the given fields imply."""
        mask = 0
        if pos_ned_m is None:
            mask |= 1 | 2 | 4
        if vel_ned_m_s is None:
            mask |= 8 | 16 | 32
        if acc_ned_m_s2 is None:
            mask |= 64 | 128 | 256
        if yaw_rad is None:
            mask |= 1024
        if yaw_rate_rad_s is None:
            mask |= 2048
        p = pos_ned_m or (0.0, 0.0, 0.0)
        v = vel_ned_m_s or (0.0, 0.0, 0.0)
        a = acc_ned_m_s2 or (0.0, 0.0, 0.0)
        self.send(mavlink.MAVLink_set_position_target_local_ned_message(
            time_boot_ms, self.target_system, self.target_component, mavlink.MAV_FRAME_LOCAL_NED, mask,
            *p, *v, *a, yaw_rad or 0.0, yaw_rate_rad_s or 0.0,
        ))

    def attitude_target(self, time_boot_ms: int, q_wxyz: Sequence[float], thrust_nd: float) -> None:
        """Send SET_ATTITUDE_TARGET (quaternion + normalized thrust, body rates ignored)."""
        self.send(mavlink.MAVLink_set_attitude_target_message(
            time_boot_ms, self.target_system, self.target_component, 7, list(q_wxyz), 0.0, 0.0, 0.0, thrust_nd
        ))


def _pname(msg: Any) -> str:
    raw = msg.param_id
    if isinstance(raw, bytes | bytearray):
        raw = raw.decode("ascii", errors="replace")
    return str(raw).split("\x00", 1)[0]

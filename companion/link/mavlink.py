"""The companion's own MAVLink 2 link: asyncio UDP, pymavlink's codec, PX4 and ArduPilot.

``link = await MavlinkLink.open(LinkConfig(...))`` binds a datagram endpoint
(``udpin``: listen, learn the vehicle's address from its first valid message;
``udpout``: send to a fixed address), starts a 1 Hz HEARTBEAT as
MAV_TYPE_ONBOARD_CONTROLLER and watches the vehicle's heartbeat (``is_link_alive``).
The autopilot kind comes from the vehicle's HEARTBEAT and picks the mode scheme
(:mod:`companion.link.modes`). High-level calls (``arm``, ``set_mode``, ``takeoff``,
``read_param``...) wait for COMMAND_ACK / PARAM_VALUE with a bounded timeout per try
and a bounded number of resends; setpoint and external-vision senders only encode
and ``sendto``. With a signing key every outgoing frame is signed and unsigned,
forged or replayed incoming frames are dropped and counted.
"""

from __future__ import annotations

import asyncio
import logging
import math
import time
from collections.abc import Callable, Sequence
from typing import Any

from companion.latest import Clock, Latest
from companion.link import modes
from companion.link.base import (
    AutopilotKind,
    CommandRejectedError,
    FlightMode,
    LinkConfig,
    LinkStats,
    NoVehicleError,
    VehicleStatus,
)
from companion.link.codec import load_signing_key, make_codec, setup_signing
from companion.link.commands import CommandChannel
from companion.link.preflight import FailsafePolicy, PreflightReport, check_failsafes
from companion.link.senders import SetpointEncoder
from companion.link.tracker import VehicleTracker
from companion.link.transport import Address, FrameSink, MavlinkDatagramProtocol

log = logging.getLogger(__name__)

MAV_TYPE_ONBOARD_CONTROLLER = 18
MAV_STATE_ACTIVE = 4
MAV_CMD_NAV_LAND = 21
MAV_CMD_NAV_TAKEOFF = 22
MAV_CMD_DO_SET_MODE = 176
MAV_CMD_COMPONENT_ARM_DISARM = 400
MAV_CMD_SET_MESSAGE_INTERVAL = 511
MAV_CMD_REQUEST_MESSAGE = 512
FORCE_DISARM_MAGIC = 21196.0
_WATCH_PERIOD_S = 0.1
_NAN = float("nan")


class MavlinkLink(SetpointEncoder):
    """MAVLink 2 over asyncio UDP to one vehicle; see the module docstring."""

    def __init__(
        self,
        config: LinkConfig,
        clock: Clock = time.monotonic,
        tlog: FrameSink | None = None,
        wall_clock: Callable[[], float] = time.time,
    ) -> None:
        self.config = config
        self._clock = clock
        mav = make_codec(config.source_system, config.source_component)
        if config.signing_key_file is not None:
            key = load_signing_key(config.signing_key_file)
            setup_signing(mav, key, sign_outgoing=True, link_id=config.signing_link_id)
        self._protocol = MavlinkDatagramProtocol(mav, self._on_message, tlog, wall_clock)
        super().__init__(mav, self._protocol.send)
        self._tracker = VehicleTracker(
            clock,
            config.target_system,
            config.target_component,
            config.heartbeat_timeout_s,
            config.statustext_history,
        )
        self._commands = CommandChannel(
            mav,
            self._protocol.send,
            self._target,
            config.source_system,
            config.command_timeout_s,
            config.command_retries,
        )
        self._listeners: list[Callable[[Any], None]] = []
        self._tasks: list[asyncio.Task[None]] = []
        self._closed = False
        self.heartbeat_gate: Callable[[], bool] | None = None
        """When set, the periodic HEARTBEAT goes out only while ``heartbeat_gate()`` is True.

        ArduPilot's GCS failsafe watches the companion's heartbeats, and GUIDED position
        targets never time out: gate the heartbeat on the control loop's proof of life
        (e.g. "a setpoint left within the last 0.5 s") so a hung loop stops it."""
        self.heartbeats_withheld = 0

    # ---------------------------------------------------------------- lifecycle
    @classmethod
    async def open(
        cls,
        config: LinkConfig,
        clock: Clock = time.monotonic,
        tlog: FrameSink | None = None,
        wall_clock: Callable[[], float] = time.time,
    ) -> MavlinkLink:
        """Bind the UDP endpoint and start the heartbeat/watchdog task."""
        link = cls(config, clock, tlog, wall_clock)
        loop = asyncio.get_running_loop()
        if config.mode == "udpin":
            local: Address = (config.local_host, config.local_port)
        else:
            local = (config.local_host, 0)
            link._protocol.peer = (config.remote_host, config.remote_port)
        await loop.create_datagram_endpoint(lambda: link._protocol, local_addr=local)
        link._tasks.append(asyncio.create_task(link._watch_loop(), name="mavlink-heartbeat"))
        return link

    async def close(self, timeout_s: float = 1.0) -> None:
        """Stop the tasks, fail pending waits, close the socket (bounded)."""
        if self._closed:
            return
        self._closed = True
        for task in self._tasks:
            task.cancel()
        if self._tasks:
            await asyncio.wait(self._tasks, timeout=timeout_s)
        self._commands.cancel_all()
        if self._protocol.transport is not None:
            self._protocol.transport.close()

    async def __aenter__(self) -> MavlinkLink:
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.close()

    # ---------------------------------------------------------------- state
    @property
    def status(self) -> Latest[VehicleStatus]:
        return self._tracker.status

    @property
    def vehicle(self) -> VehicleStatus:
        """The latest vehicle status (same as ``status.value``, never None)."""
        return self._tracker.vehicle

    @property
    def local_address(self) -> Address:
        """The bound (host, port) of our socket."""
        transport = self._protocol.transport
        if transport is None:
            raise NoVehicleError("the link is closed")
        host, port = transport.get_extra_info("sockname")[:2]
        return str(host), int(port)

    @property
    def peer_address(self) -> Address | None:
        """Where we send: the vehicle's learned (udpin) or configured (udpout) address."""
        return self._protocol.peer

    def setup_signing(
        self, secret_key: bytes, sign_outgoing: bool = True, link_id: int | None = None
    ) -> None:
        """Turn MAVLink 2 signing on now (as a configured key file does at open): outgoing frames
        signed when ``sign_outgoing``, unsigned, forged and replayed incoming frames dropped."""
        setup_signing(
            self._mav,
            secret_key,
            sign_outgoing=sign_outgoing,
            link_id=self.config.signing_link_id if link_id is None else link_id,
        )

    @property
    def is_signing(self) -> bool:
        return self._mav.signing.secret_key is not None

    @property
    def stats(self) -> LinkStats:
        c = self._protocol.counters
        bad_sig, replayed, unsigned = self._protocol.signature_counts()
        return LinkStats(
            rx=c.rx,
            tx=c.tx,
            bad_data=c.bad_data,
            bad_signature=bad_sig,
            replayed=replayed,
            unsigned_dropped=unsigned,
            unknown_msgid=c.unknown_msgid,
            tx_no_peer=c.tx_no_peer,
            tx_errors=c.tx_errors,
            command_retries=self._commands.retries_sent,
            command_timeouts=self._commands.timeouts,
            tlog_dropped=c.tlog_dropped,
        )

    def is_link_alive(self) -> bool:
        return self._tracker.is_link_alive()

    def add_listener(self, callback: Callable[[Any], None]) -> None:
        """Call ``callback(msg)`` on every accepted message (any sender), on the loop."""
        self._listeners.append(callback)

    async def wait_vehicle(self, timeout_s: float) -> VehicleStatus:
        """The vehicle's status once its first HEARTBEAT arrived (bounded)."""
        return await self.wait_status(lambda s: s.heartbeats > 0, timeout_s)

    async def wait_status(
        self, predicate: Callable[[VehicleStatus], bool], timeout_s: float
    ) -> VehicleStatus:
        """The first status satisfying ``predicate`` within ``timeout_s`` (TimeoutError)."""
        async with asyncio.timeout(timeout_s):
            while not predicate(self._tracker.vehicle):
                await self._tracker.status.wait_next(timeout_s)
        return self._tracker.vehicle

    # ---------------------------------------------------------------- receive
    def _on_message(self, msg: Any, addr: Address) -> None:
        if self._protocol.peer is None and self.config.mode == "udpin":
            self._protocol.peer = addr
        if self._tracker.handle(msg):
            if self.config.mode == "udpin" and self._protocol.peer != addr:
                self._protocol.peer = addr
        elif msg.get_srcSystem() == self._tracker.target_system:
            msg_type = msg.get_type()
            if msg_type == "COMMAND_ACK":
                self._commands.on_command_ack(msg)
            elif msg_type == "PARAM_VALUE":
                self._commands.on_param_value(msg)
        for listener in self._listeners:
            listener(msg)

    # ---------------------------------------------------------------- periodic
    async def _watch_loop(self) -> None:
        loop = asyncio.get_running_loop()
        period_s = 1.0 / self.config.heartbeat_rate_hz
        next_heartbeat = loop.time()
        while True:
            now = loop.time()
            if now >= next_heartbeat:
                gate = self.heartbeat_gate
                if gate is None or gate():
                    self.send_heartbeat()
                else:
                    self.heartbeats_withheld += 1
                next_heartbeat = max(next_heartbeat + period_s, now)
            self._tracker.refresh_alive()
            await asyncio.sleep(min(_WATCH_PERIOD_S, max(next_heartbeat - loop.time(), 0.0)))

    def send_heartbeat(self) -> bool:
        """One HEARTBEAT as MAV_TYPE_ONBOARD_CONTROLLER (sent by the link at the configured rate)."""
        msg = self._mav.heartbeat_encode(
            MAV_TYPE_ONBOARD_CONTROLLER, modes.MAV_AUTOPILOT_INVALID, 0, 0, MAV_STATE_ACTIVE
        )
        return self._send(msg)

    # ---------------------------------------------------------------- commands
    def _require_vehicle(self) -> VehicleStatus:
        if self._tracker.target_system is None or self._tracker.vehicle.heartbeats == 0:
            raise NoVehicleError("no vehicle heartbeat yet: wait_vehicle() first")
        return self._tracker.vehicle

    def _target(self) -> tuple[int, int]:
        return (self._tracker.target_system or 1), self.config.target_component

    async def command_long(
        self,
        command: int,
        params: Sequence[float] = (),
        *,
        timeout_s: float | None = None,
        retries: int | None = None,
    ) -> None:
        """Send COMMAND_LONG and wait for its ACCEPTED ack (resends with confirmation+1).

        Raises :class:`CommandRejectedError` on any other result and :class:`CommandTimeoutError`
        when no answer came after every retry. After an IN_PROGRESS ack the link stops
        resending and waits up to 10 more per-try timeouts for the final result.
        """
        await self._commands.command_long(command, params, timeout_s=timeout_s, retries=retries)

    async def arm(self) -> None:
        self._require_vehicle()
        await self.command_long(MAV_CMD_COMPONENT_ARM_DISARM, (1.0,))

    async def disarm(self, force: bool = False) -> None:
        self._require_vehicle()
        await self.command_long(
            MAV_CMD_COMPONENT_ARM_DISARM, (0.0, FORCE_DISARM_MAGIC if force else 0.0)
        )

    async def set_mode(self, mode: FlightMode) -> None:
        """DO_SET_MODE in the vehicle's scheme (PX4 main/sub, ArduPilot Copter numbers)."""
        vehicle = self._require_vehicle()
        await self.command_long(MAV_CMD_DO_SET_MODE, modes.set_mode_params(vehicle.autopilot, mode))

    async def takeoff(self, alt_m: float) -> None:
        """Take off to ``alt_m`` above home.

        PX4: MIS_TAKEOFF_ALT is set, then NAV_TAKEOFF with NaN altitude (PX4 reads the
        altitude parameter as AMSL, NaN means "use MIS_TAKEOFF_ALT"). ArduPilot: GUIDED,
        then NAV_TAKEOFF with the relative altitude (the vehicle must be armed).
        """
        if not (math.isfinite(alt_m) and 0.0 < alt_m <= 100.0):
            raise ValueError(f"takeoff altitude must be in (0, 100] m, got {alt_m!r}")
        vehicle = self._require_vehicle()
        if vehicle.autopilot is AutopilotKind.PX4:
            await self.write_param("MIS_TAKEOFF_ALT", alt_m)
            await self.command_long(MAV_CMD_NAV_TAKEOFF, (_NAN, 0.0, 0.0, _NAN, _NAN, _NAN, _NAN))
        elif vehicle.autopilot is AutopilotKind.ARDUPILOT:
            if vehicle.mode is not FlightMode.OFFBOARD:
                await self.set_mode(FlightMode.OFFBOARD)
            await self.command_long(MAV_CMD_NAV_TAKEOFF, (0.0, 0.0, 0.0, _NAN, 0.0, 0.0, alt_m))
        else:
            raise NoVehicleError(
                f"takeoff needs a PX4 or ArduPilot vehicle, not {vehicle.autopilot.value}"
            )

    async def land(self) -> None:
        """PX4: NAV_LAND here; ArduPilot: LAND mode."""
        vehicle = self._require_vehicle()
        if vehicle.autopilot is AutopilotKind.ARDUPILOT:
            await self.set_mode(FlightMode.LAND)
        else:
            await self.command_long(MAV_CMD_NAV_LAND, (0.0, 0.0, 0.0, _NAN, _NAN, _NAN, _NAN))

    async def request_message(self, message_id: int, timeout_s: float | None = None) -> None:
        """MAV_CMD_REQUEST_MESSAGE: ask for one message (the ACK is awaited, the message arrives apart)."""
        await self.command_long(MAV_CMD_REQUEST_MESSAGE, (float(message_id),), timeout_s=timeout_s)

    async def set_message_interval(self, message_id: int, rate_hz: float) -> None:
        """MAV_CMD_SET_MESSAGE_INTERVAL; ``rate_hz <= 0`` stops the message."""
        interval_us = 1e6 / rate_hz if rate_hz > 0 else -1.0
        await self.command_long(MAV_CMD_SET_MESSAGE_INTERVAL, (float(message_id), interval_us))

    async def read_param(self, name: str) -> float:
        """A parameter's value (PARAM_REQUEST_READ, retried), decoded per autopilot."""
        self._require_vehicle()
        value, param_type = await self._commands.param(
            name,
            lambda: self._mav.param_request_read_encode(*self._target(), name.encode("ascii"), -1),
        )
        return modes.decode_param_value(self._tracker.vehicle.autopilot, param_type, value)

    async def write_param(self, name: str, value: float) -> float:
        """Set a parameter (PARAM_SET, retried until the vehicle echoes it); returns the echo."""
        if not math.isfinite(value):
            raise ValueError(f"parameter {name} value must be finite, got {value!r}")
        if name not in self._commands.param_types:
            await self.read_param(name)
        param_type = self._commands.param_types[name]
        kind = self._tracker.vehicle.autopilot
        wire = modes.encode_param_value(kind, param_type, value)
        echo, echo_type = await self._commands.param(
            name,
            lambda: self._mav.param_set_encode(
                *self._target(), name.encode("ascii"), wire, param_type
            ),
        )
        decoded = modes.decode_param_value(kind, echo_type, echo)
        if not math.isclose(decoded, value, rel_tol=1e-6, abs_tol=1e-6):
            raise CommandRejectedError(
                f"PARAM_SET {name}={value:g}", 0, f"vehicle kept {decoded:g}"
            )
        return decoded

    async def check_preflight(self, policy: FailsafePolicy | None = None) -> PreflightReport:
        """Read and judge the vehicle's failsafe parameters (:mod:`companion.link.preflight`)."""
        vehicle = self._require_vehicle()
        pol = policy or FailsafePolicy(companion_system_id=self.config.source_system)
        return await check_failsafes(vehicle.autopilot, self.read_param, pol)

    def _send(self, msg: Any) -> bool:
        return self._protocol.send(msg)

"""An asyncio OptiTrack NatNet client: NAT_CONNECT, NAT_SERVERINFO, NAT_MODELDEF, frames.

``client = NatNetClient(NatNetClientConfig(...), clock)``; ``await client.start()`` binds a
command socket (ephemeral port) and a data socket (``data_port``; 0 in tests), sends
NAT_CONNECT to the server's command port until NAT_SERVERINFO answers (its NatNet
version picks the frame layout), then requests NAT_MODELDEF for the rigid-body names.
NAT_FRAMEOFDATA (message 7) is accepted on either socket (Motive 4 unicast answers the
command socket, older servers the data port), parsed on the loop (no blocking receive),
converted to NED (:mod:`companion.mocap.axes`) and published as a :class:`MocapFrame`
in ``client.latest``; ``on_frame`` is called synchronously for the lowest latency.
Frame-number gaps, staleness, malformed packets, repeated frame numbers and message
ids the client does not handle are counted, never raised (every datagram is counted
once: a frame, a malformed packet, a duplicate, an ignored message, or a server reply).
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
import socket
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, cast

import numpy as np

from companion.latest import Clock, Latest
from companion.mocap import natnet_protocol as wire
from companion.mocap.axes import PoseConverter, axis_matrix, position_to_ned
from companion.mocap.frames import EMPTY_MARKERS, MocapFrame, MocapStats, RigidBodyPose, frozen

log = logging.getLogger(__name__)

Address = tuple[str, int]
_IDENTITY_Q = frozen(np.array((1.0, 0.0, 0.0, 0.0)))


def _frozen_tuple(values: tuple[float, ...]) -> np.ndarray:
    out = np.array(values, dtype=np.float64)
    out.flags.writeable = False
    return out


class MocapConnectError(TimeoutError):
    """The NatNet server did not answer NAT_CONNECT in time, or the data socket cannot open."""


@dataclass(frozen=True, slots=True)
class NatNetClientConfig:
    """Where the NatNet server is and which bodies are the drone and the load.

    ``drone``/``load`` name a rigid body by its Motive name (str) or streaming ID (int);
    ``load_marker_set`` instead takes the load as the centroid of a marker set's markers.
    ``axes`` is "y_up" (OptiTrack default), "z_up", "ned" or a 3x3 rotation to NED.
    ``natnet_version`` forces a frame layout (major, minor) whatever the server says;
    with ``require_server=False`` the client then also runs without a NAT_SERVERINFO.
    """

    server_host: str = "127.0.0.1"
    command_port: int = 1510
    local_host: str = "0.0.0.0"
    data_port: int = 1511
    multicast_group: str | None = None
    drone: str | int = "drone"
    load: str | int | None = "load"
    load_marker_set: str | None = None
    axes: str | tuple[tuple[float, float, float], ...] = "y_up"
    units_scale: float = 1.0
    connect_timeout_s: float = 3.0
    request_period_s: float = 0.25
    keepalive_period_s: float = 1.0
    stale_timeout_s: float = 0.1
    natnet_version: tuple[int, int] | None = None
    require_server: bool = True
    requested_version: tuple[int, int, int, int] = (4, 1, 0, 0)

    def __post_init__(self) -> None:
        for name in ("command_port", "data_port"):
            port = getattr(self, name)
            if not (isinstance(port, int) and 0 <= port <= 65535):
                raise ValueError(f"mocap.{name} must be an integer in 0..65535, got {port!r}")
        for name in (
            "units_scale",
            "connect_timeout_s",
            "request_period_s",
            "keepalive_period_s",
            "stale_timeout_s",
        ):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise ValueError(f"mocap.{name} must be a positive number, got {value!r}")
        if self.load is not None and self.load_marker_set is not None:
            raise ValueError(
                "mocap: give the load as a rigid body (load) or a marker set (load_marker_set), not both"
            )
        axis_matrix(self.axes)  # validates


class _Endpoint(asyncio.DatagramProtocol):
    def __init__(self, client: NatNetClient) -> None:
        self.client = client
        self.transport: asyncio.DatagramTransport | None = None

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = cast(asyncio.DatagramTransport, transport)

    def datagram_received(self, data: bytes, addr: Address) -> None:
        self.client._on_datagram(data, addr)

    def error_received(self, exc: Exception) -> None:
        log.debug("NatNet socket error: %s", exc)


class NatNetClient:
    """See the module docstring."""

    def __init__(
        self,
        config: NatNetClientConfig,
        clock: Clock = time.monotonic,
        on_frame: Callable[[MocapFrame], None] | None = None,
    ) -> None:
        self.config = config
        self._clock = clock
        self.on_frame = on_frame
        self.latest: Latest[MocapFrame] = Latest(clock)
        self.server_info: wire.ServerInfo | None = None
        self.model_defs = wire.ModelDefs()
        self._version: wire.Version | None = config.natnet_version
        self._rotation = axis_matrix(config.axes)
        self._converter = PoseConverter(self._rotation)
        self._server_event = asyncio.Event()
        self._modeldef_event = asyncio.Event()
        self._command: _Endpoint | None = None
        self._data: _Endpoint | None = None
        self._tasks: list[asyncio.Task[None]] = []
        self._counts = {
            "frames": 0, "gaps": 0, "lost_frames": 0, "malformed": 0, "stale": 0,
            "duplicates": 0, "ignored": 0,
        }  # fmt: skip
        self._last_frame_number: int | None = None
        self._is_stale = False
        self._modeldef_requested_s = -math.inf

    # ---------------------------------------------------------------- lifecycle
    async def start(self) -> None:
        """Bind, connect (bounded by ``connect_timeout_s``), request the model definitions."""
        loop = asyncio.get_running_loop()
        cfg = self.config
        _, command = await loop.create_datagram_endpoint(
            lambda: _Endpoint(self), local_addr=(cfg.local_host, 0)
        )
        self._command = command
        try:
            data_sock = self._data_socket()
        except OSError as exc:
            await self.close()
            raise MocapConnectError(
                f"cannot open the NatNet data socket on {cfg.local_host}:{cfg.data_port}"
                f"{' for group ' + cfg.multicast_group if cfg.multicast_group else ''}: {exc.strerror or exc}"
            ) from exc
        _, data = await loop.create_datagram_endpoint(lambda: _Endpoint(self), sock=data_sock)
        self._data = data
        try:
            await self._request_until(
                self._server_event, lambda: wire.encode_connect(cfg.requested_version)
            )
        except TimeoutError:
            if cfg.require_server or self._version is None:
                await self.close()
                raise MocapConnectError(
                    f"no NAT_SERVERINFO from {cfg.server_host}:{cfg.command_port} "
                    f"within {cfg.connect_timeout_s:g} s"
                ) from None
            log.warning("NatNet server silent; using forced layout %s", self._version)
        if self.server_info is not None:
            with contextlib.suppress(TimeoutError):
                await self._request_until(
                    self._modeldef_event, lambda: wire.encode_message(wire.NAT_REQUEST_MODELDEF)
                )
        self._tasks.append(asyncio.create_task(self._keepalive_loop(), name="natnet-keepalive"))
        self._tasks.append(asyncio.create_task(self._stale_loop(), name="natnet-staleness"))

    def _data_socket(self) -> socket.socket:
        cfg = self.config
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM, socket.IPPROTO_UDP)
        try:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            sock.setblocking(False)
            if cfg.multicast_group is not None:
                sock.bind(("", cfg.data_port))
                membership = socket.inet_aton(cfg.multicast_group) + socket.inet_aton(
                    "0.0.0.0" if cfg.local_host in ("", "0.0.0.0") else cfg.local_host
                )
                sock.setsockopt(socket.IPPROTO_IP, socket.IP_ADD_MEMBERSHIP, membership)
            else:
                sock.bind((cfg.local_host, cfg.data_port))
        except OSError:
            sock.close()
            raise
        return sock

    async def _request_until(self, event: asyncio.Event, message: Callable[[], bytes]) -> None:
        cfg = self.config
        async with asyncio.timeout(cfg.connect_timeout_s):
            while not event.is_set():
                self._send_command(message())
                with contextlib.suppress(TimeoutError):
                    async with asyncio.timeout(cfg.request_period_s):
                        await event.wait()

    def _send_command(self, data: bytes) -> None:
        if self._command is not None and self._command.transport is not None:
            self._command.transport.sendto(
                data, (self.config.server_host, self.config.command_port)
            )

    async def close(self, timeout_s: float = 1.0) -> None:
        """Stop the tasks and close both sockets (bounded)."""
        for task in self._tasks:
            task.cancel()
        if self._tasks:
            await asyncio.wait(self._tasks, timeout=timeout_s)
        self._tasks.clear()
        for endpoint in (self._command, self._data):
            if endpoint is not None and endpoint.transport is not None:
                endpoint.transport.close()

    async def __aenter__(self) -> NatNetClient:
        await self.start()
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.close()

    # ---------------------------------------------------------------- public state
    @property
    def version(self) -> wire.Version | None:
        """The NatNet (major, minor) layout in use."""
        return self._version

    @property
    def command_address(self) -> Address:
        return self._sockname(self._command)

    @property
    def data_address(self) -> Address:
        return self._sockname(self._data)

    @staticmethod
    def _sockname(endpoint: _Endpoint | None) -> Address:
        if endpoint is None or endpoint.transport is None:
            raise RuntimeError("the NatNet client is not started")
        host, port = endpoint.transport.get_extra_info("sockname")[:2]
        return str(host), int(port)

    @property
    def stats(self) -> MocapStats:
        return MocapStats(**self._counts)

    def is_stale(self, now_s: float | None = None) -> bool:
        """No frame within ``stale_timeout_s`` (or none yet)."""
        return not self.latest.is_fresh(self.config.stale_timeout_s, now_s)

    async def next_frame(self, timeout_s: float) -> MocapFrame:
        """The next frame to arrive; :class:`TimeoutError` after ``timeout_s``."""
        return await self.latest.wait_next(timeout_s)

    # ---------------------------------------------------------------- periodic
    async def _keepalive_loop(self) -> None:
        while True:
            await asyncio.sleep(self.config.keepalive_period_s)
            if self.server_info is not None and not self.server_info.is_multicast:
                self._send_command(wire.encode_message(wire.NAT_KEEPALIVE))
            if self._names_unresolved():
                self._send_command(wire.encode_message(wire.NAT_REQUEST_MODELDEF))

    async def _stale_loop(self) -> None:
        period_s = max(self.config.stale_timeout_s / 2.0, 0.005)
        while True:
            await asyncio.sleep(period_s)
            if self.latest.has_value and not self._is_stale and self.is_stale():
                self._is_stale = True
                self._counts["stale"] += 1
                log.warning("mocap stale: no frame for %.3f s", self.latest.age_s())

    def _names_unresolved(self) -> bool:
        names = [v for v in (self.config.drone, self.config.load) if isinstance(v, str)]
        known = set(self.model_defs.rigid_bodies.values())
        return any(name not in known for name in names)

    # ---------------------------------------------------------------- receive
    def _on_datagram(self, data: bytes, addr: Address) -> None:
        try:
            message_id, payload = wire.split_message(data)
            if message_id == wire.NAT_FRAMEOFDATA:
                self._on_frame_payload(payload)
            elif message_id == wire.NAT_SERVERINFO:
                info = wire.parse_server_info(payload)
                self.server_info = info
                if self.config.natnet_version is None:
                    self._version = info.version
                self._server_event.set()
            elif message_id == wire.NAT_MODELDEF:
                if self._version is None:
                    raise wire.NatNetParseError("NAT_MODELDEF before the NatNet version is known")
                self.model_defs = wire.parse_model_def(payload, self._version)
                self._modeldef_event.set()
            else:
                self._counts["ignored"] += 1
                log.debug("NatNet message id %d from %s ignored", message_id, addr)
        except wire.NatNetParseError as exc:
            self._counts["malformed"] += 1
            log.debug("malformed NatNet packet from %s: %s", addr, exc)

    def _on_frame_payload(self, payload: memoryview) -> None:
        if self._version is None:
            raise wire.NatNetParseError("frame before the NatNet version is known")
        raw = wire.parse_frame(payload, self._version)
        recv_s = self._clock()
        last = self._last_frame_number
        if last is not None:
            step = raw.frame_number - last
            if step == 0:
                self._counts["duplicates"] += 1
                return
            if step != 1:
                self._counts["gaps"] += 1
                if step > 1:
                    self._counts["lost_frames"] += step - 1
        self._last_frame_number = raw.frame_number
        if (
            raw.models_changed
            and recv_s - self._modeldef_requested_s >= self.config.request_period_s
        ):
            self._modeldef_requested_s = recv_s
            self._send_command(wire.encode_message(wire.NAT_REQUEST_MODELDEF))
        frame = self._build_frame(raw, recv_s)
        self._counts["frames"] += 1
        self._is_stale = False
        self.latest.set(frame, recv_s)
        if self.on_frame is not None:
            self.on_frame(frame)

    def _resolve(self, key: str | int | None) -> int | None:
        if key is None or isinstance(key, int):
            return key
        for rb_id, name in self.model_defs.rigid_bodies.items():
            if name == key:
                return rb_id
        return None

    def _pose(self, raw: wire.RawFrame, key: str | int | None) -> RigidBodyPose | None:
        rb_id = self._resolve(key)
        if rb_id is None:
            return None
        for body in raw.rigid_bodies:
            if body.id == rb_id:
                scale = self.config.units_scale
                pos, q = self._converter.convert(body.pos_m, body.q_xyzw, scale)
                finite = math.isfinite(pos[0]) and math.isfinite(pos[1]) and math.isfinite(pos[2])
                return RigidBodyPose(
                    rb_id,
                    self.model_defs.rigid_bodies.get(rb_id, str(rb_id)),
                    _frozen_tuple(pos),
                    _frozen_tuple(q),
                    body.tracking_valid and finite,
                    scale * body.mean_error_m,
                )
        return None

    def _build_frame(self, raw: wire.RawFrame, recv_s: float) -> MocapFrame:
        cfg = self.config
        drone = self._pose(raw, cfg.drone)
        load = self._pose(raw, cfg.load)
        markers = EMPTY_MARKERS
        if cfg.load_marker_set is not None:
            load, markers = self._marker_set_load(raw, cfg.load_marker_set)
        latency_s = math.nan
        info = self.server_info
        if (
            info is not None
            and info.clock_frequency_hz > 0
            and raw.transmit_ticks >= raw.mid_exposure_ticks > 0
        ):
            latency_s = (raw.transmit_ticks - raw.mid_exposure_ticks) / info.clock_frequency_hz
        return MocapFrame(
            raw.frame_number, raw.timestamp_s, recv_s, drone, load, markers, latency_s
        )

    def _marker_set_load(self, raw: wire.RawFrame, name: str) -> tuple[RigidBodyPose | None, Any]:
        xyz = raw.marker_sets.get(name)
        if xyz is None:
            return None, EMPTY_MARKERS
        ned = position_to_ned(self._rotation, self.config.units_scale * xyz)
        ned = ned[np.all(np.isfinite(ned), axis=1)]
        markers = frozen(ned)
        centroid = np.full(3, np.nan) if len(ned) == 0 else ned.mean(axis=0)
        pose = RigidBodyPose(-1, name, frozen(centroid), _IDENTITY_Q, len(ned) > 0, math.nan)
        return pose, markers

"""The vehicle's motion-capture output: the NatNet emitter plus its run-time faults.

This module owns how the composed vehicle drives :mod:`sitl_mock.natnet`'s
server: where it listens (command port) and where frames go (data port),
whether mocap is emitted at all, and the frozen / dropped faults set by the
run-time fault API or the vehicle file's schedule. A frozen tracker repeats
the last poses it sent (the emitter's ``frozen``: fresh frame numbers and
timestamps, same poses); a dropped one sends nothing but goes on tracking, so
the first frame after the drop shows the current poses. Noise, latency,
dropouts and lost frames of a healthy tracker are the emitter's own
(``mocap`` section of the vehicle file).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sitl_mock.natnet import NatNetServer
from sitl_mock.physics import PhysicsState
from sitl_mock.vehicle_config import VehicleConfig

Address = tuple[str, int]


@dataclass(frozen=True, slots=True)
class MocapLinkConfig:
    """NatNet sockets: OptiTrack's defaults are command 1510, data 1511 (0: ephemeral)."""

    enabled: bool = True
    host: str = "127.0.0.1"
    command_port: int = 1510
    data_port_target: int | None = 1511


class MocapOutput:
    """Feeds the NatNet server one frame per simulation frame, with freeze/drop faults."""

    def __init__(self, cfg: VehicleConfig, link: MocapLinkConfig, rng: np.random.Generator) -> None:
        self.cfg = cfg
        self.link = link
        self._rng = rng
        self.is_frozen = cfg.mocap.frozen
        self.is_dropped = False
        self.schedule_frozen = False
        self.schedule_dropped = False
        self._server: NatNetServer | None = None
        self.frames_sent = 0
        self.frames_withheld = 0

    async def open(self) -> None:
        """Start the NatNet server (if enabled)."""
        if not self.link.enabled:
            return
        server = NatNetServer(self.cfg, self._rng)
        await server.start(self.link.host, self.link.command_port, self.link.data_port_target)
        self._server = server

    def close(self) -> None:
        """Close the server's sockets (idempotent)."""
        if self._server is not None:
            self._server.close()
            self._server = None

    @property
    def command_address(self) -> Address:
        """The NatNet command socket's bound address."""
        if self._server is None:
            raise RuntimeError("mocap is disabled")
        return self._server.command_address

    @property
    def data_address(self) -> Address | None:
        """Where frames are sent (None until a target is known)."""
        if self._server is None:
            return None
        return self._server.data_address

    @property
    def has_client(self) -> bool:
        """True once a NatNet client has sent NAT_CONNECT."""
        return self._server is not None and bool(self._server.clients)

    @property
    def is_enabled(self) -> bool:
        """True when a NatNet server runs."""
        return self._server is not None

    def emit(self, frame: int, t_s: float, state: PhysicsState) -> bool:
        """Send frame ``frame`` at simulation time ``t_s``; False if nothing went out.

        Nothing goes out under the dropped fault, for a frame the emitter loses,
        or before a client has connected (no data target).
        """
        server = self._admit()
        if server is None:
            if self._server is not None:  # withheld: the tracker still tracks (see record)
                self._server.record_state(t_s, state)
            return False
        if server.send_frame(frame, t_s, state):
            self.frames_sent += 1
            return True
        return False

    def _admit(self) -> NatNetServer | None:
        """The server to build the next frame, or None: no server, or the frame withheld (dropped)."""
        if self._server is None:
            return None
        if self.is_dropped or self.schedule_dropped:
            self.frames_withheld += 1
            return None
        self._server.frozen = self.is_frozen or self.schedule_frozen
        return self._server

    @property
    def can_emit_ahead(self) -> bool:
        """True when the next frame may go out before its physics step (``FrameSource.can_send_ahead``)."""
        return self._server is not None and self._server.source.can_send_ahead

    def emit_ahead(self, frame: int, t_s: float) -> bool:
        """:meth:`emit` of frame ``frame`` before its state exists; :meth:`record` that state next.

        The same frames, faults and counters as ``emit(frame, t_s, state)``: the
        frame shows only earlier poses (a positive latency), and the state is
        recorded next, withheld frame or not, as :meth:`emit` records it.
        """
        server = self._admit()
        if server is None:
            return False
        if server.send_frame_ahead(frame, t_s):
            self.frames_sent += 1
            return True
        return False

    def record(self, t_s: float, state: PhysicsState) -> None:
        """The state of the frame :meth:`emit_ahead` handled (sent or withheld): call once after each."""
        if self._server is not None:
            self._server.record_state(t_s, state)

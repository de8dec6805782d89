"""A minimal lockstep peer: answers every NatNet frame with exactly one setpoint.

The smallest companion the lockstep contract admits, for tests and the
real-time-factor benchmark: it connects to the NatNet command port
(NAT_CONNECT; frames then come to the same socket), reads each
NAT_FRAMEOFDATA's frame number (the first field after the packet header),
and answers it at once over MAVLink with one SET_POSITION_TARGET_LOCAL_NED
(or whatever ``answer(frame_number, client)`` sends) stamped with the frame's
time. It reads no poses: the point is the loop, not the control.
"""

from __future__ import annotations

import asyncio
import socket
import struct
from collections.abc import Callable

from sitl_mock.mavlink_client import MavlinkClient

Address = tuple[str, int]
NAT_CONNECT = 0
NAT_FRAMEOFDATA = 7
Answer = Callable[[int, MavlinkClient], None]


def hold_answer(pos_ned_m: tuple[float, float, float], frame_period_s: float) -> Answer:
    """An answer that holds one position, stamped with the frame's time [ms]."""

    def answer(frame_number: int, client: MavlinkClient) -> None:
        client.position_target(round(frame_number * frame_period_s * 1000.0), pos_ned_m)

    return answer


class LockstepPeer:
    """See the module docstring; ``frames`` counts the frames answered."""

    def __init__(self, client: MavlinkClient, answer: Answer) -> None:
        self.client = client
        self.answer = answer
        self.is_answering = True
        self.frames = 0
        self.last_frame = -1
        self._sock: socket.socket | None = None

    @classmethod
    async def open(cls, natnet_command: Address, client: MavlinkClient, answer: Answer) -> LockstepPeer:
        """Bind a socket, send NAT_CONNECT to ``natnet_command`` and start answering."""
        peer = cls(client, answer)
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.setblocking(False)
        sock.bind((natnet_command[0], 0))
        peer._sock = sock
        asyncio.get_running_loop().add_reader(sock.fileno(), peer._on_readable)
        sock.sendto(struct.pack("<HH", NAT_CONNECT, 0), natnet_command)
        return peer

    def _on_readable(self) -> None:
        for _ in range(4096):
            if self._sock is None:
                return
            try:
                data = self._sock.recv(65535)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return
            if len(data) < 8 or struct.unpack_from("<H", data)[0] != NAT_FRAMEOFDATA:
                continue
            frame_number = struct.unpack_from("<i", data, 4)[0]
            self.last_frame = frame_number
            if self.is_answering:
                self.frames += 1
                self.answer(frame_number, self.client)

    def close(self) -> None:
        """Stop reading and close the socket."""
        if self._sock is not None:
            asyncio.get_running_loop().remove_reader(self._sock.fileno())
            self._sock.close()
            self._sock = None

"""Fixtures for the mock vehicle's tests: a stepped vehicle on ephemeral loopback ports and a client.

The STEPPED clock makes every test deterministic: simulation time moves only
when the test calls ``vehicle.step`` / ``vehicle.run_for``, while MAVLink
traffic flows on real UDP sockets in between.
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import socket
import struct
from collections.abc import AsyncIterator, Mapping, Sequence
from types import SimpleNamespace

import pytest

os.environ.setdefault("MAVLINK20", "1")

from sitl_mock.clock import ClockConfig, ClockMode
from sitl_mock.mavlink_client import MavlinkClient
from sitl_mock.mavlink_io import MavlinkConfig
from sitl_mock.mocap_link import MocapLinkConfig
from sitl_mock.vehicle import MockVehicle, VehicleOptions


def stepped_options(params: Mapping[str, float] | None = None, **kw: object) -> VehicleOptions:
    """Options for a stepped vehicle, no fixed peer, no mocap (unless overridden)."""
    base: dict[str, object] = {
        "mavlink": MavlinkConfig(bind_port=0, target_port=None),
        "mocap": MocapLinkConfig(enabled=False),
        "clock": ClockConfig(mode=ClockMode.STEPPED),
        "params": dict(params or {}),
    }
    base.update(kw)
    return VehicleOptions(**base)  # type: ignore[arg-type]


@pytest.fixture
def vehicle_params() -> dict[str, float]:
    """Parameter overrides for the ``vehicle`` fixture (override in a test module)."""
    return {}


@pytest.fixture
async def vehicle(vehicle_params: dict[str, float]) -> AsyncIterator[MockVehicle]:
    async with MockVehicle.start(stepped_options(vehicle_params)) as v:
        yield v


@pytest.fixture
async def client(vehicle: MockVehicle) -> AsyncIterator[MavlinkClient]:
    c = await MavlinkClient.open(vehicle.mavlink_address)
    c.heartbeat()
    await vehicle.step(1)
    try:
        yield c
    finally:
        c.close()


async def stream(
    v: MockVehicle,
    c: MavlinkClient,
    seconds: float,
    rate_hz: float = 50.0,
    pos_ned_m: Sequence[float] | None = None,
    vel_ned_m_s: Sequence[float] | None = None,
    acc_ned_m_s2: Sequence[float] | None = None,
    yaw_rad: float | None = None,
) -> None:
    """Stream position targets at ``rate_hz`` for ``seconds`` of simulation time."""
    frames = max(1, round(1.0 / (rate_hz * v.dt_s)))
    for _ in range(max(1, round(seconds * rate_hz))):
        c.position_target(int(v.sim_time_s * 1000), pos_ned_m, vel_ned_m_s, acc_ned_m_s2, yaw_rad)
        await v.step(frames)


async def takeoff_to_offboard(v: MockVehicle, c: MavlinkClient, alt_m: float = 1.5) -> None:
    """Arm, stream a hover setpoint, switch to OFFBOARD and climb to ``alt_m``."""
    hover = (0.0, 0.0, -alt_m)
    await stream(v, c, 0.2, pos_ned_m=hover)
    assert (await c.set_mode(6)).result == 0
    assert (await c.arm()).result == 0
    await stream(v, c, 4.0, pos_ned_m=hover)


@contextlib.asynccontextmanager
async def natnet_frames(v: MockVehicle) -> AsyncIterator[list[bytes]]:
    """A NatNet client socket on loopback: sends NAT_CONNECT to ``v`` and collects every datagram it gets."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.setblocking(False)
    sock.bind(("127.0.0.1", 0))
    frames: list[bytes] = []

    def read() -> None:
        while True:
            try:
                frames.append(sock.recv(65535))
            except BlockingIOError:
                return

    loop = asyncio.get_running_loop()
    loop.add_reader(sock.fileno(), read)
    try:
        sock.sendto(struct.pack("<HH", 0, 0), v.natnet_command_address)  # NAT_CONNECT
        yield frames
    finally:
        loop.remove_reader(sock.fileno())
        sock.close()


@pytest.fixture
def fly() -> SimpleNamespace:
    """The helpers above, for test modules (``fly.stream(...)``, ``fly.takeoff_to_offboard(...)``)."""
    return SimpleNamespace(
        stream=stream, takeoff_to_offboard=takeoff_to_offboard, options=stepped_options, natnet_frames=natnet_frames
    )

"""The MAVSDK 4 backend against a pymavlink PX4-like peer written here, on real UDP sockets."""

from __future__ import annotations

import asyncio
import os
import socket
from collections.abc import AsyncIterator
from pathlib import Path
from typing import Any, cast

import pytest

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from companion.link.base import AutopilotKind, FlightMode, Link, LinkConfig, LinkError
from companion.link.mavsdk_backend import MavsdkLink, mavsdk_url

pytest.importorskip("mavsdk")


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Px4Peer(asyncio.DatagramProtocol):
    """Heartbeats as PX4 quadrotor, ACKs every COMMAND_LONG, applies arm and DO_SET_MODE."""

    def __init__(self, target: tuple[str, int]) -> None:
        self.mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
        self.target = target
        self.transport: asyncio.DatagramTransport | None = None
        self.base_mode = 1
        self.custom_mode = 4 << 16 | 3 << 24  # AUTO.LOITER
        self.received: list[Any] = []

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = cast(asyncio.DatagramTransport, transport)

    def send(self, msg: Any) -> None:
        assert self.transport is not None
        self.transport.sendto(msg.pack(self.mav), self.target)
        self.mav.seq = (self.mav.seq + 1) % 256

    def heartbeat(self) -> None:
        self.send(self.mav.heartbeat_encode(2, 12, self.base_mode, self.custom_mode, 4))

    def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
        self.target = addr
        for msg in self.mav.parse_buffer(data) or []:
            self.received.append(msg)
            if msg.get_type() == "COMMAND_LONG" and msg.target_system == 1:
                if msg.command == 400:
                    self.base_mode = (
                        (self.base_mode | 128) if msg.param1 == 1 else (self.base_mode & ~128)
                    )
                elif msg.command == 176:
                    self.custom_mode = int(msg.param2) << 16 | int(msg.param3) << 24
                self.send(
                    self.mav.command_ack_encode(
                        msg.command, 0, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()
                    )
                )
                self.heartbeat()

    def of_type(self, msg_type: str) -> list[Any]:
        return [m for m in self.received if m.get_type() == msg_type]


@pytest.fixture
async def px4() -> AsyncIterator[tuple[MavsdkLink, Px4Peer]]:
    port = free_udp_port()
    loop = asyncio.get_running_loop()
    peer = Px4Peer(("127.0.0.1", port))
    transport, _ = await loop.create_datagram_endpoint(lambda: peer, local_addr=("127.0.0.1", 0))

    async def beat() -> None:
        while True:
            peer.heartbeat()
            await asyncio.sleep(0.2)

    beating = asyncio.create_task(beat())
    link = await MavsdkLink.open(
        LinkConfig(mode="udpin", local_host="127.0.0.1", local_port=port), timeout_s=5.0
    )
    try:
        yield link, peer
    finally:
        beating.cancel()
        await link.close()
        transport.close()


async def test_arm_setpoint_offboard_through_mavsdk(px4: tuple[MavsdkLink, Px4Peer]) -> None:
    link, peer = px4
    assert isinstance(link, Link)
    status = await link.wait_vehicle(3.0)
    assert status.autopilot is AutopilotKind.PX4 and link.is_link_alive()
    await link.arm()
    await asyncio.wait_for(_until(lambda: link.vehicle.is_armed), 3.0)
    assert link.send_position_target_local_ned(0, pos_ned_m=(1.0, 2.0, -1.5), yaw_rad=0.0)
    await asyncio.wait_for(_until(lambda: bool(peer.of_type("SET_POSITION_TARGET_LOCAL_NED"))), 3.0)
    target = peer.of_type("SET_POSITION_TARGET_LOCAL_NED")[-1]
    assert target.type_mask == 2552 and (target.x, target.y, target.z) == (1.0, 2.0, -1.5)
    await link.set_mode(FlightMode.OFFBOARD)
    await asyncio.wait_for(_until(lambda: link.vehicle.mode is FlightMode.OFFBOARD), 3.0)
    assert [m for m in peer.of_type("COMMAND_LONG") if m.command == 176][-1].param2 == 6
    # attitude, external vision and odometry go out through MAVSDK too
    assert link.send_attitude_target(0, (1.0, 0.0, 0.0, 0.0), 0.55)
    assert link.send_vision_position_estimate(1_000_000, (1.0, 2.0, -1.0), (0.0, 0.0, 0.5))
    assert link.send_odometry(1_000_001, (1.0, 2.0, -1.0), (1.0, 0.0, 0.0, 0.0), (0.2, 0.0, 0.0))

    def arrived() -> bool:
        return all(
            peer.of_type(t) for t in ("SET_ATTITUDE_TARGET", "VISION_POSITION_ESTIMATE", "ODOMETRY")
        )

    await asyncio.wait_for(_until(arrived), 3.0)
    att = peer.of_type("SET_ATTITUDE_TARGET")[-1]
    assert att.thrust == pytest.approx(0.55) and att.q[0] == pytest.approx(1.0)
    vpe = peer.of_type("VISION_POSITION_ESTIMATE")[-1]
    assert (vpe.x, vpe.y, vpe.z) == (1.0, 2.0, -1.0) and vpe.yaw == pytest.approx(0.5)
    odo = peer.of_type("ODOMETRY")[-1]
    assert odo.frame_id == 20 and odo.vx == pytest.approx(0.2) and odo.x == 1.0
    assert link.stats.tx_errors == 0
    # a burst: two setpoints in flight at most, the rest dropped and counted (the loop never waits)
    dropped = link.stats.tx_dropped
    sent = [link.send_position_target_local_ned(0, pos_ned_m=(0.0, 0.0, -1.0)) for _ in range(5)]
    assert sent == [True, True, False, False, False] and link.stats.tx_dropped == dropped + 3


async def _until(predicate: Any) -> None:
    while not predicate():
        await asyncio.sleep(0.02)


def test_signing_key_is_refused(tmp_path: Path) -> None:
    key = tmp_path / "k"
    key.write_bytes(bytes(32))
    key.chmod(0o600)
    with pytest.raises(LinkError, match="cannot sign"):
        MavsdkLink(LinkConfig(signing_key_file=key, backend="mavsdk"))


def test_urls() -> None:
    assert (
        mavsdk_url(LinkConfig(local_host="127.0.0.1", local_port=14540))
        == "udpin://127.0.0.1:14540"
    )
    assert (
        mavsdk_url(LinkConfig(mode="udpout", remote_host="10.0.0.5", remote_port=14580))
        == "udpout://10.0.0.5:14580"
    )


async def test_mavsdk_backend_flies_sitl_mock() -> None:
    """Arm, takeoff, offboard position and land through MAVSDK against the mock vehicle."""
    vehicle_mod = pytest.importorskip("sitl_mock.vehicle")
    from sitl_mock.clock import ClockConfig, ClockMode
    from sitl_mock.mavlink_io import MavlinkConfig
    from sitl_mock.mocap_link import MocapLinkConfig

    port = free_udp_port()
    options = vehicle_mod.VehicleOptions(
        mavlink=MavlinkConfig(bind_port=0, target_port=port),
        mocap=MocapLinkConfig(enabled=False),
        clock=ClockConfig(mode=ClockMode.REALTIME, speed_factor=4.0),
    )
    async with vehicle_mod.MockVehicle.start(options):
        link = await MavsdkLink.open(
            LinkConfig(local_host="127.0.0.1", local_port=port), timeout_s=5.0
        )
        streaming = True

        async def stream() -> None:
            while streaming:
                link.send_position_target_local_ned(0, pos_ned_m=(0.3, 0.0, -1.0), yaw_rad=0.0)
                await asyncio.sleep(0.02)

        try:
            await link.wait_vehicle(5.0)
            assert await link.read_param("COM_OF_LOSS_T") > 0.0
            report = await link.check_preflight()
            assert [f.param for f in report.findings] == ["COM_OF_LOSS_T", "COM_OBL_RC_ACT"]
            await link.arm()
            await link.takeoff(1.0)
            await asyncio.wait_for(_until(lambda: link.vehicle.pos_ned_m[2] < -0.8), 10.0)
            task = asyncio.create_task(stream())
            await asyncio.sleep(0.1)
            await link.set_mode(FlightMode.OFFBOARD)
            await asyncio.wait_for(_until(lambda: abs(link.vehicle.pos_ned_m[0] - 0.3) < 0.1), 10.0)
            assert link.vehicle.mode is FlightMode.OFFBOARD
            streaming = False
            await task
            await link.land()
            await asyncio.wait_for(_until(lambda: not link.vehicle.is_armed), 20.0)
        finally:
            streaming = False
            await link.close()

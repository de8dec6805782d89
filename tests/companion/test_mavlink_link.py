"""MavlinkLink against a pymavlink peer written here, on real UDP sockets on 127.0.0.1.

The peer is plain pymavlink (``MAVLink`` codec, its own signing): a small vehicle that
sends heartbeats, answers COMMAND_LONG with COMMAND_ACK (or drops a configured number
of ACKs), PARAM_REQUEST_READ / PARAM_SET with PARAM_VALUE, and records what it gets.
"""

from __future__ import annotations

import asyncio
import math
import os
import struct
from collections.abc import AsyncIterator
from pathlib import Path
from typing import Any, cast

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from companion.link import modes
from companion.link.base import (
    AutopilotKind,
    CommandRejectedError,
    CommandTimeoutError,
    FlightMode,
    LandedState,
    Link,
    LinkConfig,
    LinkError,
    NoVehicleError,
    SigningKeyError,
)
from companion.link.codec import load_signing_key, signing_timestamp_now
from companion.link.mavlink import MavlinkLink

KEY = bytes(range(32))
OTHER_KEY = bytes(range(1, 33))


class FakeVehicle(asyncio.DatagramProtocol):
    """A pymavlink vehicle: PX4 (autopilot 12) or ArduPilot (3)."""

    def __init__(self, autopilot: int, key: bytes | None = None, system_id: int = 1) -> None:
        self.mav = mavlink2.MAVLink(None, srcSystem=system_id, srcComponent=1)
        self.mav.robust_parsing = True
        if key is not None:
            self.mav.signing.secret_key = key
            self.mav.signing.sign_outgoing = True
            self.mav.signing.link_id = 7
            self.mav.signing.timestamp = signing_timestamp_now()
            self.mav.signing.allow_unsigned_callback = lambda _m, _i: False
        self.autopilot = autopilot
        self.base_mode = modes.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        self.custom_mode = 0
        self.transport: asyncio.DatagramTransport | None = None
        self.companion: tuple[str, int] | None = None
        self.received: list[Any] = []
        self.raw_sent: list[bytes] = []
        self.drop_acks: dict[int, int] = {}
        self.ack_result: dict[int, int] = {}
        self.in_progress_first: set[int] = set()
        self.silent = False
        self.params: dict[str, tuple[float, int]] = {}

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = cast(asyncio.DatagramTransport, transport)

    def send(self, msg: Any) -> bytes:
        buf = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        self.send_raw(buf)
        return buf

    def send_raw(self, buf: bytes) -> None:
        assert self.transport is not None and self.companion is not None
        self.raw_sent.append(buf)
        self.transport.sendto(buf, self.companion)

    def heartbeat(self) -> bytes:
        return self.send(
            self.mav.heartbeat_encode(2, self.autopilot, self.base_mode, self.custom_mode, 4)
        )

    def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
        self.companion = addr
        for msg in self.mav.parse_buffer(data) or []:
            if msg.get_type() == "BAD_DATA":
                continue
            self.received.append(msg)
            if not self.silent:
                self._answer(msg)

    def _answer(self, msg: Any) -> None:
        t = msg.get_type()
        if t == "COMMAND_LONG":
            cmd = msg.command
            if self.drop_acks.get(cmd, 0) > 0:
                self.drop_acks[cmd] -= 1
                return
            if cmd in self.in_progress_first:
                # IN_PROGRESS now, the final ACCEPTED later than one per-try timeout
                self.in_progress_first.discard(cmd)
                ids = (msg.get_srcSystem(), msg.get_srcComponent())
                self.send(self.mav.command_ack_encode(cmd, 5, 50, 0, *ids))
                final = self.mav.command_ack_encode(cmd, 0, 100, 0, *ids)
                asyncio.get_running_loop().call_later(0.25, self.send, final)
                return
            result = self.ack_result.get(cmd, 0)
            if result == 0 and cmd == 400:
                armed = modes.MAV_MODE_FLAG_SAFETY_ARMED
                self.base_mode = (
                    (self.base_mode | armed) if msg.param1 == 1 else (self.base_mode & ~armed)
                )
            if result == 0 and cmd == 176:
                if self.autopilot == modes.MAV_AUTOPILOT_PX4:
                    self.custom_mode = modes.px4_custom_mode(int(msg.param2), int(msg.param3))
                else:
                    self.custom_mode = int(msg.param2)
            self.send(
                self.mav.command_ack_encode(
                    cmd, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()
                )
            )
            self.heartbeat()
        elif t == "PARAM_REQUEST_READ" and msg.param_id in self.params:
            value, ptype = self.params[msg.param_id]
            self.send(
                self.mav.param_value_encode(
                    msg.param_id.encode(), value, ptype, len(self.params), 0
                )
            )
        elif t == "PARAM_SET" and msg.param_id in self.params:
            self.params[msg.param_id] = (msg.param_value, msg.param_type)
            self.send(
                self.mav.param_value_encode(
                    msg.param_id.encode(), msg.param_value, msg.param_type, len(self.params), 0
                )
            )

    def of_type(self, msg_type: str) -> list[Any]:
        return [m for m in self.received if m.get_type() == msg_type]


def px4_int(value: int) -> float:
    """PX4's byte-wise encoding of an INT32 parameter."""
    return float(struct.unpack("<f", struct.pack("<i", value))[0])


async def start_pair(
    autopilot: int = modes.MAV_AUTOPILOT_PX4,
    vehicle_key: bytes | None = None,
    key_file: Path | None = None,
    **config: Any,
) -> tuple[MavlinkLink, FakeVehicle]:
    loop = asyncio.get_running_loop()
    cfg = LinkConfig(
        mode="udpin",
        local_host="127.0.0.1",
        local_port=0,
        command_timeout_s=0.15,
        command_retries=2,
        heartbeat_timeout_s=0.5,
        signing_key_file=key_file,
        **config,
    )
    link = await MavlinkLink.open(cfg)
    vehicle = FakeVehicle(autopilot, vehicle_key)
    await loop.create_datagram_endpoint(lambda: vehicle, local_addr=("127.0.0.1", 0))
    vehicle.companion = link.local_address
    return link, vehicle


@pytest.fixture
async def px4() -> AsyncIterator[tuple[MavlinkLink, FakeVehicle]]:
    link, vehicle = await start_pair()
    vehicle.heartbeat()
    await link.wait_vehicle(2.0)
    yield link, vehicle
    await link.close()
    assert vehicle.transport is not None
    vehicle.transport.close()


async def settle(predicate: Any, timeout_s: float = 2.0) -> None:
    """Yield to the loop until ``predicate()`` holds (bounded)."""
    async with asyncio.timeout(timeout_s):
        while not predicate():
            await asyncio.sleep(0.005)


async def test_px4_detection_heartbeat_and_state(px4: tuple[MavlinkLink, FakeVehicle]) -> None:
    link, vehicle = px4
    assert isinstance(link, Link)
    status = link.status.get()
    assert status.autopilot is AutopilotKind.PX4
    assert status.system_id == 1 and not status.is_armed and link.is_link_alive()
    assert link.peer_address == vehicle.transport.get_extra_info("sockname")[:2]  # type: ignore[union-attr]
    vehicle.send(vehicle.mav.local_position_ned_encode(1234, 1.0, 2.0, -3.0, 0.1, 0.2, 0.3))
    vehicle.send(vehicle.mav.attitude_encode(1235, 0.01, 0.02, 0.5, 0.0, 0.0, 0.1))
    vehicle.send(vehicle.mav.extended_sys_state_encode(0, 2))
    vehicle.send(vehicle.mav.statustext_encode(4, b"Preflight Fail: test"))
    await settle(lambda: len(link.vehicle.statustexts) == 1)
    s = link.vehicle
    assert s.pos_ned_m.tolist() == [1.0, 2.0, -3.0] and s.local_time_boot_ms == 1234
    assert s.attitude_rpy_rad[2] == pytest.approx(0.5)
    assert s.landed_state is LandedState.IN_AIR
    assert s.statustexts[0].text == "Preflight Fail: test"
    # our own heartbeat: onboard controller, sent once the vehicle's address is known
    await settle(lambda: len(vehicle.of_type("HEARTBEAT")) >= 1, 5.0)
    hb = vehicle.of_type("HEARTBEAT")[0]
    assert hb.type == 18 and hb.autopilot == 8 and hb.get_srcComponent() == 191


async def test_arm_mode_takeoff_land_px4(px4: tuple[MavlinkLink, FakeVehicle]) -> None:
    link, vehicle = px4
    vehicle.params["MIS_TAKEOFF_ALT"] = (2.5, 9)
    await link.arm()
    await settle(lambda: link.vehicle.is_armed)
    await link.set_mode(FlightMode.OFFBOARD)
    await settle(lambda: link.vehicle.mode is FlightMode.OFFBOARD)
    assert vehicle.custom_mode == 6 << 16
    await link.set_mode(FlightMode.HOLD)
    await settle(lambda: link.vehicle.mode is FlightMode.HOLD)
    assert vehicle.custom_mode == (4 << 16 | 3 << 24)
    await link.takeoff(1.5)
    assert vehicle.params["MIS_TAKEOFF_ALT"][0] == pytest.approx(1.5)
    takeoff = vehicle.of_type("COMMAND_LONG")[-1]
    assert takeoff.command == 22 and math.isnan(takeoff.param7)
    await link.land()
    assert vehicle.of_type("COMMAND_LONG")[-1].command == 21
    await link.disarm(force=True)
    last = vehicle.of_type("COMMAND_LONG")[-1]
    assert last.command == 400 and last.param1 == 0 and last.param2 == 21196
    assert link.stats.command_retries == 0


async def test_lost_ack_is_retried_with_confirmation(px4: tuple[MavlinkLink, FakeVehicle]) -> None:
    link, vehicle = px4
    vehicle.drop_acks[400] = 2
    await link.arm()
    arms = [m for m in vehicle.of_type("COMMAND_LONG") if m.command == 400]
    assert [m.confirmation for m in arms] == [0, 1, 2]
    assert link.stats.command_retries == 2 and link.stats.command_timeouts == 0


async def test_timeout_after_all_retries(px4: tuple[MavlinkLink, FakeVehicle]) -> None:
    link, vehicle = px4
    vehicle.drop_acks[400] = 10
    with pytest.raises(CommandTimeoutError, match=r"COMPONENT_ARM_DISARM.*3 tries"):
        await link.arm()
    assert link.stats.command_timeouts == 1
    assert len([m for m in vehicle.of_type("COMMAND_LONG") if m.command == 400]) == 3


async def test_rejected_and_in_progress(px4: tuple[MavlinkLink, FakeVehicle]) -> None:
    link, vehicle = px4
    vehicle.ack_result[400] = 4  # MAV_RESULT_FAILED
    with pytest.raises(CommandRejectedError, match="MAV_RESULT_FAILED"):
        await link.arm()
    vehicle.ack_result.pop(400)
    vehicle.in_progress_first.add(400)
    sent_before = len(vehicle.of_type("COMMAND_LONG"))
    await link.arm()  # IN_PROGRESS extends the wait: no resend, no timeout
    assert len(vehicle.of_type("COMMAND_LONG")) == sent_before + 1
    assert link.stats.command_retries == 0 and link.stats.command_timeouts == 0


async def test_params_px4_int_and_float(px4: tuple[MavlinkLink, FakeVehicle]) -> None:
    link, vehicle = px4
    vehicle.params["COM_OF_LOSS_T"] = (1.0, 9)
    vehicle.params["COM_OBL_RC_ACT"] = (px4_int(4), 6)
    assert await link.read_param("COM_OF_LOSS_T") == 1.0
    assert await link.read_param("COM_OBL_RC_ACT") == 4.0
    report = await link.check_preflight()
    assert report.ok, report.refusals
    vehicle.params["COM_OBL_RC_ACT"] = (px4_int(6), 6)
    vehicle.params["COM_OF_LOSS_T"] = (0.0, 9)
    report = await link.check_preflight()
    assert not report.ok
    assert any("Terminate" in r for r in report.refusals)
    assert any("COM_OF_LOSS_T is 0 s" in r for r in report.refusals)
    assert await link.write_param("COM_OBL_RC_ACT", 5) == 5.0
    assert vehicle.params["COM_OBL_RC_ACT"][0] == px4_int(5)
    with pytest.raises(CommandTimeoutError, match="parameter NO_SUCH_PARAM"):
        await link.read_param("NO_SUCH_PARAM")


async def test_ardupilot_modes_takeoff_and_preflight() -> None:
    link, vehicle = await start_pair(modes.MAV_AUTOPILOT_ARDUPILOTMEGA)
    try:
        vehicle.custom_mode = 0
        vehicle.heartbeat()
        status = await link.wait_vehicle(2.0)
        assert status.autopilot is AutopilotKind.ARDUPILOT and status.mode is FlightMode.MANUAL
        await link.arm()
        await link.takeoff(2.0)  # switches to GUIDED first
        sent = vehicle.of_type("COMMAND_LONG")
        assert sent[-2].command == 176 and sent[-2].param2 == 4
        assert sent[-1].command == 22 and sent[-1].param7 == 2.0
        await settle(lambda: link.vehicle.mode is FlightMode.OFFBOARD)
        await link.set_mode(FlightMode.HOLD)
        assert vehicle.custom_mode == 17
        await link.land()
        assert vehicle.custom_mode == 9
        await settle(lambda: link.vehicle.mode is FlightMode.LAND)
        vehicle.params.update(
            {"FS_GCS_ENABLE": (0.0, 2), "SYSID_MYGCS": (255.0, 4), "GUID_TIMEOUT": (3.0, 9)}
        )
        report = await link.check_preflight()
        refusals = " | ".join(report.refusals)
        assert "FS_GCS_ENABLE is 0" in refusals and "never time out" in refusals
        assert "SYSID_MYGCS is 255" in refusals and "GUID_TIMEOUT is 3 s" in refusals
        vehicle.params.update(
            {"FS_GCS_ENABLE": (5.0, 2), "SYSID_MYGCS": (1.0, 4), "GUID_TIMEOUT": (1.0, 9)}
        )
        (await link.check_preflight()).raise_if_refused()
    finally:
        await link.close()


async def test_no_vehicle_and_link_loss() -> None:
    link, vehicle = await start_pair()
    try:
        with pytest.raises(NoVehicleError):
            await link.arm()
        with pytest.raises(TimeoutError):
            await link.wait_vehicle(0.05)
        assert not link.send_position_target_local_ned(0, pos_ned_m=(0, 0, -1))
        assert link.stats.tx_no_peer >= 1
        vehicle.heartbeat()
        await link.wait_vehicle(1.0)
        assert link.is_link_alive()
        await link.wait_status(lambda s: not s.is_link_alive, 2.0)
        assert not link.is_link_alive()
        vehicle.heartbeat()
        await link.wait_status(lambda s: s.is_link_alive, 1.0)
    finally:
        await link.close()


async def test_setpoint_senders_type_masks(px4: tuple[MavlinkLink, FakeVehicle]) -> None:
    link, vehicle = px4
    assert link.send_position_target_local_ned(10, pos_ned_m=(1, 2, -3), yaw_rad=0.5)
    assert link.send_position_target_local_ned(11, vel_ned_m_s=(1, 0, 0), yaw_rad=0.0)
    assert link.send_position_target_local_ned(12, acc_ned_m_s2=(0.5, 0, 0))
    assert link.send_position_target_local_ned(13, (1, 2, -3), (0.1, 0, 0))
    assert link.send_position_target_local_ned(14, (1, 2, -3), (0.1, 0, 0), (0.2, 0, 0), 0.0)
    for bad in ({"pos_ned_m": (0, 0, 0), "acc_ned_m_s2": (0, 0, 0)}, {}):
        with pytest.raises(ValueError, match="combination PX4 accepts"):
            link.send_position_target_local_ned(15, **bad)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="finite"):
        link.send_position_target_local_ned(15, pos_ned_m=(0, float("nan"), 0))
    assert link.send_attitude_target(16, (1, 0, 0, 0), 0.6)
    assert link.send_attitude_target(17, None, 0.5, body_rates=(0.1, 0, 0))
    with pytest.raises(ValueError, match="thrust"):
        link.send_attitude_target(18, (1, 0, 0, 0), 1.5)
    with pytest.raises(ValueError, match="unit quaternion"):
        link.send_attitude_target(18, (2, 0, 0, 0), 0.5)
    assert link.send_vision_position_estimate(1_000_000, (1, 2, -3), (0, 0, 0.1))
    assert link.send_odometry(1_000_001, (1, 2, -3), (1, 0, 0, 0))
    assert link.send_odometry(1_000_002, (1, 2, -3), (1, 0, 0, 0), vel_ned_m_s=(0.1, 0, 0))
    await settle(lambda: len(vehicle.of_type("ODOMETRY")) == 2)
    masks = [m.type_mask for m in vehicle.of_type("SET_POSITION_TARGET_LOCAL_NED")]
    # MAVSDK's set_position_ned and set_velocity_ned give 2552 and 2503
    assert masks == [2552, 2503, 3135, 3520, 2048]
    att = vehicle.of_type("SET_ATTITUDE_TARGET")
    assert [a.type_mask for a in att] == [7, 128] and att[0].thrust == pytest.approx(0.6)
    odo = vehicle.of_type("ODOMETRY")
    assert odo[0].frame_id == 20 and odo[0].child_frame_id == 12 and math.isnan(odo[0].vx)
    assert odo[1].child_frame_id == 20 and odo[1].vx == pytest.approx(0.1)
    assert odo[0].estimator_type == 1
    vpe = vehicle.of_type("VISION_POSITION_ESTIMATE")[0]
    assert (vpe.x, vpe.y, vpe.z) == (1, 2, -3) and math.isnan(vpe.covariance[0])


async def test_garbage_counted_and_survived(px4: tuple[MavlinkLink, FakeVehicle]) -> None:
    link, vehicle = px4
    before = link.stats
    vehicle.send_raw(b"\x00\x01garbage\xff" * 5)
    vehicle.send_raw(b"\xfd\x40\x00\x00")  # a truncated MAVLink 2 header
    good = vehicle.mav.heartbeat_encode(2, 12, 1, 0, 4).pack(vehicle.mav)
    corrupt = bytearray(good)
    corrupt[-1] ^= 0xFF  # CRC broken
    vehicle.send_raw(bytes(corrupt))
    rx_before = link.stats.rx
    vehicle.heartbeat()
    await settle(lambda: link.stats.rx > rx_before)
    after = link.stats
    assert after.bad_data >= before.bad_data + 3
    assert link.vehicle.heartbeats >= 2 and link.is_link_alive()


def _write_key(tmp_path: Path, key: bytes, mode: int = 0o600) -> Path:
    path = tmp_path / "signing.key"
    path.write_bytes(key)
    path.chmod(mode)
    return path


def test_signing_key_file_checks(tmp_path: Path) -> None:
    path = _write_key(tmp_path, KEY, 0o644)
    with pytest.raises(SigningKeyError, match=r"mode 0644.*0600 or stricter"):
        load_signing_key(path)
    path.chmod(0o600)
    assert load_signing_key(path) == KEY
    path.write_text(KEY.hex() + "\n")
    assert load_signing_key(path) == KEY
    path.write_bytes(b"short")
    with pytest.raises(SigningKeyError, match="32 raw bytes"):
        load_signing_key(path)
    with pytest.raises(SigningKeyError, match="cannot read"):
        load_signing_key(tmp_path / "missing.key")


async def test_signing_rejects_unsigned_forged_and_replayed(tmp_path: Path) -> None:
    link, vehicle = await start_pair(vehicle_key=KEY, key_file=_write_key(tmp_path, KEY))
    try:
        signed_hb = vehicle.heartbeat()
        await link.wait_vehicle(1.0)
        assert link.is_signing
        # commands go out signed, the vehicle (same key) accepts them and answers signed
        await link.arm()
        assert vehicle.of_type("COMMAND_LONG")[-1].get_signed()
        assert link.vehicle.heartbeats >= 2  # the vehicle's signed answers got through
        hb_count = link.vehicle.heartbeats
        # unsigned
        plain = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
        vehicle.send_raw(plain.heartbeat_encode(2, 12, 129, 0, 4).pack(plain))
        # wrong key
        forger = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
        forger.signing.secret_key = OTHER_KEY
        forger.signing.sign_outgoing = True
        forger.signing.timestamp = signing_timestamp_now() + 10**9
        vehicle.send_raw(forger.heartbeat_encode(2, 12, 129, 0, 4).pack(forger))
        # replay of an old correctly signed frame
        vehicle.send_raw(signed_hb)
        rx_before = link.stats.rx
        vehicle.heartbeat()  # still accepted after the forged huge timestamp
        await settle(lambda: link.stats.rx > rx_before)
        stats = link.stats
        assert stats.unsigned_dropped == 1
        assert stats.bad_signature == 1
        assert stats.replayed == 1
        assert stats.bad_data == 0
        assert link.vehicle.heartbeats == hb_count + 1
    finally:
        await link.close()


async def test_unsigned_link_accepts_unsigned(px4: tuple[MavlinkLink, FakeVehicle]) -> None:
    link, vehicle = px4
    assert not link.is_signing
    await link.arm()
    assert link.stats.unsigned_dropped == 0 and link.stats.bad_signature == 0
    # our frames are unsigned: incompat flags 0
    assert vehicle.of_type("COMMAND_LONG")[-1].get_header().incompat_flags == 0


async def test_vehicle_without_key_cannot_command_signed_link(tmp_path: Path) -> None:
    link, vehicle = await start_pair(key_file=_write_key(tmp_path, KEY))
    try:
        vehicle.heartbeat()
        with pytest.raises(TimeoutError):
            await link.wait_vehicle(0.2)
        assert link.stats.unsigned_dropped >= 1
    finally:
        await link.close()


async def test_udpout_mode_sends_heartbeat_to_vehicle() -> None:
    loop = asyncio.get_running_loop()
    vehicle = FakeVehicle(modes.MAV_AUTOPILOT_PX4)
    transport, _ = await loop.create_datagram_endpoint(lambda: vehicle, local_addr=("127.0.0.1", 0))
    port = transport.get_extra_info("sockname")[1]
    link = await MavlinkLink.open(
        LinkConfig(mode="udpout", local_host="127.0.0.1", remote_host="127.0.0.1", remote_port=port)
    )
    try:
        await settle(lambda: vehicle.companion is not None)
        vehicle.heartbeat()
        status = await link.wait_vehicle(1.0)
        assert status.autopilot is AutopilotKind.PX4
    finally:
        await link.close()
        transport.close()


def test_config_errors() -> None:
    with pytest.raises(ValueError, match=r"link\.mode"):
        LinkConfig(mode="tcp")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"link\.local_port"):
        LinkConfig(local_port=70000)
    with pytest.raises(ValueError, match="heartbeat_timeout_s"):
        LinkConfig(heartbeat_timeout_s=0)


# ---------------------------------------------------------------- against sitl_mock (an independent peer)


async def test_flight_against_sitl_mock() -> None:
    """Preflight, arm, takeoff, offboard stream, offboard-loss failsafe and land on the mock vehicle."""
    vehicle_mod = pytest.importorskip("sitl_mock.vehicle")
    from sitl_mock.clock import ClockConfig, ClockMode
    from sitl_mock.mavlink_io import MavlinkConfig
    from sitl_mock.mocap_link import MocapLinkConfig

    link = await MavlinkLink.open(
        LinkConfig(
            local_host="127.0.0.1",
            local_port=0,
            command_timeout_s=0.5,
            heartbeat_timeout_s=2.0,
        )
    )
    options = vehicle_mod.VehicleOptions(
        mavlink=MavlinkConfig(bind_port=0, target_port=link.local_address[1]),
        mocap=MocapLinkConfig(enabled=False),
        clock=ClockConfig(mode=ClockMode.REALTIME, speed_factor=4.0),
    )
    streaming = True

    async def stream(pos: tuple[float, float, float]) -> None:
        while streaming:
            link.send_position_target_local_ned(0, pos_ned_m=pos, yaw_rad=0.0)
            await asyncio.sleep(0.01)

    try:
        async with vehicle_mod.MockVehicle.start(options):
            status = await link.wait_vehicle(5.0)
            assert status.autopilot is AutopilotKind.PX4
            report = await link.check_preflight()
            assert [f.param for f in report.findings] == ["COM_OF_LOSS_T", "COM_OBL_RC_ACT"]
            assert all(math.isfinite(f.value) for f in report.findings), report.refusals
            await link.arm()
            await link.takeoff(1.0)
            await link.wait_status(lambda s: s.pos_ned_m[2] < -0.8, 10.0)
            task = asyncio.create_task(stream((0.5, 0.0, -1.0)))
            await asyncio.sleep(0.1)
            await link.set_mode(FlightMode.OFFBOARD)
            await link.wait_status(lambda s: s.mode is FlightMode.OFFBOARD, 2.0)
            await link.wait_status(lambda s: abs(s.pos_ned_m[0] - 0.5) < 0.1, 10.0)
            streaming = False
            await task
            # the stream stopped: PX4's offboard-loss failsafe takes over (COM_OF_LOSS_T)
            failsafe = await link.wait_status(lambda s: s.mode is not FlightMode.OFFBOARD, 5.0)
            assert failsafe.mode is not FlightMode.OFFBOARD
            await link.land()
            await link.wait_status(
                lambda s: s.landed_state is LandedState.ON_GROUND or not s.is_armed, 20.0
            )
            assert link.stats.bad_data == 0 and link.stats.command_timeouts == 0
    finally:
        streaming = False
        await link.close()


def test_link_urls() -> None:
    cfg = LinkConfig.from_url("udpin:0.0.0.0:14540", command_retries=1)
    assert (cfg.mode, cfg.local_host, cfg.local_port, cfg.command_retries) == (
        "udpin",
        "0.0.0.0",
        14540,
        1,
    )
    cfg = LinkConfig.from_url("udpout://10.0.0.5:14580")
    assert (cfg.mode, cfg.remote_host, cfg.remote_port) == ("udpout", "10.0.0.5", 14580)
    for bad in ("tcp:1.2.3.4:5", "udpin:14540", "udpin:host:port"):
        with pytest.raises(ValueError, match="udpin:HOST:PORT"):
            LinkConfig.from_url(bad)


async def test_open_link_picks_the_backend() -> None:
    from companion.link import open_link

    link = await open_link(LinkConfig(local_host="127.0.0.1", local_port=0))
    try:
        assert isinstance(link, MavlinkLink)
    finally:
        await link.close()


@settings(max_examples=200, deadline=None)
@given(junk=st.lists(st.binary(max_size=300), max_size=6), signed=st.booleans())
def test_random_datagrams_never_crash_the_protocol(junk: list[bytes], signed: bool) -> None:
    """Any bytes: counted as bad data (or accepted if they happen to be valid), never raised;
    a valid frame afterwards still gets through."""
    from companion.link.codec import make_codec, setup_signing
    from companion.link.transport import MavlinkDatagramProtocol

    mav = make_codec(1, 191)
    if signed:
        setup_signing(mav, KEY, initial_timestamp=1000)
    seen: list[Any] = []
    proto = MavlinkDatagramProtocol(mav, lambda msg, addr: seen.append(msg))
    for data in junk:
        proto.datagram_received(data, ("127.0.0.1", 9))
    peer = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    if signed:
        peer.signing.secret_key, peer.signing.sign_outgoing, peer.signing.timestamp = (
            KEY,
            True,
            2**40,
        )
    before = len(seen)
    proto.datagram_received(peer.heartbeat_encode(2, 12, 1, 0, 4).pack(peer), ("127.0.0.1", 9))
    assert len(seen) == before + 1 and seen[-1].get_type() == "HEARTBEAT"


async def test_setup_signing_at_runtime(px4: tuple[MavlinkLink, FakeVehicle]) -> None:
    link, vehicle = px4
    link.setup_signing(KEY)
    assert link.is_signing
    plain = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    vehicle.send_raw(plain.heartbeat_encode(2, 12, 1, 0, 4).pack(plain))
    await settle(lambda: link.stats.unsigned_dropped == 1)


async def test_heartbeat_gate_withholds_heartbeats() -> None:
    link, vehicle = await start_pair(heartbeat_rate_hz=50.0)
    try:
        vehicle.heartbeat()
        await link.wait_vehicle(1.0)
        await settle(lambda: len(vehicle.of_type("HEARTBEAT")) >= 2)
        alive = False
        link.heartbeat_gate = lambda: alive
        await settle(lambda: link.heartbeats_withheld >= 3)
        count = len(vehicle.of_type("HEARTBEAT"))
        await settle(lambda: link.heartbeats_withheld >= 6)
        assert len(vehicle.of_type("HEARTBEAT")) == count  # none while the gate is closed
        alive = True
        await settle(lambda: len(vehicle.of_type("HEARTBEAT")) > count)
    finally:
        await link.close()


async def test_request_message_and_interval(px4: tuple[MavlinkLink, FakeVehicle]) -> None:
    link, vehicle = px4
    await link.request_message(148)  # AUTOPILOT_VERSION
    await link.set_message_interval(32, 50.0)  # LOCAL_POSITION_NED at 50 Hz
    await link.set_message_interval(30, 0.0)  # ATTITUDE off
    sent = vehicle.of_type("COMMAND_LONG")[-3:]
    assert (sent[0].command, sent[0].param1) == (512, 148)
    assert (sent[1].command, sent[1].param1, sent[1].param2) == (511, 32, 20000)
    assert (sent[2].command, sent[2].param1, sent[2].param2) == (511, 30, -1)


async def test_close_fails_a_pending_command_with_link_error(
    px4: tuple[MavlinkLink, FakeVehicle],
) -> None:
    link, vehicle = px4
    vehicle.silent = True
    pending = asyncio.create_task(link.arm())
    await settle(lambda: bool(vehicle.of_type("COMMAND_LONG")))
    await link.close()
    with pytest.raises(LinkError, match="closed while waiting"):
        await pending


async def test_unencodable_values_are_a_clear_error(px4: tuple[MavlinkLink, FakeVehicle]) -> None:
    link, _ = px4
    with pytest.raises(ValueError, match="cannot encode VISION_POSITION_ESTIMATE"):
        link.send_vision_position_estimate(-5, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))  # usec is uint64
    with pytest.raises(ValueError, match="time_boot_ms"):
        link.send_position_target_local_ned(2**33, pos_ned_m=(0.0, 0.0, -1.0))
    assert link.send_position_target_local_ned(1, pos_ned_m=(0.0, 0.0, -1.0))  # still fine after

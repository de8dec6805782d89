"""Fault injection: MAVLink link down / lossy / corrupting / delayed, mocap frozen / dropped, cable change."""

from __future__ import annotations

import asyncio
import dataclasses
import os
import struct
from typing import Any

import numpy as np
import pytest

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mavlink

from sitl_mock.events import EventKind
from sitl_mock.faults import LinkFaults
from sitl_mock.mavlink_client import MavlinkClient
from sitl_mock.mocap_link import MocapLinkConfig
from sitl_mock.modes import Mode
from sitl_mock.vehicle import MockVehicle
from sitl_mock.vehicle_config import VehicleConfig
from tests.sitl_mock.test_natnet import parse_frame

pytestmark = pytest.mark.timeout(60)


async def test_link_down_at_run_time(vehicle: MockVehicle, client: MavlinkClient, fly: Any) -> None:
    await fly.takeoff_to_offboard(vehicle, client, alt_m=1.0)
    vehicle.faults.link_down()
    with pytest.raises(TimeoutError):
        await client.command_long(mavlink.MAV_CMD_REQUEST_MESSAGE, [0], timeout_s=0.1, retries=1)
    heartbeats = client.counts["HEARTBEAT"]
    await fly.stream(vehicle, client, 1.5, pos_ned_m=(0, 0, -1))  # sent, never received
    assert client.counts["HEARTBEAT"] == heartbeats
    assert vehicle.mode == Mode.AUTO_LOITER  # offboard lost although the companion kept sending
    assert vehicle.events.first(EventKind.FAILSAFE, "offboard") is not None
    vehicle.faults.link_down(False)
    assert (await client.command_long(mavlink.MAV_CMD_REQUEST_MESSAGE, [0])).result == 0
    assert [e.tag for e in vehicle.events.of_kind(EventKind.FAULT)] == ["link_down", "link_up"]


async def test_packet_loss_both_directions(vehicle: MockVehicle, client: MavlinkClient, fly: Any) -> None:
    vehicle.faults.set_link(loss_probability=0.5)
    await fly.stream(vehicle, client, 2.0, rate_hz=50.0, pos_ned_m=(0, 0, -1))
    accepted = vehicle.events.counters["setpoint.accepted"]
    assert 25 < accepted < 75  # of 100 sent
    tx = vehicle.events.counters["tx.datagrams"]
    assert vehicle._link_faults.dropped > 0 and tx > 0
    assert 0.3 < client.counts["LOCAL_POSITION_NED"] / 60 < 0.7  # 30 Hz for 2 s, half lost
    vehicle.faults.set_link(loss_probability=0.0)
    await fly.stream(vehicle, client, 0.2, pos_ned_m=(0, 0, -1))
    assert vehicle.events.counters["setpoint.accepted"] == accepted + 10


async def test_corrupted_bytes_are_counted_and_survived(vehicle: MockVehicle, client: MavlinkClient, fly: Any) -> None:
    vehicle.faults.set_link(corrupt_probability=1.0)
    await fly.stream(vehicle, client, 0.5, pos_ned_m=(0, 0, -1))
    assert vehicle.events.counters["setpoint.accepted"] == 0
    assert vehicle.events.counters["rx.garbage"] >= 20
    assert client.counts["garbage"] > 0  # what the vehicle sent was corrupted too
    vehicle.faults.set_link(corrupt_probability=0.0)
    assert (await client.command_long(mavlink.MAV_CMD_REQUEST_MESSAGE, [0])).result == 0


async def test_delay_on_the_simulation_clock(vehicle: MockVehicle, client: MavlinkClient) -> None:
    vehicle.faults.set_link(delay_s=0.2)
    waiter = asyncio.ensure_future(client.wait_message("COMMAND_ACK", timeout_s=5.0))
    await asyncio.sleep(0)
    t_sent = vehicle.sim_time_s
    client.send(mavlink.MAVLink_command_long_message(1, 1, mavlink.MAV_CMD_REQUEST_MESSAGE, 0, 0, 0, 0, 0, 0, 0, 0))
    await vehicle.run_for(0.3)
    assert not waiter.done()  # in: held 0.2 s, out: held 0.2 s more
    await vehicle.run_for(0.15)
    ack = await waiter
    assert ack.result == 0
    command = vehicle.events.first(EventKind.COMMAND)
    assert command is not None and command.t_s - t_sent == pytest.approx(0.2, abs=0.01)
    with pytest.raises(ValueError, match="delay_s"):
        vehicle.faults.set_link(delay_s=-1.0)


def scheduled_config() -> VehicleConfig:
    cfg = VehicleConfig.default()
    faults = dataclasses.replace(
        cfg.faults, link_down_at_s=1.0, link_down_duration_s=1.0, cable_change_at_s=0.5, cable_change_length_m=0.8
    )
    return dataclasses.replace(cfg, faults=faults)


async def test_faults_from_the_vehicle_file(fly: Any) -> None:
    async with MockVehicle.start(fly.options(vehicle=scheduled_config())) as v:
        c = await MavlinkClient.open(v.mavlink_address)
        try:
            c.heartbeat()
            await v.run_for(0.9)
            before = c.counts["LOCAL_POSITION_NED"]
            assert before > 20
            await v.run_for(1.0)  # 0.9 .. 1.9 s: the link is down
            assert c.counts["LOCAL_POSITION_NED"] - before <= 3
            await v.run_for(0.5)
            assert c.counts["LOCAL_POSITION_NED"] - before > 10
            assert v._physics.cable_length_m == pytest.approx(0.8)
            assert v.events.first(EventKind.FAULT, "cable") is not None
        finally:
            c.close()


async def test_link_faults_option_validated(fly: Any) -> None:
    with pytest.raises(ValueError, match="loss_probability"):
        MockVehicle(fly.options(link_faults=LinkFaults(loss_probability=2.0)))


async def test_cable_length_change_at_run_time(vehicle: MockVehicle, client: MavlinkClient, fly: Any) -> None:
    await fly.takeoff_to_offboard(vehicle, client, alt_m=1.5)
    vehicle.faults.set_cable_length(1.0)
    await fly.stream(vehicle, client, 2.0, pos_ned_m=(0, 0, -1.5))
    s = vehicle.ground_truth
    assert np.linalg.norm(s.load_pos_ned_m - s.drone_pos_ned_m) == pytest.approx(1.0, abs=0.02)
    with pytest.raises(ValueError):
        vehicle.faults.set_cable_length(-1.0)
    vehicle.faults.set_load_mass(0.2)
    assert vehicle._physics.load_mass_kg == pytest.approx(0.2)
    assert [e.tag for e in vehicle.events.of_kind(EventKind.FAULT)] == ["cable", "load_mass"]


def _marker_bytes(frame: bytes) -> bytes:
    return frame[8:80]  # frame number excluded; the marker-set section (the drone's markers) follows


async def test_mocap_frozen_and_dropped(fly: Any) -> None:
    options = fly.options(mocap=MocapLinkConfig(command_port=0, data_port_target=None))
    async with MockVehicle.start(options) as v, fly.natnet_frames(v) as frames:
        await v.step(2)
        frames.clear()
        await v.step(10)
        healthy = [f for f in frames if struct.unpack_from("<H", f)[0] == 7]
        assert len(healthy) == 10
        assert len({_marker_bytes(f) for f in healthy}) == 10  # measurement noise

        v.faults.mocap_frozen()
        await v.step(1)
        frames.clear()
        await v.step(10)
        frozen = [f for f in frames if struct.unpack_from("<H", f)[0] == 7]
        assert len(frozen) == 10 and len({_marker_bytes(f) for f in frozen}) == 1
        assert len({struct.unpack_from("<i", f, 4)[0] for f in frozen}) == 10  # fresh frame numbers

        v.faults.mocap_frozen(False)
        v.faults.mocap_dropped()
        frames.clear()
        await v.step(10)
        assert frames == []
        v.faults.mocap_dropped(False)
        await v.step(5)
        assert len(frames) == 5
        # the tracker went on tracking: the first frame after the drop shows the pose
        # latency_s before it (not the last one before the drop, 10 frames older)
        first = parse_frame(frames[0], 4, 1)
        latency_s = v.options.vehicle.mocap.latency_s
        assert first["timestamp"] == pytest.approx(first["frame"] * v.dt_s - latency_s, abs=1e-9)


async def test_a_simulation_error_surfaces_instead_of_hanging(fly: Any) -> None:
    v = await MockVehicle.launch(fly.options())
    v.add_frame_listener(lambda k, s: 1 / 0 if k == 3 else None)
    with pytest.raises(RuntimeError, match="simulation loop failed") as exc:
        await v.step(5)
    assert isinstance(exc.value.__cause__, ZeroDivisionError)
    assert v.events.first(EventKind.FAULT, "simulation_error") is not None
    with pytest.raises(RuntimeError):
        await v.close()

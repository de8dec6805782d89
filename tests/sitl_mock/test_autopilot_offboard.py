"""Offboard as PX4 has it, over pymavlink: the stream rule, setpoint kinds, loss failsafes, geofence."""

from __future__ import annotations

import math
import os
from typing import Any

import numpy as np
import pytest

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mavlink

from sitl_mock.events import EventKind
from sitl_mock.mavlink_client import MavlinkClient
from sitl_mock.modes import Mode
from sitl_mock.vehicle import MockVehicle

pytestmark = pytest.mark.timeout(60)


def pos(v: MockVehicle) -> np.ndarray:
    return np.asarray(v.ground_truth.drone_pos_ned_m)


async def test_offboard_denied_without_stream(vehicle: MockVehicle, client: MavlinkClient) -> None:
    assert (await client.set_mode(6)).result == mavlink.MAV_RESULT_DENIED
    assert "Offboard denied" in client.latest["STATUSTEXT"].text


async def test_offboard_denied_with_a_slow_stream(vehicle: MockVehicle, client: MavlinkClient, fly: Any) -> None:
    await fly.stream(vehicle, client, 3.0, rate_hz=1.0, pos_ned_m=(0, 0, -1))  # 1 Hz < 2 Hz
    client.position_target(0, (0, 0, -1))
    await vehicle.step(1)
    assert (await client.set_mode(6)).result == mavlink.MAV_RESULT_DENIED


async def test_offboard_denied_with_a_stale_stream(vehicle: MockVehicle, client: MavlinkClient, fly: Any) -> None:
    await fly.stream(vehicle, client, 1.0, rate_hz=20.0, pos_ned_m=(0, 0, -1))
    await vehicle.run_for(0.6)
    assert (await client.set_mode(6)).result == mavlink.MAV_RESULT_DENIED


async def test_arming_in_offboard_needs_the_stream(vehicle: MockVehicle, client: MavlinkClient, fly: Any) -> None:
    await fly.stream(vehicle, client, 0.2, pos_ned_m=(0, 0, -1))
    assert (await client.set_mode(6)).result == 0
    await vehicle.run_for(0.6)  # stream stopped, never armed: no failsafe, arming refused
    assert (await client.arm()).result == mavlink.MAV_RESULT_DENIED
    await fly.stream(vehicle, client, 0.2, pos_ned_m=(0, 0, -1))
    assert (await client.arm()).result == 0


async def test_position_setpoint_flown(vehicle: MockVehicle, client: MavlinkClient, fly: Any) -> None:
    await fly.takeoff_to_offboard(vehicle, client, alt_m=1.5)
    np.testing.assert_allclose(pos(vehicle), [0.0, 0.0, -1.5], atol=0.1)
    await fly.stream(vehicle, client, 8.0, pos_ned_m=(1.0, -0.5, -2.0), yaw_rad=0.5)
    np.testing.assert_allclose(pos(vehicle), [1.0, -0.5, -2.0], atol=0.1)
    assert client.latest["ATTITUDE"].yaw == pytest.approx(0.5, abs=0.05)
    assert client.latest["HEARTBEAT"].custom_mode == 6 << 16
    lp = client.latest["LOCAL_POSITION_NED"]
    np.testing.assert_allclose([lp.x, lp.y, lp.z], pos(vehicle), atol=0.05)


async def test_velocity_and_acceleration_setpoints(vehicle: MockVehicle, client: MavlinkClient, fly: Any) -> None:
    await fly.takeoff_to_offboard(vehicle, client, alt_m=1.5)
    await fly.stream(vehicle, client, 3.0, vel_ned_m_s=(0.5, 0.0, 0.0))
    vel = np.asarray(vehicle.ground_truth.drone_vel_ned_m_s)
    assert vel[0] == pytest.approx(0.5, abs=0.1) and abs(vel[2]) < 0.1
    await fly.stream(vehicle, client, 1.0, acc_ned_m_s2=(-0.5, 0.0, 0.0))
    assert vehicle.ground_truth.drone_vel_ned_m_s[0] < 0.3  # decelerating
    assert vehicle.events.counters["setpoint.rejected"] == 0


async def test_attitude_target_tilts_and_lifts(vehicle: MockVehicle, client: MavlinkClient, fly: Any) -> None:
    await fly.takeoff_to_offboard(vehicle, client, alt_m=1.5)
    roll = 0.1
    q = (math.cos(roll / 2), math.sin(roll / 2), 0.0, 0.0)
    hover = vehicle._controller.hover_thrust_nd
    for _ in range(50):  # 1 s at 50 Hz
        client.attitude_target(int(vehicle.sim_time_s * 1000), q, hover / math.cos(roll))
        await vehicle.step(5)
    assert client.latest["ATTITUDE"].roll == pytest.approx(roll, abs=0.02)
    assert vehicle.ground_truth.drone_vel_ned_m_s[1] > 0.3  # rolling right accelerates east
    assert vehicle.mode == Mode.OFFBOARD


async def test_offboard_loss_holds_then_lands(vehicle: MockVehicle, client: MavlinkClient, fly: Any) -> None:
    await fly.takeoff_to_offboard(vehicle, client, alt_m=1.5)
    t_last = vehicle.sim_time_s
    await vehicle.run_for(1.5)
    lost = vehicle.events.first(EventKind.FAILSAFE, "offboard")
    assert lost is not None and lost.t_s - t_last == pytest.approx(1.0, abs=0.05)  # COM_OF_LOSS_T
    assert vehicle.mode == Mode.AUTO_LOITER
    assert any("offboard lost" in m for m in _texts(client, vehicle))
    await vehicle.run_for(1.0)
    assert client.latest["HEARTBEAT"].system_status == mavlink.MAV_STATE_CRITICAL
    await vehicle.run_for(4.0)  # COM_FAIL_ACT_T = 5 s of hold, then COM_OBL_RC_ACT 0 -> land (no RC)
    land = vehicle.events.first(EventKind.MODE, "AUTO_LAND")
    assert land is not None and land.t_s - lost.t_s == pytest.approx(5.0, abs=0.05)
    await vehicle.run_for(5.0)
    assert vehicle.ground_truth.landed and not vehicle.is_armed


def _texts(client: MavlinkClient, vehicle: MockVehicle) -> list[str]:
    return [e.text for e in vehicle.events.of_kind(EventKind.FAILSAFE)] + [client.latest["STATUSTEXT"].text]


@pytest.mark.parametrize("vehicle_params", [{"COM_FAIL_ACT_T": 2.0}])
async def test_offboard_regained_during_the_grace(vehicle: MockVehicle, client: MavlinkClient, fly: Any) -> None:
    await fly.takeoff_to_offboard(vehicle, client, alt_m=1.5)
    await vehicle.run_for(1.5)
    assert vehicle.mode == Mode.AUTO_LOITER
    await fly.stream(vehicle, client, 0.5, pos_ned_m=(0, 0, -1.5))
    assert vehicle.mode == Mode.OFFBOARD and vehicle.autopilot.failsafe is None
    assert vehicle.events.first(EventKind.FAILSAFE, "cleared") is not None


@pytest.mark.parametrize(
    ("vehicle_params", "final_mode", "armed", "terminated"),
    [
        ({"COM_OBL_RC_ACT": 4, "COM_FAIL_ACT_T": 0.0}, Mode.AUTO_LAND, True, False),
        ({"COM_OBL_RC_ACT": 5, "COM_FAIL_ACT_T": 0.0}, Mode.AUTO_LOITER, True, False),
        ({"COM_OBL_RC_ACT": 3, "COM_FAIL_ACT_T": 0.0}, Mode.AUTO_RTL, True, False),
        ({"COM_OBL_RC_ACT": 6, "COM_FAIL_ACT_T": 0.0}, Mode.AUTO_LOITER, False, True),
        ({"COM_OBL_RC_ACT": 7, "COM_FAIL_ACT_T": 0.0}, Mode.AUTO_LOITER, False, False),
        ({"COM_OBL_RC_ACT": 4, "COM_OF_LOSS_T": 0.3, "COM_FAIL_ACT_T": 0.0}, Mode.AUTO_LAND, True, False),
    ],
)
async def test_offboard_loss_actions(
    vehicle: MockVehicle, client: MavlinkClient, fly: Any, final_mode: Mode, armed: bool, terminated: bool
) -> None:
    await fly.takeoff_to_offboard(vehicle, client, alt_m=1.5)
    await fly.stream(vehicle, client, 1.0, pos_ned_m=(1.0, 0.0, -1.5))  # away from home for RTL
    t_last = vehicle.sim_time_s
    await vehicle.run_for(vehicle.params["COM_OF_LOSS_T"] + 0.1)
    assert vehicle.mode == final_mode
    assert vehicle.is_armed == armed and vehicle.autopilot.is_terminated == terminated
    action = [e for e in vehicle.events.of_kind(EventKind.FAILSAFE) if e.tag.startswith("action.")]
    assert len(action) == 1 and action[0].t_s - t_last == pytest.approx(vehicle.params["COM_OF_LOSS_T"], abs=0.05)
    if terminated:
        await vehicle.run_for(1.0)
        assert client.latest["HEARTBEAT"].system_status == mavlink.MAV_STATE_EMERGENCY
        assert (await client.arm()).result == mavlink.MAV_RESULT_DENIED


@pytest.mark.parametrize("vehicle_params", [{"COM_OBL_RC_ACT": 3, "COM_FAIL_ACT_T": 0.0}])
async def test_return_flies_home_and_lands(vehicle: MockVehicle, client: MavlinkClient, fly: Any) -> None:
    await fly.takeoff_to_offboard(vehicle, client, alt_m=1.5)
    await fly.stream(vehicle, client, 3.0, pos_ned_m=(2.0, 1.0, -1.5))
    await vehicle.run_for(12.0)
    assert vehicle.events.first(EventKind.MODE, "AUTO_LAND") is not None
    np.testing.assert_allclose(pos(vehicle)[:2], [0.0, 0.0], atol=0.3)
    assert vehicle.ground_truth.landed and not vehicle.is_armed


@pytest.mark.parametrize(
    ("vehicle_params", "final_mode"),
    [
        ({"GF_ACTION": 2, "GF_BOX_N_MAX": 1.0}, Mode.AUTO_LOITER),
        ({"GF_ACTION": 5, "GF_BOX_N_MAX": 1.0}, Mode.AUTO_LAND),
        ({"GF_ACTION": 1, "GF_BOX_N_MAX": 1.0}, Mode.OFFBOARD),
        ({"GF_ACTION": 2, "GF_MAX_VER_DIST": 1.0}, Mode.AUTO_LOITER),
    ],
)
async def test_geofence(vehicle: MockVehicle, client: MavlinkClient, fly: Any, final_mode: Mode) -> None:
    await fly.takeoff_to_offboard(vehicle, client, alt_m=0.8)
    await fly.stream(vehicle, client, 4.0, pos_ned_m=(2.0, 0.0, -1.5))
    breach = vehicle.events.of_kind(EventKind.GEOFENCE)
    assert len(breach) == 1
    assert vehicle.mode == final_mode
    assert "Geofence" in " ".join(e.text for e in breach)
    if final_mode == Mode.AUTO_LOITER:  # the hold stops inside the fence
        n_max, up_max = vehicle.params["GF_BOX_N_MAX"], vehicle.params["GF_MAX_VER_DIST"]
        assert pos(vehicle)[0] < n_max and -pos(vehicle)[2] < up_max


async def test_rejected_setpoints_are_counted(vehicle: MockVehicle, client: MavlinkClient) -> None:
    client.send(mavlink.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, mavlink.MAV_FRAME_BODY_NED, 2552, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0
    ))
    client.send(mavlink.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, mavlink.MAV_FRAME_LOCAL_NED, 2552, math.nan, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0
    ))
    client.attitude_target(0, (2.0, 0.0, 0.0, 0.0), 0.5)
    await vehicle.step(2)
    assert vehicle.events.counters["setpoint.rejected"] == 3
    assert vehicle.autopilot.setpoints.count == 0


@pytest.mark.parametrize("vehicle_params", [{"SYS_HAS_GPS": 0}])
async def test_vision_loss_without_gps_lands(vehicle: MockVehicle, client: MavlinkClient) -> None:
    async def fly(seconds: float, with_vision: bool) -> None:
        for _ in range(round(seconds * 50)):  # 50 Hz setpoints and vision
            t_ms = int(vehicle.sim_time_s * 1000)
            if with_vision:
                p = vehicle.ground_truth.drone_pos_ned_m
                client.send(mavlink.MAVLink_vision_position_estimate_message(t_ms * 1000, *p, 0.0, 0.0, 0.0))
            client.position_target(t_ms, (0.0, 0.0, -1.0))
            await vehicle.step(5)

    await fly(1.2, with_vision=True)
    assert (await client.set_mode(6)).result == 0
    assert (await client.arm()).result == 0
    await fly(3.0, with_vision=True)
    assert vehicle.mode == Mode.OFFBOARD and not vehicle.ground_truth.landed
    t_lost = vehicle.sim_time_s
    await fly(1.0, with_vision=False)
    fs = vehicle.events.first(EventKind.FAILSAFE, "position")
    assert fs is not None and fs.t_s - t_lost == pytest.approx(0.5, abs=0.05)
    assert vehicle.mode == Mode.AUTO_LAND

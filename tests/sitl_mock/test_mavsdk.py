"""MAVSDK (version 4, an independent MAVLink implementation) flies the mock through its own calls.

Connects over ``udpin://`` as to PX4 SITL (the vehicle sends to MAVSDK's port),
arms, takes off, starts offboard with a position setpoint, flies it, lands, and
reads the vehicle's state back through MAVSDK's telemetry. Real-time clock.
"""

from __future__ import annotations

import asyncio
import socket
from collections.abc import Awaitable, Callable

import numpy as np
import pytest
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.offboard import OffboardAsync, PositionNedYaw
from mavsdk.asyncio.plugins.telemetry import FlightMode, TelemetryAsync

from sitl_mock.clock import ClockConfig, ClockMode
from sitl_mock.events import EventKind
from sitl_mock.mavlink_io import MavlinkConfig
from sitl_mock.mocap_link import MocapLinkConfig
from sitl_mock.modes import Mode
from sitl_mock.vehicle import MockVehicle, VehicleOptions

pytestmark = pytest.mark.timeout(120)


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


async def until(check: Callable[[], Awaitable[bool]], timeout_s: float, period_s: float = 0.05) -> None:
    async with asyncio.timeout(timeout_s):
        while not await check():
            await asyncio.sleep(period_s)


async def test_mavsdk_arms_takes_off_flies_offboard_and_lands() -> None:
    mavsdk_port = free_udp_port()
    options = VehicleOptions(
        mavlink=MavlinkConfig(bind_port=0, target_port=mavsdk_port),
        mocap=MocapLinkConfig(enabled=False),
        clock=ClockConfig(mode=ClockMode.REALTIME, speed_factor=2.0),
    )
    async with MockVehicle.start(options) as v, Mavsdk(
        Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    ) as m:
        await m.add_any_connection(f"udpin://127.0.0.1:{mavsdk_port}")
        system = await m.first_autopilot(timeout_s=10)
        assert system is not None
        action, offboard, telemetry = ActionAsync(system), OffboardAsync(system), TelemetryAsync(system)

        async def health_ok() -> bool:
            h = await telemetry.health()
            return bool(h.is_local_position_ok and h.is_home_position_ok and h.is_armable)

        await until(health_ok, 10.0)
        await action.set_takeoff_altitude(1.5)
        assert v.params["MIS_TAKEOFF_ALT"] == pytest.approx(1.5)
        await action.arm()
        assert v.is_armed

        async def armed() -> bool:
            return bool(await telemetry.armed())

        await until(armed, 5.0)  # MAVSDK reads it from the next HEARTBEAT
        await action.takeoff()

        async def at_altitude() -> bool:
            return v.mode == Mode.AUTO_LOITER and abs(v.ground_truth.drone_pos_ned_m[2] + 1.5) < 0.15

        await until(at_altitude, 15.0)
        assert await telemetry.in_air()

        await offboard.set_position_ned(PositionNedYaw(0.0, 0.0, -1.5, 0.0))
        await offboard.start()
        await offboard.set_position_ned(PositionNedYaw(1.0, 0.5, -1.8, 30.0))

        async def arrived() -> bool:
            return bool(np.linalg.norm(v.ground_truth.drone_pos_ned_m - [1.0, 0.5, -1.8]) < 0.15)

        await until(arrived, 20.0)
        assert await telemetry.flight_mode() == FlightMode.OFFBOARD
        pv = await telemetry.position_velocity_ned()
        np.testing.assert_allclose([pv.position.north_m, pv.position.east_m, pv.position.down_m],
                                   [1.0, 0.5, -1.8], atol=0.2)
        heading = await telemetry.heading()
        assert heading.heading_deg == pytest.approx(30.0, abs=3.0)

        await action.land()

        async def landed_and_disarmed() -> bool:
            return not v.is_armed and not await telemetry.armed()

        await until(landed_and_disarmed, 25.0)
        assert not await telemetry.in_air()
        modes = [e.tag for e in v.events.of_kind(EventKind.MODE)]
        assert modes == ["AUTO_TAKEOFF", "AUTO_LOITER", "OFFBOARD", "AUTO_LAND"]
        np.testing.assert_allclose(v.ground_truth.drone_pos_ned_m[:2], [1.0, 0.5], atol=0.2)
        assert v.events.first(EventKind.FAILSAFE) is None


async def test_mavsdk_parameters_and_vision() -> None:
    """MAVSDK's param plugin (PX4 bytewise INT32) and mocap plugin against the mock's EKF2 input."""
    from mavsdk.asyncio.plugins.mocap import (
        AngleBody,
        Covariance,
        MocapAsync,
        PositionBody,
        VisionPositionEstimate,
    )
    from mavsdk.asyncio.plugins.param import ParamAsync

    mavsdk_port = free_udp_port()
    options = VehicleOptions(
        mavlink=MavlinkConfig(bind_port=0, target_port=mavsdk_port),
        mocap=MocapLinkConfig(enabled=False),
        clock=ClockConfig(mode=ClockMode.REALTIME, speed_factor=1.0),
        params={"SYS_HAS_GPS": 0},
    )
    async with MockVehicle.start(options) as v, Mavsdk(
        Configuration.create_with_component_type(ComponentType.COMPANION_COMPUTER)
    ) as m:
        await m.add_any_connection(f"udpin://127.0.0.1:{mavsdk_port}")
        system = await m.first_autopilot(timeout_s=10)
        assert system is not None
        param, mocap, action = ParamAsync(system), MocapAsync(system), ActionAsync(system)
        assert await param.get_param_int("COM_OBL_RC_ACT") == 0
        await param.set_param_int("COM_OBL_RC_ACT", 4)
        assert v.params["COM_OBL_RC_ACT"] == 4
        assert await param.get_param_float("COM_OF_LOSS_T") == pytest.approx(1.0)
        nan_cov = Covariance([float("nan")])

        async def vision_stream() -> None:  # about 40 Hz, as a companion forwards mocap
            while True:
                await mocap.set_vision_position_estimate(VisionPositionEstimate(
                    int(v.sim_time_s * 1e6), PositionBody(0.0, 0.0, 0.0), AngleBody(0.0, 0.0, 0.0), nan_cov, 0,
                ))
                await asyncio.sleep(0.025)

        streamer = asyncio.create_task(vision_stream())
        try:
            assert await v.wait_until(lambda v: v.autopilot.vision_ok(v.sim_time_s), 10.0)
            await action.arm()
            assert v.is_armed
        finally:
            streamer.cancel()
        assert v.events.counters["vision.accepted"] >= 20

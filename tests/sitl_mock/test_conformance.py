"""The conformance helper against the mock (real-time clock) and against nobody."""

from __future__ import annotations

import socket

import pytest

from sitl_mock.clock import ClockConfig, ClockMode
from sitl_mock.conformance import check_vehicle
from sitl_mock.mavlink_io import MavlinkConfig
from sitl_mock.mocap_link import MocapLinkConfig
from sitl_mock.vehicle import MockVehicle, VehicleOptions

pytestmark = pytest.mark.timeout(60)


async def test_mock_passes_conformance() -> None:
    options = VehicleOptions(
        mavlink=MavlinkConfig(bind_port=0, target_port=None),
        mocap=MocapLinkConfig(enabled=False),
        clock=ClockConfig(mode=ClockMode.REALTIME, speed_factor=2.0),
    )
    async with MockVehicle.start(options) as v:
        report = await check_vehicle(v.mavlink_address, heartbeat_window_s=2.0, allow_arming=True)
    assert report.passed, report.format()
    by_name = {c.name: c for c in report.checks}
    assert set(by_name) == {"heartbeat", "command_ack", "capabilities", "offboard_loss_failsafe"}
    assert 1.0 <= by_name["heartbeat"].measured["rate_hz"] <= 3.0  # 1 Hz of simulation time at 2x
    assert by_name["command_ack"].measured["unknown_command"] == 3
    # vehicle time from the last setpoint stamped by the vehicle to leaving OFFBOARD; the check
    # itself allows 0.1 s of stamping slack below COM_OF_LOSS_T
    assert 0.9 <= by_name["offboard_loss_failsafe"].measured["delay_s"] <= 2.5
    assert report.to_dict()["passed"] is True


async def test_nobody_fails_conformance() -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        silent = ("127.0.0.1", int(s.getsockname()[1]))
        report = await check_vehicle(silent, heartbeat_window_s=0.5)
    assert not report.passed
    assert report.checks[0].name == "heartbeat" and "no HEARTBEAT" in report.checks[0].detail

"""Malformed and hostile MAVLink input never raises in the vehicle's handlers (hypothesis)."""

from __future__ import annotations

import os

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mavlink

from sitl_mock.clock import ClockConfig, ClockMode
from sitl_mock.events import EventLog
from sitl_mock.faults import LinkFaultInjector
from sitl_mock.mavlink_io import MavlinkConfig, MavlinkEndpoint
from sitl_mock.mocap_link import MocapLinkConfig
from sitl_mock.params import PARAM_SPECS
from sitl_mock.vehicle import MockVehicle, VehicleOptions

ADDR = ("127.0.0.1", 9)
floats = st.floats(allow_nan=True, allow_infinity=True, width=32)
commands = st.sampled_from([20, 21, 22, 176, 185, 400, 410, 510, 511, 512, 519, 520, 0, 65535])
names = st.sampled_from([s.name for s in PARAM_SPECS] + ["", "X" * 16, "NOPE"])


@pytest.fixture(scope="module")
def offline_vehicle() -> MockVehicle:
    """A vehicle that is built but not started: its handlers run without sockets."""
    return MockVehicle(VehicleOptions(
        mavlink=MavlinkConfig(bind_port=0, target_port=None),
        mocap=MocapLinkConfig(enabled=False),
        clock=ClockConfig(mode=ClockMode.STEPPED),
    ))


def _deliver(v: MockVehicle, msg: object) -> None:
    v.server.handle(msg, ADDR)  # raises if a handler is not robust


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(command=commands, params=st.lists(floats, min_size=7, max_size=7))
def test_commands(offline_vehicle: MockVehicle, command: int, params: list[float]) -> None:
    _deliver(offline_vehicle, mavlink.MAVLink_command_long_message(1, 1, command, 0, *params))
    _deliver(offline_vehicle, mavlink.MAVLink_command_int_message(
        1, 1, 0, command, 0, 0, *params[:4], 2**31 - 1, -(2**31), params[6]))


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(name=names, value=floats, ptype=st.integers(0, 12), index=st.integers(-2, 80))
def test_params(offline_vehicle: MockVehicle, name: str, value: float, ptype: int, index: int) -> None:
    _deliver(offline_vehicle, mavlink.MAVLink_param_set_message(1, 1, name.encode(), value, ptype))
    _deliver(offline_vehicle, mavlink.MAVLink_param_request_read_message(1, 1, name.encode(), index))
    for spec in PARAM_SPECS:
        v = offline_vehicle.params[spec.name]
        assert spec.min_value <= v <= spec.max_value  # nothing out of range ever stored


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(values=st.lists(floats, min_size=15, max_size=15), mask=st.integers(0, 65535), frame=st.integers(0, 255))
def test_setpoints_and_vision(offline_vehicle: MockVehicle, values: list[float], mask: int, frame: int) -> None:
    v = values
    _deliver(offline_vehicle, mavlink.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, frame, mask, *v[:11]))
    _deliver(offline_vehicle, mavlink.MAVLink_set_attitude_target_message(0, 1, 1, mask & 255, v[:4], *v[4:8]))
    _deliver(offline_vehicle, mavlink.MAVLink_vision_position_estimate_message(0, *v[:6]))
    nan21 = [float("nan")] * 21
    _deliver(offline_vehicle, mavlink.MAVLink_odometry_message(
        0, frame, 0, *v[:3], v[3:7], *v[7:13], nan21, nan21))
    _deliver(offline_vehicle, mavlink.MAVLink_timesync_message(0, 0))


@settings(max_examples=100, deadline=None)
@given(data=st.binary(min_size=0, max_size=300))
def test_garbage_bytes(data: bytes) -> None:
    log = EventLog()
    delivered: list[object] = []
    endpoint = MavlinkEndpoint(
        MavlinkConfig(bind_port=0, target_port=None), lambda m, a: delivered.append(m), log,
        LinkFaultInjector(np.random.default_rng(0)), lambda: 0.0,
    )
    endpoint.datagram_received(data, ADDR)
    endpoint.datagram_received(b"\xfd" + data, ADDR)  # a MAVLink 2 start byte, then anything
    assert log.counters["rx.datagrams"] == 2 and log.counters["rx.handler_error"] == 0
    assert log.counters["rx.messages"] == len(delivered)

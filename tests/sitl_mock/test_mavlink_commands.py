"""pymavlink over real UDP against the mock: identity, commands and ACKs, parameters, time, garbage."""

from __future__ import annotations

import math
import os
from typing import Any

import pytest

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mavlink

from sitl_mock.events import EventKind
from sitl_mock.mavlink_client import MavlinkClient, decode_param
from sitl_mock.mavlink_io import MavlinkConfig
from sitl_mock.params import PARAM_SPECS
from sitl_mock.vehicle import MockVehicle

pytestmark = pytest.mark.timeout(60)


async def test_heartbeat_identifies_a_px4_quadrotor(vehicle: MockVehicle, client: MavlinkClient) -> None:
    await vehicle.run_for(3.0)
    hb = client.latest["HEARTBEAT"]
    assert client.counts["HEARTBEAT"] == 3  # 1 Hz in simulation time: t = 1, 2, 3 s
    assert hb.get_srcSystem() == 1 and hb.get_srcComponent() == 1
    assert hb.type == mavlink.MAV_TYPE_QUADROTOR and hb.autopilot == mavlink.MAV_AUTOPILOT_PX4
    assert hb.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert not hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    assert hb.custom_mode == (4 << 16) | (3 << 24)  # AUTO.LOITER (Hold)
    assert hb.system_status == mavlink.MAV_STATE_STANDBY
    assert hb.get_header().mlen and hb.get_msgbuf()[0] == 0xFD  # MAVLink 2


async def test_armed_heartbeat_is_honest(vehicle: MockVehicle, client: MavlinkClient) -> None:
    assert (await client.arm()).result == mavlink.MAV_RESULT_ACCEPTED
    await vehicle.run_for(1.0)
    hb = client.latest["HEARTBEAT"]
    assert hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    assert hb.system_status == mavlink.MAV_STATE_ACTIVE


async def test_autopilot_version_and_protocol_version(vehicle: MockVehicle, client: MavlinkClient) -> None:
    ack = await client.command_long(mavlink.MAV_CMD_REQUEST_MESSAGE, [mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION])
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED
    av = client.latest.get("AUTOPILOT_VERSION") or await client.wait_message("AUTOPILOT_VERSION")
    for cap in (
        mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2,
        mavlink.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED,
        mavlink.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET,
        mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT,
        mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT,
        mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT,
    ):
        assert av.capabilities & cap
    assert av.flight_sw_version >> 24 == 1
    ack = await client.command_long(mavlink.MAV_CMD_REQUEST_PROTOCOL_VERSION, [1.0])
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED
    pv = client.latest.get("PROTOCOL_VERSION") or await client.wait_message("PROTOCOL_VERSION")
    assert (pv.version, pv.min_version, pv.max_version) == (200, 100, 200)


async def test_ack_echoes_command_and_sender(vehicle: MockVehicle) -> None:
    c = await MavlinkClient.open(vehicle.mavlink_address, system_id=42, component_id=191)
    try:
        ack = await c.command_long(mavlink.MAV_CMD_REQUEST_MESSAGE, [mavlink.MAVLINK_MSG_ID_HOME_POSITION])
        assert (ack.command, ack.target_system, ack.target_component) == (
            mavlink.MAV_CMD_REQUEST_MESSAGE, 42, 191,
        )
        home = c.latest.get("HOME_POSITION") or await c.wait_message("HOME_POSITION")
        assert home.latitude == pytest.approx(47.397742e7, abs=2)
    finally:
        c.close()


@pytest.mark.parametrize("command", [mavlink.MAV_CMD_DO_SET_SERVO, mavlink.MAV_CMD_NAV_WAYPOINT, 31999])
async def test_unknown_commands_unsupported(vehicle: MockVehicle, client: MavlinkClient, command: int) -> None:
    assert (await client.command_long(command)).result == mavlink.MAV_RESULT_UNSUPPORTED
    assert (await client.command_int(command)).result == mavlink.MAV_RESULT_UNSUPPORTED


async def test_command_int_takeoff_and_land(vehicle: MockVehicle, client: MavlinkClient) -> None:
    assert (await client.command_int(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, [1.0])).result == 0
    ack = await client.command_int(mavlink.MAV_CMD_NAV_TAKEOFF, [0, 0, 0, math.nan], z=488.0 + 1.2)
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED
    await vehicle.run_for(3.0)
    assert vehicle.mode.name == "AUTO_LOITER"
    assert vehicle.ground_truth.drone_pos_ned_m[2] == pytest.approx(-1.2, abs=0.15)
    assert (await client.command_int(mavlink.MAV_CMD_NAV_LAND)).result == 0
    await vehicle.run_for(5.0)
    assert vehicle.ground_truth.landed and not vehicle.is_armed  # COM_DISARM_LAND


async def test_takeoff_default_altitude_and_extended_sys_state(vehicle: MockVehicle, client: MavlinkClient) -> None:
    assert (await client.command_long(mavlink.MAV_CMD_NAV_TAKEOFF, [math.nan] * 7)).result == 2  # disarmed
    assert (await client.arm()).result == 0
    assert (await client.command_long(mavlink.MAV_CMD_NAV_TAKEOFF, [math.nan] * 7)).result == 0
    await vehicle.run_for(1.0)
    assert client.latest["HEARTBEAT"].custom_mode == (4 << 16) | (2 << 24)
    await vehicle.run_for(2.5)
    assert vehicle.ground_truth.drone_pos_ned_m[2] == pytest.approx(-2.5, abs=0.15)  # MIS_TAKEOFF_ALT
    assert client.latest["EXTENDED_SYS_STATE"].landed_state == mavlink.MAV_LANDED_STATE_IN_AIR
    assert client.latest["GLOBAL_POSITION_INT"].relative_alt == pytest.approx(2500, abs=150)


async def test_arming_rules(vehicle: MockVehicle, client: MavlinkClient) -> None:
    assert (await client.set_mode(4, 6)).result == 0  # AUTO.LAND
    ack = await client.arm()
    assert ack.result == mavlink.MAV_RESULT_DENIED
    text = client.latest.get("STATUSTEXT")
    assert text is not None and "Arming denied" in text.text
    assert (await client.arm(force=True)).result == 0  # 21196 bypasses the checks
    assert (await client.disarm()).result == 0


async def test_disarm_in_air_needs_force(vehicle: MockVehicle, client: MavlinkClient) -> None:
    assert (await client.arm()).result == 0
    assert (await client.command_long(mavlink.MAV_CMD_NAV_TAKEOFF, [math.nan] * 7)).result == 0
    await vehicle.run_for(2.0)
    assert (await client.disarm()).result == mavlink.MAV_RESULT_DENIED
    assert (await client.disarm(force=True)).result == 0
    assert not vehicle.is_armed


@pytest.mark.parametrize("vehicle_params", [{"SYS_HAS_GPS": 0}])
async def test_arming_needs_external_vision_without_gps(vehicle: MockVehicle, client: MavlinkClient) -> None:
    ack = await client.arm()
    assert ack.result == mavlink.MAV_RESULT_DENIED
    assert "vision" in client.latest["STATUSTEXT"].text
    for _ in range(30):  # 30 Hz vision, as EKF2 takes it
        t_us = int(vehicle.sim_time_s * 1e6)
        client.send(mavlink.MAVLink_vision_position_estimate_message(t_us, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
        await vehicle.step(8)
    assert vehicle.autopilot.vision.rate_hz(vehicle.sim_time_s) >= 25
    assert vehicle.events.counters["vision.accepted"] == 30
    assert (await client.arm()).result == mavlink.MAV_RESULT_ACCEPTED


async def test_odometry_vision_counted_and_bad_frames_rejected(vehicle: MockVehicle, client: MavlinkClient) -> None:
    nan21 = [math.nan] * 21
    for frame in (mavlink.MAV_FRAME_LOCAL_FRD, mavlink.MAV_FRAME_BODY_FRD):
        client.send(mavlink.MAVLink_odometry_message(
            0, frame, mavlink.MAV_FRAME_BODY_FRD, 1.0, 2.0, -0.5, [1, 0, 0, 0], 0, 0, 0, 0, 0, 0, nan21, nan21,
        ))
    await vehicle.step(2)
    assert vehicle.events.counters["vision.accepted"] == 1
    assert vehicle.events.counters["vision.rejected"] == 1
    assert vehicle.server.vision_pos_ned_m == (1.0, 2.0, -0.5)


async def test_set_mode_rules(vehicle: MockVehicle, client: MavlinkClient) -> None:
    assert (await client.set_mode(3)).result == 0  # POSCTL
    await vehicle.run_for(1.0)
    assert client.latest["HEARTBEAT"].custom_mode == 3 << 16
    assert (await client.set_mode(1)).result == mavlink.MAV_RESULT_DENIED  # MANUAL needs an RC
    assert (await client.set_mode(5)).result == mavlink.MAV_RESULT_UNSUPPORTED  # ACRO
    assert (await client.set_mode(6)).result == mavlink.MAV_RESULT_DENIED  # OFFBOARD, no stream
    ack = await client.command_long(mavlink.MAV_CMD_DO_SET_MODE, [0, 6, 0])  # no custom-mode flag
    assert ack.result == mavlink.MAV_RESULT_DENIED
    assert (await client.set_mode(4, 2)).result == mavlink.MAV_RESULT_DENIED  # takeoff, disarmed
    modes = [e.tag for e in vehicle.events.of_kind(EventKind.MODE)]
    assert modes == ["POSCTL"]


async def test_message_interval(vehicle: MockVehicle, client: MavlinkClient) -> None:
    odo = mavlink.MAVLINK_MSG_ID_ODOMETRY
    assert (await client.command_long(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, [odo, 20_000])).result == 0
    start = client.counts["ODOMETRY"]
    await vehicle.run_for(1.0)
    assert client.counts["ODOMETRY"] - start == pytest.approx(50, abs=1)
    ack = await client.command_long(mavlink.MAV_CMD_GET_MESSAGE_INTERVAL, [odo])
    assert ack.result == 0
    mi = client.latest.get("MESSAGE_INTERVAL") or await client.wait_message("MESSAGE_INTERVAL")
    assert (mi.message_id, mi.interval_us) == (odo, 20_000)
    assert (await client.command_long(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, [odo, -1])).result == 0
    start = client.counts["ODOMETRY"]
    await vehicle.run_for(0.5)
    assert client.counts["ODOMETRY"] == start
    bad = await client.command_long(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, [mavlink.MAVLINK_MSG_ID_RAW_IMU, 1000])
    assert bad.result == mavlink.MAV_RESULT_DENIED


async def test_request_message_streams_and_unknown(vehicle: MockVehicle, client: MavlinkClient) -> None:
    for msg_id, kind in (
        (mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, "EXTENDED_SYS_STATE"),
        (mavlink.MAVLINK_MSG_ID_SYS_STATUS, "SYS_STATUS"),
        (mavlink.MAVLINK_MSG_ID_SYSTEM_TIME, "SYSTEM_TIME"),
    ):
        before = client.counts[kind]
        assert (await client.command_long(mavlink.MAV_CMD_REQUEST_MESSAGE, [msg_id])).result == 0
        if client.counts[kind] == before:
            await client.wait_message(kind)
    assert (await client.command_long(mavlink.MAV_CMD_REQUEST_MESSAGE, [12345])).result == mavlink.MAV_RESULT_DENIED
    assert client.latest["SYS_STATUS"].onboard_control_sensors_health & mavlink.MAV_SYS_STATUS_PREARM_CHECK


async def test_telemetry_content(vehicle: MockVehicle, client: MavlinkClient) -> None:
    await vehicle.run_for(2.0)
    for kind in ("ATTITUDE", "ATTITUDE_QUATERNION", "LOCAL_POSITION_NED", "ODOMETRY", "SYS_STATUS",
                 "EXTENDED_SYS_STATE", "HOME_POSITION", "GLOBAL_POSITION_INT", "SYSTEM_TIME"):
        assert kind in client.latest, kind
    assert client.latest["EXTENDED_SYS_STATE"].landed_state == mavlink.MAV_LANDED_STATE_ON_GROUND
    st = client.latest["SYSTEM_TIME"]
    assert st.time_boot_ms <= 2000 and st.time_unix_usec > 1_700_000_000_000_000
    q = client.latest["ATTITUDE_QUATERNION"]
    assert (q.q1, q.q2, q.q3, q.q4) == pytest.approx((1.0, 0.0, 0.0, 0.0), abs=1e-6)


async def test_timesync_reply_on_sim_clock(vehicle: MockVehicle, client: MavlinkClient) -> None:
    await vehicle.run_for(0.5)
    client.send(mavlink.MAVLink_timesync_message(0, 123456789))
    reply = await client.wait_message("TIMESYNC", lambda m: m.ts1 == 123456789)
    assert reply.tc1 == pytest.approx(vehicle.sim_time_s * 1e9, abs=1e7)


async def test_parameter_protocol(vehicle: MockVehicle, client: MavlinkClient) -> None:
    received: dict[str, tuple[float, int, int]] = {}

    def grab(m: object) -> None:
        if m.get_type() == "PARAM_VALUE":  # type: ignore[attr-defined]
            name = m.param_id.split("\x00")[0] if isinstance(m.param_id, str) else m.param_id.decode()  # type: ignore[attr-defined]
            received[name] = (m.param_value, m.param_type, m.param_count)  # type: ignore[attr-defined]

    client.on_message = grab
    client.send(mavlink.MAVLink_param_request_list_message(1, 1))
    await vehicle.step(2)
    assert set(received) == {s.name for s in PARAM_SPECS}
    assert all(count == len(PARAM_SPECS) for _, _, count in received.values())
    value, ptype, _ = received["COM_OBL_RC_ACT"]
    assert ptype == mavlink.MAV_PARAM_TYPE_INT32 and decode_param(value, ptype) == 0
    assert received["COM_OF_LOSS_T"][0] == pytest.approx(1.0)
    assert received["SIM_SLUP_LINELEN"][0] == pytest.approx(0.5)
    assert received["SIM_SLUP_WEIGHT"][0] == pytest.approx(0.062)
    for name in ("MPC_XY_P", "MPC_Z_P", "MPC_XY_VEL_P_ACC", "GF_ACTION", "EKF2_EV_CTRL", "MIS_TAKEOFF_ALT",
                 "GF_BOX_N_MAX", "GF_MAX_VER_DIST"):
        assert name in received

    pv = await client.param_set("COM_OBL_RC_ACT", 4, mavlink.MAV_PARAM_TYPE_INT32)
    assert decode_param(pv.param_value, pv.param_type) == 4
    assert vehicle.params["COM_OBL_RC_ACT"] == 4
    pv = await client.param_read("COM_OF_LOSS_T")
    assert pv.param_value == pytest.approx(1.0)


@pytest.mark.parametrize(
    ("name", "value", "ptype"),
    [
        ("COM_OBL_RC_ACT", 9, mavlink.MAV_PARAM_TYPE_INT32),  # out of range
        ("COM_OBL_RC_ACT", 4.0, mavlink.MAV_PARAM_TYPE_REAL32),  # wrong type
        ("COM_OF_LOSS_T", math.nan, mavlink.MAV_PARAM_TYPE_REAL32),
        ("MPC_XY_P", -3.0, mavlink.MAV_PARAM_TYPE_REAL32),
    ],
)
async def test_bad_param_sets_rejected(
    vehicle: MockVehicle, client: MavlinkClient, name: str, value: float, ptype: int
) -> None:
    before = vehicle.params[name]
    pv = await client.param_set(name, value, ptype)
    assert vehicle.params[name] == before
    spec_type = next(s.param_type for s in PARAM_SPECS if s.name == name)
    assert decode_param(pv.param_value, pv.param_type) == pytest.approx(before) and pv.param_type == spec_type
    assert vehicle.events.counters["param.rejected"] == 1


async def test_unknown_param_read_is_ignored(vehicle: MockVehicle, client: MavlinkClient) -> None:
    with pytest.raises(TimeoutError):
        await client.param_read("NOT_A_PARAM", timeout_s=0.2)
    assert vehicle.events.counters["param.unknown_name"] == 1


async def test_gain_param_reaches_the_controller(vehicle: MockVehicle, client: MavlinkClient) -> None:
    await client.param_set("MPC_XY_P", 1.5, mavlink.MAV_PARAM_TYPE_REAL32)
    assert vehicle._controller.gains.xy_p == 1.5
    await client.param_set("SIM_SLUP_LINELEN", 0.8, mavlink.MAV_PARAM_TYPE_REAL32)
    assert vehicle._physics.cable_length_m == pytest.approx(0.8)
    await client.param_set("SIM_SLUP_WEIGHT", 0.1, mavlink.MAV_PARAM_TYPE_REAL32)
    assert vehicle._physics.load_mass_kg == pytest.approx(0.1)


async def test_garbage_is_counted_and_survived(vehicle: MockVehicle, client: MavlinkClient, fly: Any) -> None:
    client.send_raw(b"\x00\x01 definitely not mavlink \xfd\xfd\xfe" * 10)
    client.send_raw(bytes(range(256)))
    good = mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(client.mav)
    client.send_raw(good[:-3] + b"\x00\x00\x00")  # bad CRC
    await vehicle.step(3)
    assert vehicle.events.counters["rx.garbage"] > 0
    assert (await client.command_long(mavlink.MAV_CMD_REQUEST_MESSAGE, [0])).result == 0
    await fly.stream(vehicle, client, 0.2, pos_ned_m=(0, 0, -1))
    assert vehicle.events.counters["setpoint.accepted"] == 10


async def test_messages_for_other_systems_are_ignored(vehicle: MockVehicle, client: MavlinkClient) -> None:
    client.target_system = 7
    with pytest.raises(TimeoutError):
        await client.command_long(mavlink.MAV_CMD_REQUEST_MESSAGE, [0], timeout_s=0.1, retries=1)
    assert vehicle.events.counters["rx.not_for_me"] == 1


@pytest.mark.parametrize("vehicle_params", [{"SYS_HAS_GPS": 0}])
async def test_prearm_health_reflects_missing_vision(vehicle: MockVehicle, client: MavlinkClient) -> None:
    await vehicle.run_for(1.0)
    status = client.latest["SYS_STATUS"]
    assert not status.onboard_control_sensors_health & mavlink.MAV_SYS_STATUS_PREARM_CHECK
    assert not status.onboard_control_sensors_present & mavlink.MAV_SYS_STATUS_SENSOR_GPS


async def test_signing_required(fly: Any) -> None:
    key = bytes(range(32))
    options = fly.options(mavlink=MavlinkConfig(bind_port=0, target_port=None, signing_key=key))
    async with MockVehicle.start(options) as v:
        unsigned = await MavlinkClient.open(v.mavlink_address)
        signed = await MavlinkClient.open(v.mavlink_address, signing_key=key, signing_timestamp=1000)
        try:
            with pytest.raises(TimeoutError):
                await unsigned.command_long(mavlink.MAV_CMD_REQUEST_MESSAGE, [0], timeout_s=0.1, retries=1)
            assert v.events.counters["rx.bad_signature"] == 1
            ack = await signed.command_long(mavlink.MAV_CMD_REQUEST_MESSAGE, [0])
            assert ack.result == 0
            assert ack.get_msgbuf()[2] & mavlink.MAVLINK_IFLAG_SIGNED  # the vehicle signs its frames
        finally:
            unsigned.close()
            signed.close()


async def test_missions_empty_and_uploads_refused(vehicle: MockVehicle, client: MavlinkClient) -> None:
    client.send(mavlink.MAVLink_mission_request_list_message(1, 1, 0))
    count = await client.wait_message("MISSION_COUNT")
    assert count.count == 0 and count.target_system == 255
    client.send(mavlink.MAVLink_mission_count_message(1, 1, 3, 0))
    ack = await client.wait_message("MISSION_ACK")
    assert ack.type == mavlink.MAV_MISSION_UNSUPPORTED

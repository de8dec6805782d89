"""The vehicle's MAVLink services: commands, parameters, setpoints, vision, time, telemetry.

This module owns the meaning of the messages the mock vehicle receives and
the streams it sends, between :class:`~sitl_mock.mavlink_io.MavlinkEndpoint`
(bytes) and :class:`~sitl_mock.autopilot.Autopilot` (rules):

* COMMAND_LONG and COMMAND_INT -> COMMAND_ACK echoing the command and the
  sender's ids: COMPONENT_ARM_DISARM (forced with 21196), DO_SET_MODE (PX4
  custom modes), NAV_TAKEOFF, NAV_LAND, NAV_RETURN_TO_LAUNCH,
  DO_FLIGHTTERMINATION, REQUEST_MESSAGE, SET_MESSAGE_INTERVAL,
  GET_MESSAGE_INTERVAL, GET_HOME_POSITION, REQUEST_AUTOPILOT_CAPABILITIES,
  REQUEST_PROTOCOL_VERSION; anything else MAV_RESULT_UNSUPPORTED;
* PARAM_REQUEST_LIST / PARAM_REQUEST_READ / PARAM_SET -> PARAM_VALUE, INT32
  values encoded bytewise in the float field as PX4 does
  (MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE);
* SET_POSITION_TARGET_LOCAL_NED and SET_ATTITUDE_TARGET -> offboard targets;
* VISION_POSITION_ESTIMATE and ODOMETRY -> external vision (counted, rate);
* TIMESYNC requests -> replies on the simulation clock; MISSION_REQUEST_LIST
  -> an empty mission, a mission upload (MISSION_COUNT) -> MISSION_ACK UNSUPPORTED;
* the telemetry streams of :mod:`sitl_mock.telemetry` and STATUSTEXT.
"""

from __future__ import annotations

import math
import os
import struct
from collections.abc import Callable
from typing import Any

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mavlink

from sitl_mock import telemetry
from sitl_mock.autopilot import (
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_DENIED,
    MAV_RESULT_UNSUPPORTED,
    Autopilot,
    Outcome,
    VehicleState,
)
from sitl_mock.events import EventKind, EventLog
from sitl_mock.mavlink_io import Address, MavlinkEndpoint
from sitl_mock.modes import Mode, mode_from_custom
from sitl_mock.params import MAV_PARAM_TYPE_INT32, PARAM_SPECS, ParamStore
from sitl_mock.protocol_version import MAVLINK_MSG_ID_PROTOCOL_VERSION
from sitl_mock.setpoints import Rejection, decode_attitude_target, decode_position_target

FORCE_MAGIC = 21196
"""PX4's param2 for a forced arm/disarm."""

_VISION_FRAMES = {mavlink.MAV_FRAME_LOCAL_FRD, mavlink.MAV_FRAME_LOCAL_NED}


def int_to_param_float(value: int) -> float:
    """PX4's bytewise encoding of an INT32 parameter in PARAM_VALUE's float field."""
    return float(struct.unpack("<f", struct.pack("<i", int(value)))[0])


def param_float_to_int(value: float) -> int:
    """Inverse of :func:`int_to_param_float` (decode a bytewise INT32)."""
    return int(struct.unpack("<i", struct.pack("<f", value))[0])


def _name(raw: Any) -> str:
    if isinstance(raw, bytes | bytearray):
        raw = raw.decode("ascii", errors="replace")
    return str(raw).split("\x00", 1)[0].strip()


class MavlinkServer:
    """Dispatches received messages and sends telemetry for one vehicle.

    ``now_s()`` is the simulation time, ``state()`` the physics state,
    ``snapshot()`` the telemetry snapshot, ``on_setpoint(msg)`` the lockstep
    clock's notification that a setpoint was accepted.
    """

    def __init__(
        self,
        autopilot: Autopilot,
        params: ParamStore,
        log: EventLog,
        now_s: Callable[[], float],
        state: Callable[[], VehicleState],
        snapshot: Callable[[], telemetry.Snapshot],
        uid: int,
    ) -> None:
        self.autopilot = autopilot
        self.params = params
        self.log = log
        self._now_s = now_s
        self._state = state
        self._snapshot = snapshot
        self._uid = uid
        self.scheduler = telemetry.TelemetryScheduler()
        self.endpoint: MavlinkEndpoint | None = None
        self.vision_pos_ned_m: tuple[float, float, float] | None = None
        self.on_setpoint: Callable[[Any], None] | None = None
        self._handlers: dict[str, Callable[[Any, Address], None]] = {
            "COMMAND_LONG": self._command_long,
            "COMMAND_INT": self._command_int,
            "PARAM_REQUEST_LIST": self._param_list,
            "PARAM_REQUEST_READ": self._param_read,
            "PARAM_SET": self._param_set,
            "SET_POSITION_TARGET_LOCAL_NED": self._setpoint,
            "SET_ATTITUDE_TARGET": self._setpoint,
            "VISION_POSITION_ESTIMATE": self._vision,
            "ODOMETRY": self._vision,
            "TIMESYNC": self._timesync,
            "MISSION_REQUEST_LIST": self._mission_list,
            "MISSION_COUNT": self._mission_upload,
        }

    # ------------------------------------------------------------------ sending

    def send(self, msg: Any) -> None:
        """Send one message (no-op before the endpoint opens)."""
        if self.endpoint is not None:
            self.endpoint.send(msg)

    def flush_statustext(self) -> None:
        """Send the autopilot's queued STATUSTEXTs."""
        outbox = self.autopilot.outbox
        while outbox:
            severity, text = outbox.pop(0)
            self.send(mavlink.MAVLink_statustext_message(severity, text.encode("ascii", "replace")))

    def send_telemetry(self, t_s: float) -> None:
        """Send the streams whose interval has elapsed at simulation time ``t_s``."""
        due = self.scheduler.due(t_s)
        endpoint = self.endpoint
        # nobody to send to (no target configured, no peer yet): the deadlines move on, nothing is built
        if due and endpoint is not None and endpoint.has_destination:
            snap = self._snapshot()
            for msg_id in due:
                self.send(telemetry.STREAM_BUILDERS[msg_id](snap))
        self.flush_statustext()

    def _message_by_id(self, msg_id: int) -> Any | None:
        if msg_id == mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            return telemetry.autopilot_version(self._uid)
        if msg_id == MAVLINK_MSG_ID_PROTOCOL_VERSION:
            return telemetry.protocol_version()
        builder = telemetry.STREAM_BUILDERS.get(msg_id)
        return builder(self._snapshot()) if builder is not None else None

    # ------------------------------------------------------------------ receiving

    def handle(self, msg: Any, addr: Address) -> None:
        """The endpoint's ``on_message``: route by message type."""
        handler = self._handlers.get(msg.get_type())
        if handler is None:
            self.log.count(f"rx.ignored.{msg.get_type()}")
            return
        handler(msg, addr)
        self.flush_statustext()

    def _for_me(self, msg: Any) -> bool:
        sys_ok = msg.target_system in (0, self.endpoint.cfg.system_id if self.endpoint else 1)
        comp_ok = getattr(msg, "target_component", 0) in (0, self.endpoint.cfg.component_id if self.endpoint else 1)
        if not (sys_ok and comp_ok):
            self.log.count("rx.not_for_me")
        return sys_ok and comp_ok

    def _ack(self, msg: Any, command: int, outcome: Outcome) -> None:
        self.send(
            mavlink.MAVLink_command_ack_message(
                command, outcome.result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()
            )
        )

    def _command_long(self, msg: Any, addr: Address) -> None:
        if not self._for_me(msg):
            return
        params = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7)
        self._command(msg, int(msg.command), params)

    def _command_int(self, msg: Any, addr: Address) -> None:
        if not self._for_me(msg):
            return
        params = (msg.param1, msg.param2, msg.param3, msg.param4, float(msg.x), float(msg.y), msg.z)
        self._command(msg, int(msg.command), params)

    def _command(self, msg: Any, command: int, p: tuple[float, ...]) -> None:
        now = self._now_s()
        self.log.add(now, EventKind.COMMAND, str(command), f"from {msg.get_srcSystem()}/{msg.get_srcComponent()}")
        followup: Any | None = None
        outcome = self._execute(command, p, now)
        if isinstance(outcome, tuple):
            outcome, followup = outcome
        self._ack(msg, command, outcome)
        if followup is not None:
            self.send(followup)

    def _execute(self, command: int, p: tuple[float, ...], now: float) -> Outcome | tuple[Outcome, Any]:
        ap, state = self.autopilot, self._state()
        if command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
            force = math.isfinite(p[1]) and int(p[1]) == FORCE_MAGIC
            if p[0] == 1.0:
                return ap.arm(now, state, force=force)
            if p[0] == 0.0:
                return ap.disarm(now, state, force=force)
            return Outcome(MAV_RESULT_DENIED, "arm param1 must be 0 or 1")
        if command == mavlink.MAV_CMD_DO_SET_MODE:
            if not all(math.isfinite(v) for v in p[:3]) or not int(p[0]) & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
                return Outcome(MAV_RESULT_DENIED, "only PX4 custom modes")
            mode = mode_from_custom(int(p[1]), int(p[2]))
            if mode is None:
                return Outcome(MAV_RESULT_UNSUPPORTED, f"mode {int(p[1])}/{int(p[2])} unsupported")
            return ap.request_mode(mode, now, state)
        if command == mavlink.MAV_CMD_NAV_TAKEOFF:
            alt = None if not math.isfinite(p[6]) else p[6] - telemetry.HOME_ALT_AMSL_M
            return ap.takeoff(now, state, alt)
        if command == mavlink.MAV_CMD_NAV_LAND:
            return ap.request_mode(Mode.AUTO_LAND, now, state)
        if command == mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return ap.request_mode(Mode.AUTO_RTL, now, state)
        if command == mavlink.MAV_CMD_DO_FLIGHTTERMINATION:
            if p[0] > 0.5:
                ap.terminate(now, "commanded")
            return Outcome(MAV_RESULT_ACCEPTED)
        if command == mavlink.MAV_CMD_REQUEST_MESSAGE:
            reply = self._message_by_id(int(p[0])) if math.isfinite(p[0]) else None
            if reply is None:
                return Outcome(MAV_RESULT_DENIED, "message not available")
            return Outcome(MAV_RESULT_ACCEPTED), reply
        if command == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
            ok = math.isfinite(p[0]) and self.scheduler.set_interval(int(p[0]), p[1])
            return Outcome(MAV_RESULT_ACCEPTED if ok else MAV_RESULT_DENIED)
        if command == mavlink.MAV_CMD_GET_MESSAGE_INTERVAL:
            if not math.isfinite(p[0]):
                return Outcome(MAV_RESULT_DENIED)
            msg_id = int(p[0])
            return Outcome(MAV_RESULT_ACCEPTED), mavlink.MAVLink_message_interval_message(
                msg_id, self.scheduler.interval_us(msg_id)
            )
        if command == mavlink.MAV_CMD_GET_HOME_POSITION:
            return Outcome(MAV_RESULT_ACCEPTED), telemetry.home_position(self._snapshot())
        if command == mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            return Outcome(MAV_RESULT_ACCEPTED), telemetry.autopilot_version(self._uid)
        if command == mavlink.MAV_CMD_REQUEST_PROTOCOL_VERSION:
            return Outcome(MAV_RESULT_ACCEPTED), telemetry.protocol_version()
        self.log.add(now, EventKind.DENIED, "unsupported", f"command {command}")
        return Outcome(MAV_RESULT_UNSUPPORTED)

    # ------------------------------------------------------------------ parameters

    def _param_value(self, index: int) -> Any:
        spec = PARAM_SPECS[index]
        value = self.params[spec.name]
        wire = int_to_param_float(int(value)) if spec.is_int else value
        return mavlink.MAVLink_param_value_message(
            spec.name.encode("ascii"), wire, spec.param_type, len(PARAM_SPECS), index
        )

    def _param_list(self, msg: Any, addr: Address) -> None:
        if self._for_me(msg):
            for i in range(len(PARAM_SPECS)):
                self.send(self._param_value(i))

    def _param_read(self, msg: Any, addr: Address) -> None:
        if not self._for_me(msg):
            return
        if msg.param_index >= 0:
            if self.params.by_index(msg.param_index) is None:
                self.log.count("param.unknown_index")
                return
            self.send(self._param_value(msg.param_index))
            return
        name = _name(msg.param_id)
        if name not in self.params:
            self.log.count("param.unknown_name")
            return
        self.send(self._param_value(self.params.index_of(name)))

    def _param_set(self, msg: Any, addr: Address) -> None:
        if not self._for_me(msg):
            return
        name = _name(msg.param_id)
        value = float(msg.param_value)
        if msg.param_type == MAV_PARAM_TYPE_INT32:
            value = float(param_float_to_int(value))
        result = self.params.set(name, value, int(msg.param_type))
        now = self._now_s()
        if not result.accepted:
            self.log.add(now, EventKind.PARAM, "rejected", f"{name}: {result.reason}")
            self.autopilot.outbox.append((4, f"Param {name} rejected: {result.reason}"))
            if name not in self.params:
                return
        else:
            self.log.add(now, EventKind.PARAM, "set", f"{name} = {result.value:g}")
        self.send(self._param_value(self.params.index_of(name)))

    # ------------------------------------------------------------------ streams in

    def _setpoint(self, msg: Any, addr: Address) -> None:
        if not self._for_me(msg):
            return
        if msg.get_type() == "SET_POSITION_TARGET_LOCAL_NED":
            target = decode_position_target(msg)
        else:
            target = decode_attitude_target(msg)
        if isinstance(target, Rejection):
            self.log.count("setpoint.rejected")
            self.log.count(f"setpoint.rejected.{target.reason}")
            return
        self.log.count("setpoint.accepted")
        self.autopilot.on_target(target, self._now_s())

    def _vision(self, msg: Any, addr: Address) -> None:
        if msg.get_type() == "ODOMETRY" and msg.frame_id not in _VISION_FRAMES:
            self.log.count("vision.rejected")
            return
        pos = (float(msg.x), float(msg.y), float(msg.z))
        if not all(math.isfinite(v) for v in pos):
            self.log.count("vision.rejected")
            return
        self.vision_pos_ned_m = pos
        self.log.count("vision.accepted")
        self.autopilot.on_vision(self._now_s())

    def _timesync(self, msg: Any, addr: Address) -> None:
        if msg.tc1 == 0:
            self.send(mavlink.MAVLink_timesync_message(int(self._now_s() * 1e9), msg.ts1))

    def _mission_upload(self, msg: Any, addr: Address) -> None:
        if self._for_me(msg):  # the mock flies no missions: refuse an upload at once
            mission_type = getattr(msg, "mission_type", 0)
            self.send(mavlink.MAVLink_mission_ack_message(
                msg.get_srcSystem(), msg.get_srcComponent(), mavlink.MAV_MISSION_UNSUPPORTED, mission_type
            ))

    def _mission_list(self, msg: Any, addr: Address) -> None:
        if self._for_me(msg):
            mission_type = getattr(msg, "mission_type", 0)
            self.send(mavlink.MAVLink_mission_count_message(msg.get_srcSystem(), msg.get_srcComponent(), 0, mission_type))

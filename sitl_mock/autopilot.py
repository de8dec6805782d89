"""The PX4-like autopilot core: arming, mode requests, offboard rules, failsafes.

A synchronous, deterministic object driven by explicit inputs (commands, offboard
setpoints, vision samples, the physics state and the simulation time ``now_s``)
that answers with a MAVLink result code and, once per physics step, with the
controller's demand (:class:`~sitl_mock.control.Setpoint` or
:class:`~sitl_mock.control.AttitudeCommand`). Mode changes go through the pure
table of :mod:`sitl_mock.modes`; the guards PX4 applies are here:

* OFFBOARD only while setpoints already stream faster than 2 Hz;
* arming refused in AUTO.LAND / AUTO.RTL, after a flight termination, in
  OFFBOARD without a stream, and without fresh external vision when the
  vehicle has no GNSS (``SYS_HAS_GPS = 0``); ``force`` (21196) bypasses checks;
* no setpoint for COM_OF_LOSS_T in OFFBOARD: hold for COM_FAIL_ACT_T (back to
  OFFBOARD if the stream returns meanwhile), then COM_OBL_RC_ACT;
* a box geofence (GF_BOX_*, GF_MAX_VER_DIST) with GF_ACTION;
* without GNSS (``SYS_HAS_GPS = 0``), external vision silent for VISION_LOSS_S in
  flight: position lost, land;
* auto-disarm COM_DISARM_LAND seconds after a landing.

STATUSTEXTs go to :attr:`Autopilot.outbox`; every decision is logged in the
:class:`~sitl_mock.events.EventLog` with the simulation time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Protocol

import numpy as np

from sitl_mock import geofence, guidance
from sitl_mock.control import Setpoint
from sitl_mock.events import EventKind, EventLog
from sitl_mock.modes import (
    REQUEST_EVENTS,
    Event,
    GeofenceAction,
    Mode,
    OffboardLossAction,
    geofence_event,
    landed_state,
    next_mode,
    offboard_loss_event,
    system_status,
)
from sitl_mock.params import ParamStore
from sitl_mock.physics import AttitudeCommand
from sitl_mock.setpoints import OffboardTarget, StreamMeter

MAV_RESULT_ACCEPTED = 0
MAV_RESULT_TEMPORARILY_REJECTED = 1
MAV_RESULT_DENIED = 2
MAV_RESULT_UNSUPPORTED = 3
MAV_RESULT_FAILED = 4

SEVERITY_CRITICAL = 2
SEVERITY_WARNING = 4
SEVERITY_INFO = 6

OFFBOARD_MIN_RATE_HZ = 2.0
"""PX4: OFFBOARD needs a setpoint stream faster than this, running before the switch."""
VISION_MIN_RATE_HZ = 20.0
"""External vision counts as a position source (no GNSS) when faster than this ..."""
VISION_MAX_AGE_S = 0.2
"""... and its newest sample is younger than this."""
VISION_LOSS_S = 0.5
"""Without GNSS, no vision sample for this long in flight is a position loss (failsafe: land)."""

_ARMABLE = {Mode.ALTCTL, Mode.POSCTL, Mode.AUTO_LOITER, Mode.AUTO_TAKEOFF, Mode.OFFBOARD}
_LIFTING = {Mode.AUTO_TAKEOFF, Mode.OFFBOARD}


class VehicleState(Protocol):
    """What the autopilot reads of the physics state (``sitl_mock.physics.PhysicsState``)."""

    @property
    def drone_pos_ned_m(self) -> np.ndarray: ...
    @property
    def drone_vel_ned_m_s(self) -> np.ndarray: ...
    @property
    def drone_q_wxyz(self) -> np.ndarray: ...
    @property
    def landed(self) -> bool: ...


@dataclass(frozen=True, slots=True)
class Outcome:
    """A command's MAV_RESULT and, when refused, the reason (also sent as STATUSTEXT)."""

    result: int
    reason: str = ""

    @property
    def is_accepted(self) -> bool:
        """True for MAV_RESULT_ACCEPTED."""
        return self.result == MAV_RESULT_ACCEPTED


@dataclass(frozen=True, slots=True)
class Failsafe:
    """An active failsafe: why, since when [s], and whether its action has been taken."""

    reason: str
    since_s: float
    has_acted: bool


class Autopilot:
    """Arming, modes and failsafes of one vehicle; see the module docstring."""

    def __init__(self, params: ParamStore, log: EventLog, home_ned_m: np.ndarray | None = None) -> None:
        self.params = params
        self.log = log
        self.home_ned_m = np.zeros(3) if home_ned_m is None else np.asarray(home_ned_m, dtype=np.float64)
        self.mode = Mode.AUTO_LOITER
        self.is_armed = False
        self.is_terminated = False
        self.failsafe: Failsafe | None = None
        self.setpoints = StreamMeter()
        self.vision = StreamMeter()
        self.outbox: list[tuple[int, str]] = []
        self._target: OffboardTarget | None = None
        self._target_yaw_rad: float | None = None
        self._anchor = guidance.Anchor(self.home_ned_m.copy(), 0.0, 0.0)
        self._takeoff_z_ned_m = 0.0
        self._has_flown = False
        self._landed_since_s: float | None = None
        self._is_fence_breached = False
        self._last_state: VehicleState | None = None
        self._idle_cache: tuple[float, AttitudeCommand] | None = None
        self._hold_cache: tuple[guidance.Anchor, Setpoint] | None = None
        self._now_s = 0.0
        self._fence: geofence.FenceBox | None = None
        """The GF_* box, rebuilt after a GF_* parameter changes (not per frame)."""
        params.add_listener(self._on_param)

    # ------------------------------------------------------------------ helpers

    def _on_param(self, name: str, _value: float) -> None:
        if name.startswith("GF_"):
            self._fence = None

    def _fence_box(self) -> geofence.FenceBox:
        box = self._fence
        if box is None:
            box = self._fence = geofence.FenceBox.from_params(self.params)
        return box

    def _say(self, severity: int, text: str) -> None:
        self.outbox.append((severity, text[:50]))

    def _deny(self, now_s: float, tag: str, reason: str, result: int = MAV_RESULT_DENIED) -> Outcome:
        self.log.add(now_s, EventKind.DENIED, tag, reason)
        self._say(SEVERITY_WARNING, reason)
        return Outcome(result, reason)

    def _latch(self, state: VehicleState | None, now_s: float) -> None:
        if state is None:
            self._anchor = guidance.Anchor(self.home_ned_m.copy(), 0.0, now_s)
            return
        pos = np.array(state.drone_pos_ned_m, dtype=np.float64)
        self._anchor = guidance.Anchor(pos, guidance.yaw_from_q(np.asarray(state.drone_q_wxyz)), now_s)

    def _apply(self, event: Event, now_s: float, state: VehicleState | None, cause: str) -> bool:
        new = next_mode(self.mode, event)
        if new == self.mode:
            return False
        old, self.mode = self.mode, new
        self._latch(state, now_s)
        if event == Event.TAKEOFF_DONE:  # hold at the takeoff altitude, not where the climb stood
            pos = self._anchor.pos_ned_m.copy()
            pos[2] = self._takeoff_z_ned_m
            self._anchor = guidance.Anchor(pos, self._anchor.yaw_rad, now_s)
        if new == Mode.AUTO_TAKEOFF:
            self._takeoff_z_ned_m = float(self.home_ned_m[2]) - self.params["MIS_TAKEOFF_ALT"]
        self.log.add(now_s, EventKind.MODE, new.name, f"{old.name} -> {new.name}: {cause}")
        return True

    def _stream_alive(self, now_s: float) -> bool:
        return self.setpoints.is_streaming(now_s, OFFBOARD_MIN_RATE_HZ)

    def vision_ok(self, now_s: float) -> bool:
        """True when external vision arrives fast enough to be a position source."""
        return self.vision.age_s(now_s) < VISION_MAX_AGE_S and self.vision.rate_hz(now_s) >= VISION_MIN_RATE_HZ

    def preflight_problem(self, now_s: float) -> str | None:
        """What fails the pre-arm checks (SYS_STATUS' PREARM_CHECK health), or None."""
        if self.is_terminated:
            return "flight terminated"
        if not self._position_source_ok(now_s):
            return "no external vision"
        return None

    def _position_source_ok(self, now_s: float) -> bool:
        if self.params.get_int("SYS_HAS_GPS") == 1:
            return True
        return (self.params.get_int("EKF2_EV_CTRL") & 1) == 1 and self.vision_ok(now_s)

    # ------------------------------------------------------------------ inputs

    def on_target(self, target: OffboardTarget, now_s: float) -> None:
        """An accepted offboard setpoint arrived (SET_POSITION_TARGET_LOCAL_NED / SET_ATTITUDE_TARGET)."""
        self.setpoints.add(now_s)
        self._target = target
        if target.setpoint is not None and target.setpoint.yaw_rad is not None:
            self._target_yaw_rad = target.setpoint.yaw_rad
        fs = self.failsafe
        if fs is not None and fs.reason == "offboard" and not fs.has_acted and self._stream_alive(now_s):
            self._apply(Event.OFFBOARD_REGAINED, now_s, self._last_state, "offboard regained")
            self.failsafe = None
            self.log.add(now_s, EventKind.FAILSAFE, "cleared", "offboard setpoints back")
            self._say(SEVERITY_INFO, "Offboard setpoints regained")

    def on_vision(self, now_s: float) -> None:
        """An external-vision sample (VISION_POSITION_ESTIMATE or ODOMETRY) arrived."""
        self.vision.add(now_s)

    # ------------------------------------------------------------------ commands

    def request_mode(self, target: Mode, now_s: float, state: VehicleState | None) -> Outcome:
        """DO_SET_MODE to a PX4 custom mode, with PX4's guards."""
        if self.is_terminated:
            return self._deny(now_s, "mode", "Flight terminated: mode change denied")
        if target == Mode.MANUAL:
            return self._deny(now_s, "mode", "Manual mode denied: no RC")
        if target == Mode.OFFBOARD and not self._stream_alive(now_s):
            return self._deny(now_s, "mode", "Offboard denied: no setpoint stream > 2 Hz")
        if target == Mode.AUTO_TAKEOFF and not self.is_armed:
            return self._deny(now_s, "mode", "Takeoff denied: disarmed")
        if self.failsafe is not None:
            self.log.add(now_s, EventKind.FAILSAFE, "cleared", f"user took over ({target.name})")
            self.failsafe = None
        self._apply(REQUEST_EVENTS[target], now_s, state, "requested")
        return Outcome(MAV_RESULT_ACCEPTED)

    def arm(self, now_s: float, state: VehicleState | None, force: bool = False) -> Outcome:
        """COMPONENT_ARM_DISARM(1); ``force`` is PX4's magic 21196."""
        if self.is_armed:
            return Outcome(MAV_RESULT_ACCEPTED)
        if self.is_terminated:
            return self._deny(now_s, "arm", "Arming denied: flight terminated")
        if not force:
            if self.mode not in _ARMABLE:
                return self._deny(now_s, "arm", f"Arming denied: not in {self.mode.name}")
            if self.mode == Mode.OFFBOARD and not self._stream_alive(now_s):
                return self._deny(now_s, "arm", "Arming denied: no offboard setpoints")
            problem = self.preflight_problem(now_s)
            if problem is not None:
                return self._deny(now_s, "arm", f"Arming denied: {problem}")
        self.is_armed = True
        self._has_flown = False
        self._landed_since_s = None
        self.log.add(now_s, EventKind.ARM, "forced" if force else "normal", "armed")
        self._say(SEVERITY_INFO, "Armed by external command")
        return Outcome(MAV_RESULT_ACCEPTED)

    def disarm(self, now_s: float, state: VehicleState | None, force: bool = False, why: str = "command") -> Outcome:
        """COMPONENT_ARM_DISARM(0): refused in the air unless forced."""
        if not self.is_armed:
            return Outcome(MAV_RESULT_ACCEPTED)
        if not force and state is not None and not state.landed:
            return self._deny(now_s, "disarm", "Disarming denied: not landed")
        self.is_armed = False
        self.log.add(now_s, EventKind.DISARM, why, "disarmed")
        self._say(SEVERITY_INFO, f"Disarmed ({why})")
        if self.mode == Mode.AUTO_TAKEOFF:
            self._apply(Event.REQ_LOITER, now_s, state, "disarmed")
        return Outcome(MAV_RESULT_ACCEPTED)

    def takeoff(self, now_s: float, state: VehicleState | None, altitude_above_home_m: float | None) -> Outcome:
        """NAV_TAKEOFF: climb to the altitude (None: MIS_TAKEOFF_ALT) in AUTO.TAKEOFF."""
        if not self.is_armed:
            return self._deny(now_s, "takeoff", "Takeoff denied: disarmed")
        if altitude_above_home_m is not None and not 0.1 <= altitude_above_home_m <= 100.0:
            return self._deny(now_s, "takeoff", f"Takeoff denied: altitude {altitude_above_home_m:.1f} m")
        outcome = self.request_mode(Mode.AUTO_TAKEOFF, now_s, state)
        if outcome.is_accepted and altitude_above_home_m is not None:
            self._takeoff_z_ned_m = float(self.home_ned_m[2]) - altitude_above_home_m
        return outcome

    def terminate(self, now_s: float, why: str) -> None:
        """Flight termination: motors off for good (until a restart)."""
        self.is_terminated = True
        self.is_armed = False
        self.log.add(now_s, EventKind.FAILSAFE, "terminate", why)
        self._say(SEVERITY_CRITICAL, f"Flight termination: {why}")

    # ------------------------------------------------------------------ per step

    def _start_failsafe(self, reason: str, now_s: float, state: VehicleState, text: str) -> None:
        self.failsafe = Failsafe(reason, now_s, False)
        self.log.add(now_s, EventKind.FAILSAFE, reason, text)
        self._say(SEVERITY_CRITICAL, text)

    def _offboard_action(self, now_s: float, state: VehicleState) -> None:
        action = OffboardLossAction(self.params.get_int("COM_OBL_RC_ACT"))
        assert self.failsafe is not None
        self.failsafe = replace(self.failsafe, has_acted=True)
        event = offboard_loss_event(action)
        self.log.add(now_s, EventKind.FAILSAFE, f"action.{action.name.lower()}", "offboard loss action")
        if event is not None:
            self._apply(event, now_s, state, f"offboard loss: {action.name}")
            self._say(SEVERITY_CRITICAL, f"Failsafe: offboard lost, {event.value.split(': ')[1]}")
        elif action == OffboardLossAction.TERMINATE:
            self.terminate(now_s, "offboard lost")
        else:
            self.disarm(now_s, state, force=True, why="offboard lost")

    def _check_offboard(self, now_s: float, state: VehicleState) -> None:
        fs = self.failsafe
        if self.mode == Mode.OFFBOARD and self.is_armed:
            if self.setpoints.age_s(now_s) > self.params["COM_OF_LOSS_T"]:
                self._apply(Event.OFFBOARD_LOST, now_s, state, "offboard setpoints lost")
                grace_s = self.params["COM_FAIL_ACT_T"]
                self._start_failsafe("offboard", now_s, state, f"Failsafe: offboard lost, hold {grace_s:g} s")
                if grace_s <= 0.0:
                    self._offboard_action(now_s, state)
        elif (
            fs is not None
            and fs.reason == "offboard"
            and not fs.has_acted
            and now_s - fs.since_s >= self.params["COM_FAIL_ACT_T"]
        ):
            self._offboard_action(now_s, state)

    def _check_position_source(self, now_s: float, state: VehicleState) -> None:
        """No GNSS and external vision silent in flight: PX4 loses its position and descends."""
        if self.params.get_int("SYS_HAS_GPS") == 1 or not self.is_armed or state.landed:
            return
        if self.vision.age_s(now_s) <= VISION_LOSS_S:
            return
        if self.failsafe is not None and self.failsafe.reason == "position":
            return
        self._start_failsafe("position", now_s, state, "Failsafe: no position (vision lost), landing")
        self.failsafe = Failsafe("position", now_s, True)
        self._apply(Event.FAILSAFE_LAND, now_s, state, "position lost")

    def _check_geofence(self, now_s: float, state: VehicleState) -> None:
        if not self.is_armed or state.landed:
            return
        box = self._fence_box()
        pos = np.asarray(state.drone_pos_ned_m)
        if not geofence.is_outside(box, pos, self.home_ned_m):
            self._is_fence_breached = False
            return
        if self._is_fence_breached:
            return
        self._is_fence_breached = True
        action = GeofenceAction(self.params.get_int("GF_ACTION"))
        if action == GeofenceAction.NONE:
            return
        rel = pos - self.home_ned_m
        text = f"Geofence breached at N {rel[0]:.1f} E {rel[1]:.1f} alt {-rel[2]:.1f}"
        self.log.add(now_s, EventKind.GEOFENCE, action.name.lower(), text)
        self._say(SEVERITY_CRITICAL, text)
        event = geofence_event(action)
        if event is not None:
            self.failsafe = Failsafe("geofence", now_s, True)
            self._apply(event, now_s, state, f"geofence: {action.name}")
            if self.mode == Mode.AUTO_LOITER:  # hold inside the fence, not on its boundary
                inside = geofence.clamp_inside(box, self._anchor.pos_ned_m, self.home_ned_m)
                self._anchor = replace(self._anchor, pos_ned_m=inside)
        elif action == GeofenceAction.TERMINATE:
            self.terminate(now_s, "geofence")

    def _check_progress(self, now_s: float, state: VehicleState) -> None:
        pos = np.asarray(state.drone_pos_ned_m)
        if self.mode == Mode.AUTO_TAKEOFF and guidance.takeoff_done(
            self._anchor, self._takeoff_z_ned_m, float(pos[2]), self.params["MPC_TKO_SPEED"], now_s
        ):
            self._apply(Event.TAKEOFF_DONE, now_s, state, "takeoff altitude reached")
        elif self.mode == Mode.AUTO_RTL and guidance.rtl_arrived(
            self.home_ned_m, pos, np.asarray(state.drone_vel_ned_m_s)
        ):
            self._apply(Event.RTL_ARRIVED, now_s, state, "above home")

    def _check_landing(self, now_s: float, state: VehicleState) -> None:
        if not self.is_armed:
            return
        if not state.landed:
            self._has_flown = True
            self._landed_since_s = None
            return
        if self._landed_since_s is None:
            self._landed_since_s = now_s
        delay_s = self.params["COM_DISARM_LAND"]
        if self._has_flown and delay_s >= 0.0 and now_s - self._landed_since_s >= delay_s:
            self.disarm(now_s, state, why="landed")
            if self.failsafe is not None:
                self.failsafe = None

    def landed_state(self, state: VehicleState) -> int:
        """MAV_LANDED_STATE for EXTENDED_SYS_STATE."""
        return landed_state(self.mode, self.is_armed, state.landed)

    def system_status(self) -> int:
        """MAV_STATE for HEARTBEAT: STANDBY, ACTIVE, CRITICAL (failsafe), EMERGENCY (terminated)."""
        return system_status(self.is_armed, self.failsafe is not None, self.is_terminated)

    def _idle(self, state: VehicleState) -> AttitudeCommand:
        """Motors at idle, level at the current heading (cached while the heading holds)."""
        yaw = guidance.yaw_from_q(np.asarray(state.drone_q_wxyz))
        cached = self._idle_cache
        if cached is None or cached[0] != yaw:
            cached = (yaw, AttitudeCommand.level(0.0, yaw))
            self._idle_cache = cached
        return cached[1]

    def _hold(self) -> Setpoint:
        """The hold setpoint of the current anchor (built once per anchor)."""
        cached = self._hold_cache
        if cached is None or cached[0] is not self._anchor:
            cached = (self._anchor, guidance.hold_setpoint(self._anchor))
            self._hold_cache = cached
        return cached[1]

    def _offboard_demand(self, state: VehicleState, dt_s: float) -> Setpoint | AttitudeCommand:
        target = self._target
        if target is None:
            return self._hold()
        if target.attitude is not None:
            return target.attitude
        assert target.setpoint is not None
        if target.yaw_rate_rad_s is not None:
            if self._target_yaw_rad is None:
                self._target_yaw_rad = guidance.yaw_from_q(np.asarray(state.drone_q_wxyz))
            self._target_yaw_rad = math.remainder(self._target_yaw_rad + target.yaw_rate_rad_s * dt_s, math.tau)
            return replace(target.setpoint, yaw_rad=self._target_yaw_rad)
        return target.setpoint

    def update(self, state: VehicleState, now_s: float, dt_s: float) -> Setpoint | AttitudeCommand:
        """Advance the rules to ``now_s`` and return the controller's demand for the next step."""
        self._last_state = state
        self._now_s = now_s
        self._check_offboard(now_s, state)
        self._check_position_source(now_s, state)
        self._check_geofence(now_s, state)
        self._check_progress(now_s, state)
        self._check_landing(now_s, state)
        if not self.is_armed:
            return self._idle(state)
        if state.landed and self.mode not in _LIFTING:
            return self._idle(state)
        p = self.params
        if self.mode == Mode.OFFBOARD:
            return self._offboard_demand(state, dt_s)
        if self.mode == Mode.AUTO_TAKEOFF:
            return guidance.takeoff_setpoint(self._anchor, self._takeoff_z_ned_m, p["MPC_TKO_SPEED"], now_s)
        if self.mode == Mode.AUTO_LAND:
            return guidance.land_setpoint(self._anchor, float(self.home_ned_m[2]), p["MPC_LAND_SPEED"], now_s)
        if self.mode == Mode.AUTO_RTL:
            return guidance.rtl_setpoint(self._anchor, self.home_ned_m, p["RTL_RETURN_ALT"], p["MPC_XY_CRUISE"], now_s)
        if self.mode == Mode.ALTCTL:
            return guidance.altitude_hold_setpoint(
                self._anchor, float(state.drone_pos_ned_m[2]), p["MPC_Z_P"], p["MPC_Z_VEL_MAX_DN"]
            )
        return self._hold()

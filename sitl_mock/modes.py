"""PX4 flight modes and the autopilot's mode state machine, as a pure table.

This module owns the vocabulary of the mock autopilot's modes: the PX4 custom
mode encoding carried in HEARTBEAT.custom_mode (``main << 16 | sub << 24``, see
PX4 ``px4_custom_mode.h``), the events that move the autopilot between modes,
and the transition table ``(mode, event) -> mode``. Guards that depend on the
vehicle (an offboard stream alive, armed, landed) are evaluated by
:mod:`sitl_mock.autopilot` before an event is fed here; this table says only
which mode an accepted event leads to, and which events a mode ignores.
"""

from __future__ import annotations

from enum import Enum, IntEnum

# PX4 main modes (px4_custom_mode.h, PX4_CUSTOM_MAIN_MODE_*).
MAIN_MANUAL = 1
MAIN_ALTCTL = 2
MAIN_POSCTL = 3
MAIN_AUTO = 4
MAIN_ACRO = 5
MAIN_OFFBOARD = 6
MAIN_STABILIZED = 7

# PX4 AUTO sub modes (PX4_CUSTOM_SUB_MODE_AUTO_*).
SUB_AUTO_READY = 1
SUB_AUTO_TAKEOFF = 2
SUB_AUTO_LOITER = 3
SUB_AUTO_MISSION = 4
SUB_AUTO_RTL = 5
SUB_AUTO_LAND = 6


class Mode(Enum):
    """A flight mode of the mock autopilot, valued by its PX4 ``(main, sub)``."""

    MANUAL = (MAIN_MANUAL, 0)
    ALTCTL = (MAIN_ALTCTL, 0)
    POSCTL = (MAIN_POSCTL, 0)
    AUTO_TAKEOFF = (MAIN_AUTO, SUB_AUTO_TAKEOFF)
    AUTO_LOITER = (MAIN_AUTO, SUB_AUTO_LOITER)
    AUTO_RTL = (MAIN_AUTO, SUB_AUTO_RTL)
    AUTO_LAND = (MAIN_AUTO, SUB_AUTO_LAND)
    OFFBOARD = (MAIN_OFFBOARD, 0)

    @property
    def custom_mode(self) -> int:
        """HEARTBEAT.custom_mode for this mode: ``main << 16 | sub << 24``."""
        main, sub = self.value
        return (main << 16) | (sub << 24)


def mode_from_custom(main: int, sub: int) -> Mode | None:
    """The mode a DO_SET_MODE ``(custom_main, custom_sub)`` request names, or None.

    PX4 accepts ``sub = 0`` with ``main = AUTO`` as AUTO.LOITER's neighbour
    AUTO.READY; the mock maps it to AUTO.LOITER (hold), as QGC's "Hold".
    """
    if main == MAIN_AUTO and sub in (0, SUB_AUTO_READY):
        return Mode.AUTO_LOITER
    for mode in Mode:
        m_main, m_sub = mode.value
        if m_main == main and (m_sub == sub or (m_sub == 0 and main != MAIN_AUTO)):
            return mode
    return None


def mode_from_custom_mode(custom_mode: int) -> Mode | None:
    """Decode a HEARTBEAT.custom_mode word back to a mode (None if unknown)."""
    return mode_from_custom((custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF)


class Event(Enum):
    """Everything that can move the autopilot between modes."""

    REQ_MANUAL = "request MANUAL"
    REQ_ALTCTL = "request ALTCTL"
    REQ_POSCTL = "request POSCTL"
    REQ_LOITER = "request AUTO.LOITER"
    REQ_TAKEOFF = "request AUTO.TAKEOFF"
    REQ_LAND = "request AUTO.LAND"
    REQ_RTL = "request AUTO.RTL"
    REQ_OFFBOARD = "request OFFBOARD"
    TAKEOFF_DONE = "takeoff altitude reached"
    RTL_ARRIVED = "above home"
    OFFBOARD_LOST = "offboard setpoints lost"
    OFFBOARD_REGAINED = "offboard setpoints back within the failsafe grace"
    FAILSAFE_HOLD = "failsafe: hold"
    FAILSAFE_LAND = "failsafe: land"
    FAILSAFE_RTL = "failsafe: return"
    GEOFENCE_HOLD = "geofence: hold"
    GEOFENCE_LAND = "geofence: land"
    GEOFENCE_RTL = "geofence: return"


REQUEST_EVENTS: dict[Mode, Event] = {
    Mode.MANUAL: Event.REQ_MANUAL,
    Mode.ALTCTL: Event.REQ_ALTCTL,
    Mode.POSCTL: Event.REQ_POSCTL,
    Mode.AUTO_LOITER: Event.REQ_LOITER,
    Mode.AUTO_TAKEOFF: Event.REQ_TAKEOFF,
    Mode.AUTO_LAND: Event.REQ_LAND,
    Mode.AUTO_RTL: Event.REQ_RTL,
    Mode.OFFBOARD: Event.REQ_OFFBOARD,
}


def _build_table() -> dict[tuple[Mode, Event], Mode]:
    table: dict[tuple[Mode, Event], Mode] = {}
    # An operator's (or companion's) request leads from any mode to the requested one;
    # the guards live in the autopilot.
    for source in Mode:
        for target, event in REQUEST_EVENTS.items():
            table[(source, event)] = target
    # Automatic completions.
    table[(Mode.AUTO_TAKEOFF, Event.TAKEOFF_DONE)] = Mode.AUTO_LOITER
    table[(Mode.AUTO_RTL, Event.RTL_ARRIVED)] = Mode.AUTO_LAND
    # Offboard loss: PX4 first holds (the COM_FAIL_ACT_T grace), then acts.
    table[(Mode.OFFBOARD, Event.OFFBOARD_LOST)] = Mode.AUTO_LOITER
    # ... and returns to OFFBOARD if the stream comes back before it acts.
    table[(Mode.AUTO_LOITER, Event.OFFBOARD_REGAINED)] = Mode.OFFBOARD
    # Failsafe actions and geofence reactions apply from every flying mode, except
    # that a vehicle already landing is never sent back up by a failsafe.
    for source in Mode:
        table[(source, Event.FAILSAFE_HOLD)] = Mode.AUTO_LOITER
        table[(source, Event.FAILSAFE_LAND)] = Mode.AUTO_LAND
        table[(source, Event.FAILSAFE_RTL)] = Mode.AUTO_RTL
        table[(source, Event.GEOFENCE_HOLD)] = Mode.AUTO_LOITER
        table[(source, Event.GEOFENCE_LAND)] = Mode.AUTO_LAND
        table[(source, Event.GEOFENCE_RTL)] = Mode.AUTO_RTL
    for event in (
        Event.FAILSAFE_HOLD,
        Event.FAILSAFE_RTL,
        Event.GEOFENCE_HOLD,
        Event.GEOFENCE_RTL,
    ):
        table[(Mode.AUTO_LAND, event)] = Mode.AUTO_LAND
    return table


TRANSITIONS: dict[tuple[Mode, Event], Mode] = _build_table()


def next_mode(mode: Mode, event: Event) -> Mode:
    """The mode after ``event`` in ``mode``: the table's entry, else ``mode`` (ignored)."""
    return TRANSITIONS.get((mode, event), mode)


class OffboardLossAction(IntEnum):
    """PX4 COM_OBL_RC_ACT: what to do after COM_OF_LOSS_T without setpoints."""

    POSITION = 0
    ALTITUDE = 1
    MANUAL = 2
    RETURN = 3
    LAND = 4
    HOLD = 5
    TERMINATE = 6
    DISARM = 7


class GeofenceAction(IntEnum):
    """PX4 GF_ACTION: the reaction to a geofence breach."""

    NONE = 0
    WARNING = 1
    HOLD = 2
    RETURN = 3
    TERMINATE = 4
    LAND = 5


def offboard_loss_event(action: OffboardLossAction) -> Event | None:
    """The mode event for a COM_OBL_RC_ACT action after the hold grace (None: not a mode).

    The mock has no RC: PX4 cannot enter the RC-driven modes (Position, Altitude,
    Manual) without one and falls back to landing, and so does the mock.
    TERMINATE and DISARM are not mode changes (the autopilot cuts the motors).
    """
    if action in (
        OffboardLossAction.POSITION,
        OffboardLossAction.ALTITUDE,
        OffboardLossAction.MANUAL,
        OffboardLossAction.LAND,
    ):
        return Event.FAILSAFE_LAND
    if action == OffboardLossAction.RETURN:
        return Event.FAILSAFE_RTL
    if action == OffboardLossAction.HOLD:
        return Event.FAILSAFE_HOLD
    return None


def geofence_event(action: GeofenceAction) -> Event | None:
    """The mode event for a GF_ACTION (None: warning only, none, or terminate)."""
    return {
        GeofenceAction.HOLD: Event.GEOFENCE_HOLD,
        GeofenceAction.RETURN: Event.GEOFENCE_RTL,
        GeofenceAction.LAND: Event.GEOFENCE_LAND,
    }.get(action)


LANDED_ON_GROUND = 1
LANDED_IN_AIR = 2
LANDED_TAKEOFF = 3
LANDED_LANDING = 4

MAV_STATE_STANDBY = 3
MAV_STATE_ACTIVE = 4
MAV_STATE_CRITICAL = 5
MAV_STATE_EMERGENCY = 6


def landed_state(mode: Mode, is_armed: bool, is_landed: bool) -> int:
    """MAV_LANDED_STATE (EXTENDED_SYS_STATE) from the mode and the land detector."""
    if is_landed:
        return LANDED_TAKEOFF if is_armed and mode == Mode.AUTO_TAKEOFF else LANDED_ON_GROUND
    if mode == Mode.AUTO_LAND:
        return LANDED_LANDING
    return LANDED_TAKEOFF if mode == Mode.AUTO_TAKEOFF else LANDED_IN_AIR


def system_status(is_armed: bool, has_failsafe: bool, is_terminated: bool) -> int:
    """HEARTBEAT.system_status: STANDBY, ACTIVE, CRITICAL (a failsafe in flight), EMERGENCY (terminated)."""
    if is_terminated:
        return MAV_STATE_EMERGENCY
    if has_failsafe and is_armed:
        return MAV_STATE_CRITICAL
    return MAV_STATE_ACTIVE if is_armed else MAV_STATE_STANDBY

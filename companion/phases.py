"""The phase machine's vocabulary: phases, events, abort reasons, and the transition table.

:data:`TRANSITIONS` is the whole machine, ``(phase, event) -> phase``; a pair not in it
keeps the phase (:func:`next_phase`). :mod:`companion.supervisor` derives the events.
"""

from __future__ import annotations

import enum


class Phase(enum.Enum):
    """Phases of one mission."""

    CONNECT = "connect"
    PREFLIGHT = "preflight"
    ARM = "arm"
    TAKEOFF = "takeoff"
    GO_TO_START = "go_to_start"
    SETTLE = "settle"
    SWING = "swing"
    HOLD = "hold"
    LAND = "land"
    IDLE = "idle"

    @property
    def is_airborne(self) -> bool:
        """Phases in which the vehicle may be off the ground."""
        return self in AIRBORNE_PHASES


AIRBORNE_PHASES = frozenset(
    {Phase.TAKEOFF, Phase.GO_TO_START, Phase.SETTLE, Phase.SWING, Phase.HOLD, Phase.LAND}
)
ACTIVE_PHASES = frozenset({Phase.TAKEOFF, Phase.GO_TO_START, Phase.SETTLE, Phase.SWING})
"""Airborne phases the companion is actively flying (a failsafe turns them into a hold)."""


class Event(enum.Enum):
    """What can happen between two ticks."""

    LINK_UP = "link_up"
    PREFLIGHT_OK = "preflight_ok"
    ARMED = "armed"
    TAKEOFF_DONE = "takeoff_done"
    AT_START = "at_start"
    SETTLED = "settled"
    SWING_DONE = "swing_done"
    HOLD_DONE = "hold_done"
    LANDED = "landed"
    ABORT = "abort"
    """A failsafe that holds first."""
    ABORT_LAND = "abort_land"
    """A failsafe that lands now."""
    REFUSED = "refused"
    """Refusal before take-off (preflight, arming)."""
    DISARMED = "disarmed"
    """The vehicle disarmed while the companion believed it airborne."""
    REPLAN = "replan"
    """The cable estimate moved since the start point was computed: compute it again."""
    GAVE_UP = "gave_up"
    """Landing not confirmed in time: the companion stops, the autopilot keeps landing."""
    POLICY_FAULT = "policy_fault"
    """The policy produced a non-finite action (or was given a non-finite observation)."""


class AbortReason(enum.Enum):
    """Why a mission stopped early; ``.message`` reads well in a log."""

    MOCAP_STALE = "mocap_stale"
    MOCAP_LOST = "mocap_lost"
    LINK_LOST = "link_lost"
    CABLE_OUT_OF_RANGE = "cable_out_of_range"
    CABLE_UNMEASURED = "cable_unmeasured"
    MASS_RATIO_OUT_OF_RANGE = "mass_ratio_out_of_range"
    TILT_LIMIT = "tilt_limit"
    GEOFENCE = "geofence"
    LEFT_OFFBOARD = "left_offboard"
    VEHICLE_DISARMED = "vehicle_disarmed"
    OPERATOR_STOP = "operator_stop"
    NO_AUTOPILOT = "no_autopilot"
    PREFLIGHT_FAILED = "preflight_failed"
    ARM_FAILED = "arm_failed"
    TIMEOUT = "timeout"
    POLICY_FAULT = "policy_fault"

    @property
    def message(self) -> str:
        """One readable sentence."""
        return _MESSAGES[self]


_MESSAGES: dict[AbortReason, str] = {
    AbortReason.MOCAP_STALE: "motion capture lost the drone: holding on the last good estimate",
    AbortReason.MOCAP_LOST: "motion capture lost the drone for too long: landing",
    AbortReason.LINK_LOST: "MAVLink link to the autopilot lost: the autopilot's offboard-loss failsafe is in charge",
    AbortReason.CABLE_OUT_OF_RANGE: "measured cable length is outside the policy's validity range: refusing to swing",
    AbortReason.CABLE_UNMEASURED: "no valid cable length measurement: refusing to swing",
    AbortReason.MASS_RATIO_OUT_OF_RANGE: "mass ratio is outside the policy's validity range: refusing to fly it",
    AbortReason.TILT_LIMIT: "tilt limit exceeded: holding",
    AbortReason.GEOFENCE: "geofence breached: holding inside the fence",
    AbortReason.LEFT_OFFBOARD: "the autopilot left OFFBOARD on its own: not fighting it, holding then landing",
    AbortReason.VEHICLE_DISARMED: "the vehicle disarmed in flight",
    AbortReason.OPERATOR_STOP: "operator stop (signal): holding, then landing",
    AbortReason.NO_AUTOPILOT: "no autopilot HEARTBEAT (accepted) within the connect timeout: not flying",
    AbortReason.PREFLIGHT_FAILED: "preflight checks failed: not arming",
    AbortReason.ARM_FAILED: "arming or the switch to OFFBOARD failed",
    AbortReason.TIMEOUT: "a phase took too long",
    AbortReason.POLICY_FAULT: "the policy produced a non-finite action: holding, then landing",
}


TRANSITIONS: dict[tuple[Phase, Event], Phase] = {
    (Phase.CONNECT, Event.LINK_UP): Phase.PREFLIGHT,
    (Phase.PREFLIGHT, Event.PREFLIGHT_OK): Phase.ARM,
    (Phase.ARM, Event.ARMED): Phase.TAKEOFF,
    (Phase.TAKEOFF, Event.TAKEOFF_DONE): Phase.GO_TO_START,
    (Phase.GO_TO_START, Event.AT_START): Phase.SETTLE,
    (Phase.SETTLE, Event.SETTLED): Phase.SWING,
    (Phase.SWING, Event.SWING_DONE): Phase.HOLD,
    (Phase.HOLD, Event.HOLD_DONE): Phase.LAND,
    (Phase.LAND, Event.LANDED): Phase.IDLE,
    **{(p, Event.REFUSED): Phase.IDLE for p in (Phase.CONNECT, Phase.PREFLIGHT, Phase.ARM)},
    **{(p, Event.ABORT): Phase.HOLD for p in ACTIVE_PHASES},
    **{(p, Event.ABORT_LAND): Phase.LAND for p in (*ACTIVE_PHASES, Phase.HOLD)},
    **{(p, Event.DISARMED): Phase.IDLE for p in AIRBORNE_PHASES},
    (Phase.LAND, Event.GAVE_UP): Phase.IDLE,
    (Phase.SETTLE, Event.REPLAN): Phase.GO_TO_START,
    (Phase.SWING, Event.POLICY_FAULT): Phase.HOLD,
}
"""The whole phase machine. Anything not listed keeps the phase."""


def next_phase(phase: Phase, event: Event | None) -> Phase:
    """Table look-up; an unlisted pair (or no event) keeps the phase."""
    if event is None:
        return phase
    return TRANSITIONS.get((phase, event), phase)

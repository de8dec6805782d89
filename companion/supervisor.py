"""The safety supervisor: an explicit phase machine, pure and deterministic, on mocap time.

Phases run ``connect -> preflight -> arm -> takeoff -> go_to_start -> settle ->
swing -> hold -> land -> idle``. Each tick (one per mocap frame, or per timer tick
while frames are missing) :func:`supervisor_step` reads an :class:`Observation`
(the estimate, the vehicle's state from its telemetry, results of the commands
the daemon ran), derives at most one :class:`Event` (failsafes first, in a fixed
priority), and looks the next phase up in :data:`TRANSITIONS`, a table
``(phase, event) -> phase``; a pair not in the table leaves the phase unchanged.

Failsafes (each an :class:`AbortReason` with a readable message):

* the drone untracked for ``safety.stale_frames_hold`` frames: hold on the last
  good estimate; untracked for ``safety.stale_s_land`` seconds: land;
* link lost (no autopilot HEARTBEAT for ``link.link_lost_after_s``): hold. The
  setpoints stop arriving, so the autopilot's own offboard-loss failsafe
  (PX4 ``COM_OF_LOSS_T`` then ``COM_OBL_RC_ACT``, checked in preflight) takes
  over; the hold does not end while the link is down, and when it returns the
  companion rejoins: it lands (or sees that the vehicle already has);
* the cable length or the mass ratio outside the policy's validity range: refuse
  to swing (hold, land); the mass ratio is known from the configuration and is
  already refused in preflight;
* tilt beyond ``safety.tilt_max_deg`` + 10 deg or the drone outside the geofence: hold;
* the vehicle leaving OFFBOARD on its own (its failsafe, a pilot): hold without
  fighting it, then land; disarmed in flight: idle;
* SIGINT/SIGTERM (``Observation.stop_requested``): hold, then land.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from companion.estimation import Estimate
from policies.models import G_M_S2

Array = NDArray[np.float64]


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
        return self in _AIRBORNE


_AIRBORNE = frozenset(
    {Phase.TAKEOFF, Phase.GO_TO_START, Phase.SETTLE, Phase.SWING, Phase.HOLD, Phase.LAND}
)
_ACTIVE = frozenset({Phase.TAKEOFF, Phase.GO_TO_START, Phase.SETTLE, Phase.SWING})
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
    GAVE_UP = "gave_up"
    """Landing not confirmed in time: the companion stops, the autopilot keeps landing."""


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
    **{(p, Event.ABORT): Phase.HOLD for p in _ACTIVE},
    **{(p, Event.ABORT_LAND): Phase.LAND for p in (*_ACTIVE, Phase.HOLD)},
    **{(p, Event.DISARMED): Phase.IDLE for p in _AIRBORNE},
    (Phase.LAND, Event.GAVE_UP): Phase.IDLE,
}
"""The whole phase machine. Anything not listed keeps the phase."""


def next_phase(phase: Phase, event: Event | None) -> Phase:
    """Table look-up; an unlisted pair (or no event) keeps the phase."""
    if event is None:
        return phase
    return TRANSITIONS.get((phase, event), phase)


@dataclass(frozen=True, slots=True)
class ValidityRange:
    """The policy's validity ranges (already shrunk by the configured margin)."""

    cable_length_m: tuple[float, float]
    mass_ratio: tuple[float, float]


@dataclass(frozen=True, slots=True)
class SupervisorParams:
    """Fixed inputs of the phase machine (from the configuration and the policy)."""

    validity: ValidityRange
    mass_ratio: float
    axis_ned: Array
    target_load_ned_m: Array
    target_offset_nd: tuple[float, float]
    fence_min_ned_m: Array
    fence_max_ned_m: Array
    takeoff_altitude_m: float = 1.5
    arrive_radius_m: float = 0.05
    arrive_speed_m_s: float = 0.1
    settle_swing_rad: float = 0.02
    """Both swing angles below this for a full swing period (and ``settle_dwell_s``) = settled."""
    settle_dwell_s: float = 0.5
    settle_timeout_s: float = 20.0
    swing_duration_tau: float = 25.0
    hold_s: float = 2.0
    stale_frames_hold: int = 25
    frame_period_s: float = 0.004
    """Nominal mocap period: ``stale_frames_hold`` frames are also that many periods of time
    (ticks without frames each stand for more than one frame)."""
    stale_s_land: float = 1.5
    tilt_breach_rad: float = math.radians(45.0)
    min_cable_confidence: float = 0.5
    connect_timeout_s: float = 10.0
    preflight_timeout_s: float = 20.0
    arm_timeout_s: float = 10.0
    takeoff_timeout_s: float = 20.0
    transfer_timeout_s: float = 30.0
    land_timeout_s: float = 60.0
    g_m_s2: float = G_M_S2

    def start_ned_m(self, cable_length_m: float) -> Array:
        """Drone start: ``target - l (offset_along e_a + offset_down e_z)``."""
        along, down = self.target_offset_nd
        start: Array = self.target_load_ned_m - cable_length_m * (
            along * self.axis_ned + np.array([0.0, 0.0, down])
        )
        return start


@dataclass(frozen=True, slots=True)
class Observation:
    """Everything the supervisor reads at one tick."""

    estimate: Estimate
    link_up: bool
    armed: bool
    in_offboard: bool
    landed: bool
    preflight_ok: bool | None = None
    """Result of the daemon's preflight checks (None = not done)."""
    preflight_message: str = ""
    arm_failed: bool = False
    stop_requested: bool = False
    cable_confidence: float = 1.0


@dataclass(frozen=True, slots=True)
class SupervisorState:
    """The phase machine's memory."""

    phase: Phase = Phase.CONNECT
    phase_since_t_s: float = math.nan
    abort: AbortReason | None = None
    abort_detail: str = ""
    last_good_pos_ned_m: Array | None = None
    last_good_t_s: float = math.nan
    takeoff_ned_m: Array | None = None
    start_ned_m: Array | None = None
    hold_ned_m: Array | None = None
    cable_length_m: float = math.nan
    """Locked when the swing starts (the time scale stays constant during the swing)."""
    settled_since_t_s: float = math.nan
    swing_start_t_s: float = math.nan
    n_ticks: int = 0


@dataclass(frozen=True, slots=True)
class Decision:
    """What a tick decided."""

    phase: Phase
    event: Event | None
    entered: bool
    """The phase changed at this tick."""
    reason: AbortReason | None
    detail: str


def _inside(v: float, lo_hi: tuple[float, float]) -> bool:
    lo, hi = lo_hi
    tol = 1e-9 * max(1.0, abs(lo), abs(hi))  # a range [mu, mu] admits mu written through YAML
    return lo - tol <= v <= hi + tol


def check_validity(
    cable_length_m: float, mass_ratio: float, validity: ValidityRange
) -> tuple[AbortReason, str] | None:
    """None if both parameters are inside the policy's ranges, else the reason and details."""
    lo, hi = validity.mass_ratio
    if not _inside(mass_ratio, validity.mass_ratio):
        return (
            AbortReason.MASS_RATIO_OUT_OF_RANGE,
            f"mass ratio {mass_ratio:.4f} outside [{lo:.4f}, {hi:.4f}]",
        )
    if not math.isfinite(cable_length_m):
        return AbortReason.CABLE_UNMEASURED, "cable length not measured"
    lo, hi = validity.cable_length_m
    if not _inside(cable_length_m, validity.cable_length_m):
        return (
            AbortReason.CABLE_OUT_OF_RANGE,
            f"cable length {cable_length_m:.3f} m outside [{lo:.3f}, {hi:.3f}] m",
        )
    return None


def _cable_for_swing(
    obs: Observation, p: SupervisorParams
) -> tuple[float, tuple[AbortReason, str] | None]:
    est = obs.estimate
    if not est.cable_length_valid or obs.cable_confidence < p.min_cable_confidence:
        return math.nan, (
            AbortReason.CABLE_UNMEASURED,
            f"cable length not valid (confidence {obs.cable_confidence:.2f} < {p.min_cable_confidence:.2f})",
        )
    return est.cable_length_m, check_validity(est.cable_length_m, est.mass_ratio, p.validity)


def _near(pos: Array, target: Array | None, vel: Array, p: SupervisorParams) -> bool:
    if target is None or not np.all(np.isfinite(pos)):
        return False
    return bool(
        np.linalg.norm(pos - target) <= p.arrive_radius_m
        and np.linalg.norm(vel) <= p.arrive_speed_m_s
    )


def _settled(est: Estimate, p: SupervisorParams) -> bool:
    """Both swing angles below the threshold (held for a full period: see :func:`_settle_dwell_s`)."""
    return est.swing_valid and bool(np.all(np.abs(est.swing_rad) < p.settle_swing_rad))


def _settle_dwell_s(est: Estimate, p: SupervisorParams) -> float:
    """A full swing period ``2 pi sqrt(l/g)`` (and at least ``settle_dwell_s``): angles that stay
    small for a whole period mean a small amplitude, without differentiating noisy angles."""
    l = est.cable_length_m if est.cable_length_valid else float(np.mean(p.validity.cable_length_m))
    return max(p.settle_dwell_s, 2.0 * math.pi * math.sqrt(l / p.g_m_s2))


def derive_event(
    s: SupervisorState, obs: Observation, p: SupervisorParams
) -> tuple[Event, AbortReason | None, str] | None:
    """At most one event for this tick, failsafes first in a fixed priority."""
    est, ph, t = obs.estimate, s.phase, obs.estimate.t_s
    since = t - s.phase_since_t_s if math.isfinite(s.phase_since_t_s) else 0.0
    if ph is Phase.IDLE:
        return None
    ground = ph in (Phase.CONNECT, Phase.PREFLIGHT, Phase.ARM)
    # -- operator stop
    if obs.stop_requested:
        if ground:
            return Event.REFUSED, AbortReason.OPERATOR_STOP, "stopped before take-off"
        if ph in _ACTIVE:
            return Event.ABORT, AbortReason.OPERATOR_STOP, ""
    # -- vehicle disarmed while airborne (after the take-off has begun)
    if ph in _AIRBORNE and not obs.armed and obs.link_up:
        if ph is Phase.LAND:
            return Event.LANDED, None, ""
        return Event.DISARMED, AbortReason.VEHICLE_DISARMED, ""
    # -- mocap: hold after N stale frames, land after stale_s_land
    if ph in _AIRBORNE and ph is not Phase.LAND:
        lost_s = t - s.last_good_t_s if est.drone_stale_frames else 0.0
        if est.drone_stale_frames and lost_s >= p.stale_s_land:
            return Event.ABORT_LAND, AbortReason.MOCAP_LOST, f"drone untracked for {lost_s:.2f} s"
        stale_hold = est.drone_stale_frames >= p.stale_frames_hold or (
            est.drone_stale_frames > 0 and lost_s >= p.stale_frames_hold * p.frame_period_s
        )
        if stale_hold and ph in _ACTIVE:
            return (
                Event.ABORT,
                AbortReason.MOCAP_STALE,
                f"{est.drone_stale_frames} frames without the drone",
            )
    # -- link
    if not obs.link_up and ph in _ACTIVE:
        return Event.ABORT, AbortReason.LINK_LOST, ""
    if ph in _ACTIVE and est.drone_valid and est.drone_stale_frames == 0:
        if est.tilt_rad > p.tilt_breach_rad:
            return Event.ABORT, AbortReason.TILT_LIMIT, f"tilt {math.degrees(est.tilt_rad):.1f} deg"
        pos = est.drone_pos_ned_m
        if not bool(np.all((pos >= p.fence_min_ned_m) & (pos <= p.fence_max_ned_m))):
            return Event.ABORT, AbortReason.GEOFENCE, f"drone at {np.round(pos, 3).tolist()}"
        if obs.link_up and not obs.in_offboard and since > 1.0:
            return Event.ABORT, AbortReason.LEFT_OFFBOARD, ""
    # -- progress of the mission
    if ph is Phase.CONNECT:
        if obs.link_up:
            return Event.LINK_UP, None, ""
        if since > p.connect_timeout_s:
            return Event.REFUSED, AbortReason.NO_AUTOPILOT, f"waited {since:.1f} s"
        return None
    if ph is Phase.PREFLIGHT:
        if obs.preflight_ok is False:
            return Event.REFUSED, AbortReason.PREFLIGHT_FAILED, obs.preflight_message
        if obs.link_up and (obs.armed or not obs.landed):
            detail = "the vehicle is already armed or in the air: not taking it over"
            return Event.REFUSED, AbortReason.PREFLIGHT_FAILED, detail
        lo, hi = p.validity.mass_ratio
        if not _inside(est.mass_ratio, p.validity.mass_ratio):
            detail = f"mass ratio {est.mass_ratio:.4f} outside [{lo:.4f}, {hi:.4f}]"
            return Event.REFUSED, AbortReason.MASS_RATIO_OUT_OF_RANGE, detail
        if obs.preflight_ok and est.drone_valid and obs.link_up:
            return Event.PREFLIGHT_OK, None, obs.preflight_message
        if since > p.preflight_timeout_s:
            why = (
                "no drone pose from motion capture"
                if not est.drone_valid
                else "no preflight result"
            )
            return Event.REFUSED, AbortReason.PREFLIGHT_FAILED, why
        return None
    if ph is Phase.ARM:
        if obs.arm_failed:
            return Event.REFUSED, AbortReason.ARM_FAILED, ""
        if since > p.arm_timeout_s:
            return (
                Event.REFUSED,
                AbortReason.TIMEOUT,
                f"arming took more than {p.arm_timeout_s:.0f} s",
            )
        return (Event.ARMED, None, "") if obs.armed and obs.in_offboard else None
    if ph is Phase.TAKEOFF:
        if _near(est.drone_pos_ned_m, s.takeoff_ned_m, est.drone_vel_ned_m_s, p):
            return Event.TAKEOFF_DONE, None, ""
        if since > p.takeoff_timeout_s:
            return Event.ABORT, AbortReason.TIMEOUT, "take-off"
        return None
    if ph is Phase.GO_TO_START:
        if _near(est.drone_pos_ned_m, s.start_ned_m, est.drone_vel_ned_m_s, p):
            return Event.AT_START, None, ""
        if since > p.transfer_timeout_s:
            return Event.ABORT, AbortReason.TIMEOUT, "go to start"
        return None
    if ph is Phase.SETTLE:
        if math.isfinite(s.settled_since_t_s) and t - s.settled_since_t_s >= _settle_dwell_s(
            est, p
        ):
            _, bad = _cable_for_swing(obs, p)
            if bad is not None:
                return Event.ABORT, bad[0], bad[1]
            return Event.SETTLED, None, ""
        if since > p.settle_timeout_s:
            return Event.ABORT, AbortReason.TIMEOUT, "the swing did not settle"
        return None
    if ph is Phase.SWING:
        duration_s = p.swing_duration_tau * math.sqrt(s.cable_length_m / p.g_m_s2)
        return (Event.SWING_DONE, None, "") if t - s.swing_start_t_s >= duration_s else None
    if ph is Phase.HOLD:
        return (Event.HOLD_DONE, None, "") if since >= p.hold_s and obs.link_up else None
    if ph is Phase.LAND:
        if obs.landed and not obs.armed:
            return Event.LANDED, None, ""
        if since > p.land_timeout_s:
            detail = f"landing not confirmed within {p.land_timeout_s:.0f} s: the autopilot keeps landing"
            return Event.GAVE_UP, AbortReason.TIMEOUT, detail
        return None
    return None  # pragma: no cover


def _enter(
    s: SupervisorState, phase: Phase, obs: Observation, p: SupervisorParams
) -> SupervisorState:
    """State updates on entering ``phase``."""
    est, t = obs.estimate, obs.estimate.t_s
    s = replace(s, phase=phase, phase_since_t_s=t, settled_since_t_s=math.nan)
    here = s.last_good_pos_ned_m
    if phase is Phase.TAKEOFF and here is not None:
        s = replace(s, takeoff_ned_m=here - np.array([0.0, 0.0, p.takeoff_altitude_m]))
    elif phase is Phase.GO_TO_START:
        length, bad = _cable_for_swing(obs, p)
        if bad is None:
            s = replace(s, start_ned_m=p.start_ned_m(length), cable_length_m=length)
        else:  # no usable length: the start for the configured one; SETTLE refuses to swing
            s = replace(s, start_ned_m=p.start_ned_m(float(np.mean(p.validity.cable_length_m))))
    elif phase is Phase.SWING:
        s = replace(s, swing_start_t_s=t, cable_length_m=est.cable_length_m)
    elif phase is Phase.HOLD and here is not None:
        s = replace(s, hold_ned_m=here.copy())
    return s


def supervisor_step(
    s: SupervisorState, obs: Observation, p: SupervisorParams
) -> tuple[SupervisorState, Decision]:
    """One tick: the new state and what was decided."""
    est, t = obs.estimate, obs.estimate.t_s
    changes: dict[str, object] = {"n_ticks": s.n_ticks + 1}
    if not math.isfinite(s.phase_since_t_s):
        changes["phase_since_t_s"] = t
    if est.drone_valid and est.drone_stale_frames == 0:
        changes["last_good_pos_ned_m"] = est.drone_pos_ned_m.copy()
        changes["last_good_t_s"] = t
    if s.phase is Phase.SETTLE:
        ok = _settled(est, p) and _near(
            est.drone_pos_ned_m, s.start_ned_m, est.drone_vel_ned_m_s, p
        )
        if not ok:
            changes["settled_since_t_s"] = math.nan
        elif not math.isfinite(s.settled_since_t_s):
            changes["settled_since_t_s"] = t
    s = replace(s, **changes)  # type: ignore[arg-type]  # one copy per tick
    found = derive_event(s, obs, p)
    if found is None:
        return s, Decision(phase=s.phase, event=None, entered=False, reason=None, detail="")
    event, reason, detail = found
    phase = next_phase(s.phase, event)
    entered = phase is not s.phase
    if (
        reason is not None
        and s.abort is None
        and (entered or event in (Event.ABORT, Event.ABORT_LAND))
    ):
        s = replace(s, abort=reason, abort_detail=detail)
    if entered:
        s = _enter(s, phase, obs, p)
    return s, Decision(phase=phase, event=event, entered=entered, reason=reason, detail=detail)

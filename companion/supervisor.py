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
* SIGINT/SIGTERM (``Observation.stop_requested``): hold, then land;
* the policy's action (or its observation) not finite during the swing
  (``Observation.policy_fault``): hold on the current position, then land.

The vocabulary (:class:`Phase`, :class:`Event`, :class:`AbortReason`, :data:`TRANSITIONS`)
lives in :mod:`companion.phases` and is re-exported here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from companion.estimation import Estimate
from companion.phases import (
    ACTIVE_PHASES,
    AIRBORNE_PHASES,
    TRANSITIONS,
    AbortReason,
    Event,
    Phase,
    next_phase,
)
from policies.models import G_M_S2
from policies.smallvec import all_finite, norm

Array = NDArray[np.float64]

__all__ = [
    "TRANSITIONS",
    "AbortReason",
    "Decision",
    "Event",
    "Observation",
    "Phase",
    "SupervisorParams",
    "SupervisorState",
    "ValidityRange",
    "check_validity",
    "derive_event",
    "next_phase",
    "supervisor_step",
]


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
    settle_timeout_periods: float = 0.0
    """The go-to-start and settle timeouts are at least this many swing periods of the measured
    cable (both damp the swing, which decays at the pendulum's pace)."""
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
    max_replans: int = 3
    cable_memory_s: float = 10.0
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
    policy_fault: str = ""
    """Why the policy's sample at this tick was refused (non-finite action or observation;
    '' = none), from :attr:`companion.homogenized.PolicyCommand.fault`."""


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
    replans: int = 0
    """Start points computed again because the cable estimate moved."""
    cable_latched_m: float = math.nan
    """The last usable cable estimate, and when it was seen."""
    cable_latched_t_s: float = math.nan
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


def _usable_cable(obs: Observation, p: SupervisorParams) -> bool:
    est = obs.estimate
    return est.cable_length_valid and obs.cable_confidence >= p.min_cable_confidence


def _cable_for_swing(
    s: SupervisorState, obs: Observation, p: SupervisorParams
) -> tuple[float, tuple[AbortReason, str] | None]:
    """The length to fly: the current estimate if usable, else the last usable one of the
    past ``cable_memory_s`` (a swing estimate loses confidence once the swing is damped)."""
    est = obs.estimate
    if _usable_cable(obs, p):
        length = est.cable_length_m
    elif math.isfinite(s.cable_latched_m) and est.t_s - s.cable_latched_t_s <= p.cable_memory_s:
        length = s.cable_latched_m
    else:
        return math.nan, (
            AbortReason.CABLE_UNMEASURED,
            f"cable length not valid (confidence {obs.cable_confidence:.2f} < {p.min_cable_confidence:.2f})",
        )
    return length, check_validity(length, est.mass_ratio, p.validity)


def _near(pos: Array, target: Array | None, vel: Array, p: SupervisorParams) -> bool:
    if target is None or not all_finite(pos):
        return False
    return norm(pos - target) <= p.arrive_radius_m and norm(vel) <= p.arrive_speed_m_s


def _settled(est: Estimate, p: SupervisorParams) -> bool:
    """Both swing angles below the threshold (held for a full period: see :func:`_settle_dwell_s`)."""
    return est.swing_valid and bool(np.all(np.abs(est.swing_rad) < p.settle_swing_rad))


def _swing_period_s(s: SupervisorState, p: SupervisorParams) -> float:
    """``2 pi sqrt(l/g)`` of the cable the mission flies (0 while none is known)."""
    l_m = s.cable_length_m if math.isfinite(s.cable_length_m) and s.cable_length_m > 0 else 0.0
    return 2.0 * math.pi * math.sqrt(l_m / p.g_m_s2)


def _settle_dwell_s(est: Estimate, p: SupervisorParams) -> float:
    """A full swing period ``2 pi sqrt(l/g)`` (and at least ``settle_dwell_s``): angles that stay
    small for a whole period mean a small amplitude, without differentiating noisy angles."""
    l = est.cable_length_m if est.cable_length_valid else float(np.mean(p.validity.cable_length_m))
    return max(p.settle_dwell_s, 2.0 * math.pi * math.sqrt(l / p.g_m_s2))


def _inside_box(pos: Array, lo: Array, hi: Array) -> bool:
    """``np.all((pos >= lo) & (pos <= hi))`` of NED 3-vectors, on floats (NaN is outside)."""
    (x, y, z), (x0, y0, z0), (x1, y1, z1) = pos.tolist(), lo.tolist(), hi.tolist()
    return bool(x0 <= x <= x1 and y0 <= y <= y1 and z0 <= z <= z1)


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
        if ph in ACTIVE_PHASES:
            return Event.ABORT, AbortReason.OPERATOR_STOP, ""
    # -- vehicle disarmed while airborne (after the take-off has begun)
    if ph in AIRBORNE_PHASES and not obs.armed and obs.link_up:
        if ph is Phase.LAND:
            return Event.LANDED, None, ""
        return Event.DISARMED, AbortReason.VEHICLE_DISARMED, ""
    # -- mocap: hold after N stale frames, land after stale_s_land. An active phase always
    # holds first, even when the first tick that sees the outage already finds it longer than
    # stale_s_land (ticks come on the autopilot's clock, which may jump): hold, then land.
    if ph in AIRBORNE_PHASES and ph is not Phase.LAND:
        lost_s = t - s.last_good_t_s if est.drone_stale_frames else 0.0
        stale_hold = est.drone_stale_frames >= p.stale_frames_hold or (
            est.drone_stale_frames > 0 and lost_s >= p.stale_frames_hold * p.frame_period_s
        )
        if stale_hold and ph in ACTIVE_PHASES:
            return (
                Event.ABORT,
                AbortReason.MOCAP_STALE,
                f"{est.drone_stale_frames} frames without the drone",
            )
        if est.drone_stale_frames and lost_s >= p.stale_s_land:
            return Event.ABORT_LAND, AbortReason.MOCAP_LOST, f"drone untracked for {lost_s:.2f} s"
    # -- link
    if not obs.link_up and ph in ACTIVE_PHASES:
        return Event.ABORT, AbortReason.LINK_LOST, ""
    # -- the policy's output
    if obs.policy_fault and ph is Phase.SWING:
        return Event.POLICY_FAULT, AbortReason.POLICY_FAULT, obs.policy_fault
    if ph in ACTIVE_PHASES and est.drone_valid and est.drone_stale_frames == 0:
        if est.tilt_rad > p.tilt_breach_rad:
            return Event.ABORT, AbortReason.TILT_LIMIT, f"tilt {math.degrees(est.tilt_rad):.1f} deg"
        pos = est.drone_pos_ned_m
        if not _inside_box(pos, p.fence_min_ned_m, p.fence_max_ned_m):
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
        start = s.start_ned_m
        if start is not None and not bool(
            np.all((start >= p.fence_min_ned_m) & (start <= p.fence_max_ned_m))
        ):
            detail = f"the start point {np.round(start, 3).tolist()} for l = {s.cable_length_m:.3f} m is outside the fence"
            return Event.ABORT, AbortReason.GEOFENCE, detail
        if _near(est.drone_pos_ned_m, s.start_ned_m, est.drone_vel_ned_m_s, p):
            return Event.AT_START, None, ""
        if since > max(p.transfer_timeout_s, p.settle_timeout_periods * _swing_period_s(s, p)):
            return Event.ABORT, AbortReason.TIMEOUT, "go to start"
        return None
    if ph is Phase.SETTLE:
        if math.isfinite(s.settled_since_t_s) and t - s.settled_since_t_s >= _settle_dwell_s(
            est, p
        ):
            length, bad = _cable_for_swing(s, obs, p)
            if bad is None and not (abs(length - s.cable_length_m) <= max(0.01, 0.02 * length)):
                if s.replans >= p.max_replans:
                    detail = f"cable estimate still moving after {s.replans} new start points"
                    return Event.ABORT, AbortReason.CABLE_UNMEASURED, detail
                detail = f"cable {s.cable_length_m:.3f} -> {length:.3f} m: new start point"
                return Event.REPLAN, None, detail
            if bad is not None:
                return Event.ABORT, bad[0], bad[1]
            return Event.SETTLED, None, ""
        if since > max(p.settle_timeout_s, p.settle_timeout_periods * _swing_period_s(s, p)):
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
    t = obs.estimate.t_s
    s = replace(s, phase=phase, phase_since_t_s=t, settled_since_t_s=math.nan)
    here = s.last_good_pos_ned_m
    if phase is Phase.TAKEOFF and here is not None:
        s = replace(s, takeoff_ned_m=here - np.array([0.0, 0.0, p.takeoff_altitude_m]))
    elif phase is Phase.GO_TO_START:
        length, bad = _cable_for_swing(s, obs, p)
        replans = s.replans + (1 if s.start_ned_m is not None else 0)
        if bad is None:
            s = replace(
                s, start_ned_m=p.start_ned_m(length), cable_length_m=length, replans=replans
            )
        else:  # no usable length yet: settle here; SETTLE plans again or refuses to swing
            start = here.copy() if here is not None else s.takeoff_ned_m
            s = replace(s, start_ned_m=start, cable_length_m=math.nan, replans=replans)
    elif phase is Phase.SWING:
        length, _ = _cable_for_swing(s, obs, p)
        s = replace(s, swing_start_t_s=t, cable_length_m=length)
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
    if _usable_cable(obs, p):
        changes["cable_latched_m"] = est.cable_length_m
        changes["cable_latched_t_s"] = t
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

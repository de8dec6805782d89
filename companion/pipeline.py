"""One frame through the whole companion: estimate -> supervisor -> policy -> setpoint.

:class:`FlightPipeline` is synchronous and deterministic: it reads one
:class:`FrameInput` (a mocap frame, or a tick while frames are missing) and the
vehicle's state (:class:`VehicleView`), and returns exactly one setpoint
(:class:`StepOutput`), stamped with the frame's time. The async shell
(:mod:`companion.daemon`) feeds it, sends its setpoint, runs the slow commands
(preflight, arm, land) that the phase asks for, and reports their results back
through :attr:`FlightPipeline.commands`.

Per phase: on the ground (connect, preflight, arm, idle) and while landing, an
explicit position hold where the drone is (zero velocity before it was ever
seen); take-off, go-to-start and settle follow a velocity-limited reference
(:func:`companion.setpoints.transfer_accel`) with the swing actively damped on the
way and at the start; the swing flies the homogenized policy; hold is a
position-only hold at the supervisor's hold point. While no cable length is known yet
(the dynamic estimator needs a swing), settle excites the pendulum at its expected
frequency instead of damping it. Every position target passes
the geofence clamp and the tilt limit. During the swing the policy is sampled before
the supervisor's tick: a non-finite action or observation is never flown (counted in
:attr:`FlightPipeline.policy_faults`, logged, :attr:`StepOutput.policy_fault`) and the
supervisor aborts the swing at that tick (``POLICY_FAULT``: hold, then land).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from companion.config import CompanionConfig, ControlMode
from companion.estimation import Estimate, EstimationParams
from companion.estimator import CableSource, Estimator
from companion.homogenized import PolicyCommand, PolicyRunner, SwingState
from companion.setpoints import (
    AttitudeParams,
    AttitudeTarget,
    Limits,
    PositionTarget,
    Reference,
    Setpoint,
    TransferGains,
    attitude_setpoint,
    hold_setpoint,
    limit_position_target,
    reference_step,
    swing_damping_accel,
    swing_reference_accel,
    trajectory_setpoint,
    transfer_accel,
    transfer_gains_for,
)
from companion.supervisor import (
    AbortReason,
    Decision,
    Observation,
    Phase,
    SupervisorParams,
    SupervisorState,
    supervisor_step,
)
from policies.models import G_M_S2
from policies.smallvec import all_finite

Array = NDArray[np.float64]
log = logging.getLogger(__name__)
PHASE_INDEX = {p: i for i, p in enumerate(Phase)}
EXCITE_ACC_M_S2 = 0.4
"""Amplitude of the swing excitation while no cable length is known (about 2 deg at 0.5 m)."""
ABORT_INDEX = {r: i for i, r in enumerate(AbortReason)}
FRAMELOG_COLUMNS = (
    "t_s", "frame", "synthetic", "phase", "abort",
    "drone_x_m", "drone_y_m", "drone_z_m", "drone_vx_m_s", "drone_vy_m_s", "drone_vz_m_s",
    "load_x_m", "load_y_m", "load_z_m", "tilt_rad",
    "swing_rad", "swing_across_rad", "swing_rate_rad_s", "swing_across_rate_rad_s",
    "cable_m", "cable_geometric_m", "cable_dynamic_m", "cable_valid", "drone_stale", "load_stale",
    "z0", "z1", "z2", "z3", "u_nd", "accel_cmd_m_s2", "force_cmd_n", "sampled",
    "sp_x_m", "sp_y_m", "sp_z_m", "sp_vx_m_s", "sp_vy_m_s", "sp_vz_m_s",
    "sp_ax_m_s2", "sp_ay_m_s2", "sp_az_m_s2", "sp_qw", "sp_qx", "sp_qy", "sp_qz", "sp_thrust_nd",
    "compute_s",
)  # fmt: skip
_OBSERVATION_COLUMNS = ("z0", "z1", "z2", "z3")


@dataclass(frozen=True, slots=True)
class FrameInput:
    """One frame, already in NED; ``None`` for an untracked body."""

    t_s: float
    """Mocap time of the frame (or of the tick, for a synthetic one)."""
    frame_number: int
    drone_pos_ned_m: Array | None
    drone_q_wxyz: Array | None
    load_pos_ned_m: Array | None
    is_synthetic: bool = False
    """A tick while no frame arrived (nothing tracked)."""


@dataclass(frozen=True, slots=True)
class VehicleView:
    """The autopilot's state as the link last heard it."""

    link_up: bool
    armed: bool
    in_offboard: bool
    landed: bool


@dataclass
class CommandResults:
    """Results of the async commands, written by the daemon, read at the next frame."""

    preflight_ok: bool | None = None
    preflight_message: str = ""
    arm_failed: bool = False
    stop_requested: bool = False


@dataclass(frozen=True, slots=True)
class StepOutput:
    """What one frame produced."""

    t_s: float
    time_boot_ms: int
    setpoint: Setpoint
    decision: Decision
    estimate: Estimate
    policy: PolicyCommand | None
    policy_fault: str = ""
    """The policy's sample at this frame was refused (non-finite): why ('' = none)."""


def yaw_of(q_wxyz: Array) -> float:
    """Heading (rad) of a body-to-NED quaternion."""
    w, x, y, z = (float(c) for c in q_wxyz)
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def supervisor_params_from(cfg: CompanionConfig, runner: PolicyRunner) -> SupervisorParams:
    """The phase machine's parameters from the configuration and the policy's validity."""
    m, s = cfg.mission, cfg.safety
    return SupervisorParams(
        validity=runner.validity_range(s.validity_margin),
        mass_ratio=cfg.vehicle.mass_ratio,
        axis_ned=np.array(m.axis_unit_ned),
        target_load_ned_m=np.array(m.target_load_ned_m),
        target_offset_nd=m.target_offset_nd,
        fence_min_ned_m=np.array(s.geofence.min_ned_m),
        fence_max_ned_m=np.array(s.geofence.max_ned_m),
        takeoff_altitude_m=cfg.vehicle.takeoff_altitude_m,
        arrive_radius_m=m.arrive_radius_m,
        settle_swing_rad=m.settle_swing_rad,
        settle_dwell_s=m.settle_dwell_s,
        settle_timeout_s=m.settle_timeout_s,
        settle_timeout_periods=m.settle_timeout_periods,
        swing_duration_tau=m.swing_duration_tau,
        hold_s=m.hold_s,
        stale_frames_hold=s.stale_frames_hold,
        frame_period_s=cfg.mocap.period_s,
        connect_timeout_s=cfg.link.connect_timeout_s,
        preflight_timeout_s=cfg.link.connect_timeout_s + cfg.mocap.first_frame_timeout_s + 10.0,
        stale_s_land=s.stale_s_land,
        tilt_breach_rad=math.radians(s.tilt_max_deg + 10.0),
        min_cable_confidence=s.min_cable_confidence,
        takeoff_timeout_s=3.0 * cfg.vehicle.takeoff_altitude_m / cfg.vehicle.takeoff_speed_m_s
        + 10.0,
    )


@dataclass
class _Memory:
    ref: Reference | None = None
    acc_ned_m_s2: Array = field(default_factory=lambda: np.zeros(3))
    swing: SwingState | None = None
    yaw_rad: float = 0.0
    last_policy: PolicyCommand | None = None


class FlightPipeline:
    """See the module docstring."""

    def __init__(self, cfg: CompanionConfig, runner: PolicyRunner, cable: CableSource) -> None:
        self.cfg = cfg
        self.runner = runner
        v, s = cfg.vehicle, cfg.safety
        self.axis_ned = np.array(cfg.mission.axis_unit_ned)
        self.estimator = Estimator(
            EstimationParams(
                swing_axis_ned=self.axis_ned,
                attachment_offset_body_m=np.array(v.attachment_offset_body_m),
                mass_ratio=v.mass_ratio,
                configured_cable_length_m=v.cable_length_m,
                min_cable_confidence=s.min_cable_confidence,
            ),
            cable,
        )
        self.params = supervisor_params_from(cfg, runner)
        self.limits = Limits(
            fence_min_ned_m=np.array(s.geofence.min_ned_m),
            fence_max_ned_m=np.array(s.geofence.max_ned_m),
            margin_m=s.geofence_margin_m,
            tilt_max_rad=math.radians(s.tilt_max_deg),
        )
        self.takeoff_gains = TransferGains(
            max_speed_m_s=v.takeoff_speed_m_s, max_acc_m_s2=2.0, swing_damping=0.0
        )
        self.transfer_gains = TransferGains(max_speed_m_s=v.max_speed_m_s, max_acc_m_s2=2.5)
        self.attitude = AttitudeParams(
            M_kg=v.drone_mass_kg, m_kg=v.load_mass_kg, hover_thrust_nd=v.hover_thrust_nd
        )
        policy_target = runner.target_offset_nd
        if policy_target is not None and not np.allclose(
            policy_target, cfg.mission.target_offset_nd, atol=1e-6
        ):
            # A calibrated offset (the policy's measured first-swing point, policies.landing)
            # differs a little on purpose; a large difference is most likely a wrong config.
            gap = float(np.linalg.norm(np.subtract(policy_target, cfg.mission.target_offset_nd)))
            log.log(
                logging.WARNING if gap > 0.25 else logging.INFO,
                "mission.target_offset_nd %s differs from the policy's trained target %s by %.3f l: "
                "the start is placed for mission.target_offset_nd",
                cfg.mission.target_offset_nd,
                policy_target,
                gap,
            )
        self.supervisor = SupervisorState()
        self.commands = CommandResults()
        self._mem = _Memory()
        self.policy_faults = 0
        """Policy samples refused because the action or the observation was not finite."""
        self._policy_fault_pending = ""

    @property
    def phase(self) -> Phase:
        """The current phase."""
        return self.supervisor.phase

    def finish(self, inp: FrameInput) -> None:
        """Work that may wait until the setpoint has left: the cable estimators."""
        if not inp.is_synthetic:
            self.estimator.update_cable(
                inp.t_s, inp.drone_pos_ned_m, inp.drone_q_wxyz, inp.load_pos_ned_m
            )

    def step(self, inp: FrameInput, vehicle: VehicleView) -> StepOutput:
        """One frame: exactly one setpoint, stamped ``time_boot_ms = round(t_s * 1000)``."""
        est = self.estimator.update(
            inp.t_s, inp.drone_pos_ned_m, inp.drone_q_wxyz, inp.load_pos_ned_m
        )
        # the swing's policy is sampled before the supervisor, which aborts at this very tick
        # when the sample is not finite (POLICY_FAULT: hold, then land)
        sample = None
        if self.supervisor.phase is Phase.SWING and self._mem.swing is not None:
            sample = self._sample_policy(est)
        fault = self._policy_fault_pending or (sample[1].fault if sample is not None else "")
        self._policy_fault_pending = ""
        c = self.commands
        obs = Observation(
            estimate=est,
            link_up=vehicle.link_up,
            armed=vehicle.armed,
            in_offboard=vehicle.in_offboard,
            landed=vehicle.landed,
            preflight_ok=c.preflight_ok,
            preflight_message=c.preflight_message,
            arm_failed=c.arm_failed,
            stop_requested=c.stop_requested,
            cable_confidence=self.estimator.last_cable.confidence,
            policy_fault=fault,
        )
        self.supervisor, decision = supervisor_step(self.supervisor, obs, self.params)
        if decision.entered:
            self._on_enter(decision.phase, est)
        setpoint, policy = self._setpoint(est, sample)
        # this frame's sample: taken before the supervisor, or (the swing's first) after it
        taken = sample[1] if sample is not None else policy
        return StepOutput(
            t_s=inp.t_s,
            time_boot_ms=max(0, round(inp.t_s * 1000.0)) & 0xFFFFFFFF,
            setpoint=setpoint,
            decision=decision,
            estimate=est,
            policy=policy,
            policy_fault=taken.fault if taken is not None else "",
        )

    def _sample_policy(self, est: Estimate) -> tuple[SwingState, PolicyCommand]:
        """The policy at this frame (a sample when one is due); a refused sample counted, logged."""
        mem, s = self._mem, self.supervisor
        assert mem.swing is not None and s.start_ned_m is not None
        offset = self.params.target_load_ned_m - s.start_ned_m
        target_m = (float(np.dot(offset, self.axis_ned)), float(offset[2]))
        state, cmd = self.runner.step(mem.swing, est, self.axis_ned, target_m)
        if cmd.fault:
            self.policy_faults += 1
            log.error("policy %s at t = %.3f s: %s", self.runner.manifest.name, est.t_s, cmd.fault)
        return state, cmd

    # ---------------------------------------------------------------- phases

    def _here(self, est: Estimate) -> Array | None:
        if est.drone_valid and all_finite(est.drone_pos_ned_m):
            return est.drone_pos_ned_m
        return self.supervisor.last_good_pos_ned_m

    def _on_enter(self, phase: Phase, est: Estimate) -> None:
        mem, s, t = self._mem, self.supervisor, est.t_s
        if phase is Phase.TAKEOFF:
            here = self._here(est)
            pos = here.copy() if here is not None else np.zeros(3)
            mem.ref = Reference(pos, np.zeros(3), t)
            mem.acc_ned_m_s2 = np.zeros(3)
            mem.yaw_rad = yaw_of(est.drone_q_wxyz)
        elif phase is Phase.SWING:
            assert s.start_ned_m is not None
            mem.swing = self.runner.begin(t, s.start_ned_m, s.cable_length_m)
        elif phase is Phase.HOLD:
            hold = s.hold_ned_m if s.hold_ned_m is not None else self._here(est)
            if hold is not None:
                mem.ref = Reference(hold.copy(), np.zeros(3), t)
            mem.acc_ned_m_s2 = np.zeros(3)
            mem.swing = None

    def _advance(self, t_s: float) -> Reference:
        mem = self._mem
        assert mem.ref is not None
        mem.ref = reference_step(mem.ref, mem.acc_ned_m_s2, t_s)
        return mem.ref

    def _setpoint(
        self, est: Estimate, sample: tuple[SwingState, PolicyCommand] | None = None
    ) -> tuple[Setpoint, PolicyCommand | None]:
        phase, mem, s = self.supervisor.phase, self._mem, self.supervisor
        t = est.t_s
        if (
            phase in (Phase.TAKEOFF, Phase.GO_TO_START, Phase.SETTLE, Phase.SWING)
            and mem.ref is None
        ):
            here = self._here(est)
            mem.ref = Reference(here.copy() if here is not None else np.zeros(3), np.zeros(3), t)
        if phase is Phase.TAKEOFF:
            ref = self._advance(t)
            target = s.takeoff_ned_m if s.takeoff_ned_m is not None else ref.pos_ned_m
            mem.acc_ned_m_s2 = transfer_accel(ref, target, self.takeoff_gains)
            return self._position(ref), None
        if phase in (Phase.GO_TO_START, Phase.SETTLE):
            ref = self._advance(t)
            assert s.start_ned_m is not None
            extra = None
            l_cfg = self.cfg.vehicle.cable_length_m
            l_now = est.cable_length_m if est.cable_length_valid else l_cfg
            if phase is Phase.SETTLE and not est.cable_length_valid:
                # no cable length yet (the dynamic estimator needs a swing): excite the
                # pendulum at its expected frequency until the estimate is valid
                omega = math.sqrt(G_M_S2 / l_cfg)
                extra = EXCITE_ACC_M_S2 * math.sin(omega * (t - s.phase_since_t_s)) * self.axis_ned
            elif est.swing_valid:
                extra = swing_damping_accel(
                    est.swing_rate_rad_s, self.axis_ned, l_now, self.transfer_gains.swing_damping
                )
            gains = transfer_gains_for(self.transfer_gains, l_now)
            mem.acc_ned_m_s2 = transfer_accel(ref, s.start_ned_m, gains, extra)
            return self._position(ref), None
        if phase is Phase.SWING and mem.swing is not None:
            return self._swing(est, sample)
        if phase is Phase.HOLD and mem.ref is not None:
            return hold_setpoint(mem.ref.pos_ned_m, mem.yaw_rad, self.limits), None
        here = self._here(est)
        if here is None:  # never seen the drone: hold still wherever it is
            return PositionTarget(None, np.zeros(3), None, mem.yaw_rad, True), None
        return hold_setpoint(here, mem.yaw_rad, self.limits), None

    def _position(self, ref: Reference) -> PositionTarget:
        sp = trajectory_setpoint(ref, self._mem.acc_ned_m_s2, self._mem.yaw_rad)
        return limit_position_target(sp, self.limits)

    def _swing(
        self, est: Estimate, sample: tuple[SwingState, PolicyCommand] | None
    ) -> tuple[Setpoint, PolicyCommand]:
        mem, s = self._mem, self.supervisor
        assert s.start_ned_m is not None
        mem.swing, cmd = sample if sample is not None else self._sample_policy(est)
        mem.last_policy = cmd
        if cmd.fault:  # the swing's first sample: hold here now, the supervisor aborts next tick
            self._policy_fault_pending = cmd.fault
            here = self._here(est)
            if here is not None:
                return hold_setpoint(here, mem.yaw_rad, self.limits), cmd
        ref = self._advance(est.t_s)
        acc = swing_reference_accel(cmd.accel_m_s2, self.axis_ned, ref, s.start_ned_m)
        mem.acc_ned_m_s2 = acc
        if self.cfg.policy.mode is ControlMode.ATTITUDE and est.drone_vel_valid:
            att: AttitudeTarget = attitude_setpoint(
                cmd.force_n,
                self.axis_ned,
                ref,
                est.drone_pos_ned_m,
                est.drone_vel_ned_m_s,
                mem.yaw_rad,
                self.attitude,
                self.limits,
            )
            return att, cmd
        return self._position(ref), cmd


def step_row(
    out: StepOutput, frame_number: int, synthetic: bool, compute_s: float
) -> dict[str, float]:
    """One per-frame log row (see :data:`FRAMELOG_COLUMNS`)."""
    e, d, sp, pol = out.estimate, out.decision, out.setpoint, out.policy
    row: dict[str, float] = {
        "t_s": out.t_s, "frame": float(frame_number), "synthetic": float(synthetic),
        "phase": float(PHASE_INDEX[d.phase]),
        "abort": float(-1 if d.reason is None else ABORT_INDEX[d.reason]),
        "tilt_rad": e.tilt_rad, "cable_m": e.cable_length_m, "cable_geometric_m": e.cable_length_geometric_m,
        "cable_dynamic_m": e.cable_length_dynamic_m, "cable_valid": float(e.cable_length_valid),
        "drone_stale": float(e.drone_stale_frames), "load_stale": float(e.load_stale_frames),
        "swing_rad": e.swing_rad[0], "swing_across_rad": e.swing_rad[1],
        "swing_rate_rad_s": e.swing_rate_rad_s[0], "swing_across_rate_rad_s": e.swing_rate_rad_s[1],
        "compute_s": compute_s,
    }  # fmt: skip
    # the names spelt out and the values by .tolist(): no f-string and no numpy scalar per value
    row["drone_x_m"], row["drone_y_m"], row["drone_z_m"] = e.drone_pos_ned_m.tolist()
    row["drone_vx_m_s"], row["drone_vy_m_s"], row["drone_vz_m_s"] = e.drone_vel_ned_m_s.tolist()
    row["load_x_m"], row["load_y_m"], row["load_z_m"] = e.load_pos_ned_m.tolist()
    if pol is not None:
        for name, v in zip(_OBSERVATION_COLUMNS, pol.observation[:4], strict=False):
            row[name] = float(v)
        row.update(
            u_nd=pol.u_nd,
            accel_cmd_m_s2=pol.accel_m_s2,
            force_cmd_n=pol.force_n,
            sampled=float(pol.sampled),
        )
    if isinstance(sp, PositionTarget):
        if sp.pos_ned_m is not None:
            row["sp_x_m"], row["sp_y_m"], row["sp_z_m"] = sp.pos_ned_m.tolist()
        if sp.vel_ned_m_s is not None:
            row["sp_vx_m_s"], row["sp_vy_m_s"], row["sp_vz_m_s"] = sp.vel_ned_m_s.tolist()
        if sp.acc_ned_m_s2 is not None:
            row["sp_ax_m_s2"], row["sp_ay_m_s2"], row["sp_az_m_s2"] = sp.acc_ned_m_s2.tolist()
    elif isinstance(sp, AttitudeTarget):
        row["sp_qw"], row["sp_qx"], row["sp_qy"], row["sp_qz"] = sp.q_wxyz.tolist()
        row["sp_thrust_nd"] = sp.thrust_nd
    return row

"""The supervisor's phase machine: the table itself, a nominal mission, and every failsafe."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from companion.supervisor import (
    TRANSITIONS,
    AbortReason,
    Event,
    Observation,
    Phase,
    SupervisorParams,
    SupervisorState,
    check_validity,
    next_phase,
    supervisor_step,
)
from tests.companion.conftest import make_estimate, make_supervisor_params

DT = 0.004
START = np.array([0.0, 0.0, -1.5])


# --------------------------------------------------------------------------- the table

EXPECTED_TABLE = [
    (Phase.CONNECT, Event.LINK_UP, Phase.PREFLIGHT),
    (Phase.PREFLIGHT, Event.PREFLIGHT_OK, Phase.ARM),
    (Phase.ARM, Event.ARMED, Phase.TAKEOFF),
    (Phase.TAKEOFF, Event.TAKEOFF_DONE, Phase.GO_TO_START),
    (Phase.GO_TO_START, Event.AT_START, Phase.SETTLE),
    (Phase.SETTLE, Event.SETTLED, Phase.SWING),
    (Phase.SWING, Event.SWING_DONE, Phase.HOLD),
    (Phase.HOLD, Event.HOLD_DONE, Phase.LAND),
    (Phase.LAND, Event.LANDED, Phase.IDLE),
    (Phase.CONNECT, Event.REFUSED, Phase.IDLE),
    (Phase.PREFLIGHT, Event.REFUSED, Phase.IDLE),
    (Phase.ARM, Event.REFUSED, Phase.IDLE),
    (Phase.TAKEOFF, Event.ABORT, Phase.HOLD),
    (Phase.GO_TO_START, Event.ABORT, Phase.HOLD),
    (Phase.SETTLE, Event.ABORT, Phase.HOLD),
    (Phase.SWING, Event.ABORT, Phase.HOLD),
    (Phase.TAKEOFF, Event.ABORT_LAND, Phase.LAND),
    (Phase.GO_TO_START, Event.ABORT_LAND, Phase.LAND),
    (Phase.SETTLE, Event.ABORT_LAND, Phase.LAND),
    (Phase.SWING, Event.ABORT_LAND, Phase.LAND),
    (Phase.HOLD, Event.ABORT_LAND, Phase.LAND),
    (Phase.TAKEOFF, Event.DISARMED, Phase.IDLE),
    (Phase.GO_TO_START, Event.DISARMED, Phase.IDLE),
    (Phase.SETTLE, Event.DISARMED, Phase.IDLE),
    (Phase.SWING, Event.DISARMED, Phase.IDLE),
    (Phase.HOLD, Event.DISARMED, Phase.IDLE),
    (Phase.LAND, Event.DISARMED, Phase.IDLE),
    (Phase.LAND, Event.GAVE_UP, Phase.IDLE),
    (Phase.SETTLE, Event.REPLAN, Phase.GO_TO_START),
    (Phase.SWING, Event.POLICY_FAULT, Phase.HOLD),
]


@pytest.mark.parametrize(("phase", "event", "expected"), EXPECTED_TABLE)
def test_table_rows(phase: Phase, event: Event, expected: Phase) -> None:
    assert next_phase(phase, event) is expected


def test_the_table_has_exactly_these_rows() -> None:
    assert {(p, e): n for p, e, n in EXPECTED_TABLE} == TRANSITIONS


@pytest.mark.parametrize("phase", list(Phase))
@pytest.mark.parametrize("event", list(Event))
def test_unlisted_pairs_keep_the_phase(phase: Phase, event: Event) -> None:
    if (phase, event) not in TRANSITIONS:
        assert next_phase(phase, event) is phase
    assert next_phase(phase, None) is phase
    if phase is Phase.IDLE:
        assert next_phase(phase, event) is Phase.IDLE  # idle is final


def test_abort_reasons_read_well() -> None:
    messages = [reason.message for reason in AbortReason]
    assert all(len(m) > 15 for m in messages)
    assert len(set(messages)) == len(messages)


# --------------------------------------------------------------------------- helpers


def obs(t: float, **kw: object) -> Observation:
    est_keys = {
        "pos",
        "vel",
        "swing",
        "swing_rate",
        "cable_length_m",
        "cable_valid",
        "mass_ratio",
        "tilt_rad",
        "stale",
        "swing_valid",
    }
    est = make_estimate(t, **{k: v for k, v in kw.items() if k in est_keys})  # type: ignore[arg-type]
    base: dict[str, object] = {"link_up": True, "armed": True, "in_offboard": True, "landed": False}
    base.update({k: v for k, v in kw.items() if k not in est_keys})
    return Observation(estimate=est, **base)  # type: ignore[arg-type]


def in_phase(phase: Phase, t: float = 0.0, **kw: object) -> SupervisorState:
    s = SupervisorState(
        phase=phase,
        phase_since_t_s=t,
        last_good_pos_ned_m=START.copy(),
        last_good_t_s=t,
        takeoff_ned_m=START.copy(),
        start_ned_m=START.copy(),
        hold_ned_m=START.copy(),
        cable_length_m=0.5,
        swing_start_t_s=t,
    )
    return replace(s, **kw)  # type: ignore[arg-type]


def run(
    s: SupervisorState, p: SupervisorParams, t0: float, n: int, **kw: object
) -> tuple[SupervisorState, list[Phase]]:
    phases = []
    for k in range(n):
        s, d = supervisor_step(s, obs(t0 + k * DT, **kw), p)
        phases.append(d.phase)
    return s, phases


# --------------------------------------------------------------------------- nominal


def test_nominal_mission_walks_every_phase_in_order(sup_params: SupervisorParams) -> None:
    p = sup_params
    s = SupervisorState()
    seen = [s.phase]
    t = 0.0

    def tick(**kw: object) -> None:
        nonlocal s, t
        s, d = supervisor_step(s, obs(t, **kw), p)
        t += DT
        if d.phase is not seen[-1]:
            seen.append(d.phase)

    ground = {"pos": (0.0, 0.0, 0.0), "armed": False, "in_offboard": False, "landed": True}
    tick(link_up=False, **{k: v for k, v in ground.items()})
    assert s.phase is Phase.CONNECT
    tick(**ground)  # link up
    tick(preflight_ok=None, **ground)  # preflight pending
    assert s.phase is Phase.PREFLIGHT
    tick(preflight_ok=True, **ground)
    assert s.phase is Phase.ARM
    tick(pos=(0.0, 0.0, 0.0), landed=True)  # armed + offboard
    assert s.phase is Phase.TAKEOFF
    np.testing.assert_allclose(s.takeoff_ned_m, [0.0, 0.0, -1.5])
    tick(pos=(0.0, 0.0, -0.7))
    assert s.phase is Phase.TAKEOFF
    tick(pos=(0.0, 0.0, -1.49))
    assert s.phase is Phase.GO_TO_START
    np.testing.assert_allclose(s.start_ned_m, START, atol=1e-12)  # from the measured 0.5 m cable
    tick(pos=(0.0, 0.0, -1.5))
    assert s.phase is Phase.SETTLE
    tick(swing=(0.1, 0.0))  # still swinging
    period_s = 2.0 * math.pi * math.sqrt(0.5 / 9.81)  # angles small for a full period
    for _ in range(int(period_s / DT) - 5):
        tick()
    assert s.phase is Phase.SETTLE
    for _ in range(10):
        tick()
    assert s.phase is Phase.SWING
    assert s.cable_length_m == 0.5
    duration = p.swing_duration_tau * math.sqrt(0.5 / 9.81)
    for _ in range(int(duration / DT) + 2):
        tick(pos=(0.5, 0.0, -1.5))
    assert s.phase is Phase.HOLD
    np.testing.assert_allclose(s.hold_ned_m, [0.5, 0.0, -1.5])
    for _ in range(int(p.hold_s / DT) + 2):
        tick(pos=(0.5, 0.0, -1.5))
    assert s.phase is Phase.LAND
    tick(pos=(0.5, 0.0, 0.0), landed=True, armed=True)
    assert s.phase is Phase.LAND
    tick(pos=(0.5, 0.0, 0.0), landed=True, armed=False)
    assert s.phase is Phase.IDLE
    assert seen == [
        Phase.CONNECT, Phase.PREFLIGHT, Phase.ARM, Phase.TAKEOFF, Phase.GO_TO_START,
        Phase.SETTLE, Phase.SWING, Phase.HOLD, Phase.LAND, Phase.IDLE,
    ]  # fmt: skip
    assert s.abort is None


def test_start_point_scales_with_the_measured_cable(sup_params: SupervisorParams) -> None:
    s = in_phase(Phase.TAKEOFF)
    s, d = supervisor_step(s, obs(0.0, pos=(0.0, 0.0, -1.5), cable_length_m=1.0), sup_params)
    assert d.phase is Phase.GO_TO_START
    np.testing.assert_allclose(s.start_ned_m, sup_params.start_ned_m(1.0))
    # the load's target = start + l (offset_along e_a + offset_down e_z), whatever l
    along, down = sup_params.target_offset_nd
    np.testing.assert_allclose(
        s.start_ned_m + 1.0 * np.array([along, 0.0, down]), sup_params.target_load_ned_m
    )


# --------------------------------------------------------------------------- failsafes

# (start phase, observation overrides, expected event, expected phase, expected reason)
FAILSAFES = [
    (Phase.SWING, {"stale": 10}, Event.ABORT, Phase.HOLD, AbortReason.MOCAP_STALE),
    (Phase.SETTLE, {"stale": 10}, Event.ABORT, Phase.HOLD, AbortReason.MOCAP_STALE),
    (Phase.SWING, {"link_up": False}, Event.ABORT, Phase.HOLD, AbortReason.LINK_LOST),
    (Phase.SWING, {"tilt_rad": math.radians(50)}, Event.ABORT, Phase.HOLD, AbortReason.TILT_LIMIT),
    (Phase.SWING, {"pos": (3.2, 0.0, -1.5)}, Event.ABORT, Phase.HOLD, AbortReason.GEOFENCE),
    (Phase.GO_TO_START, {"pos": (0.0, 0.0, 0.7)}, Event.ABORT, Phase.HOLD, AbortReason.GEOFENCE),
    (Phase.SWING, {"stop_requested": True}, Event.ABORT, Phase.HOLD, AbortReason.OPERATOR_STOP),
    (Phase.TAKEOFF, {"stop_requested": True}, Event.ABORT, Phase.HOLD, AbortReason.OPERATOR_STOP),
    (
        Phase.PREFLIGHT,
        {"stop_requested": True},
        Event.REFUSED,
        Phase.IDLE,
        AbortReason.OPERATOR_STOP,
    ),
    (Phase.SWING, {"in_offboard": False}, Event.ABORT, Phase.HOLD, AbortReason.LEFT_OFFBOARD),
    (Phase.SWING, {"armed": False}, Event.DISARMED, Phase.IDLE, AbortReason.VEHICLE_DISARMED),
    (
        Phase.PREFLIGHT,
        {"preflight_ok": False, "preflight_message": "COM_OF_LOSS_T"},
        Event.REFUSED,
        Phase.IDLE,
        AbortReason.PREFLIGHT_FAILED,
    ),
    (
        Phase.PREFLIGHT,
        {"preflight_ok": True, "mass_ratio": 0.3, "armed": False, "landed": True},
        Event.REFUSED,
        Phase.IDLE,
        AbortReason.MASS_RATIO_OUT_OF_RANGE,
    ),
    (
        Phase.ARM,
        {"arm_failed": True, "armed": False},
        Event.REFUSED,
        Phase.IDLE,
        AbortReason.ARM_FAILED,
    ),
    (
        Phase.CONNECT,
        {"link_up": False, "t": 20.0},
        Event.REFUSED,
        Phase.IDLE,
        AbortReason.NO_AUTOPILOT,
    ),
    (
        Phase.PREFLIGHT,
        {"stale": 30, "t": 30.0, "armed": False, "landed": True},
        Event.REFUSED,
        Phase.IDLE,
        AbortReason.PREFLIGHT_FAILED,
    ),
    (Phase.LAND, {"t": 70.0}, Event.GAVE_UP, Phase.IDLE, AbortReason.TIMEOUT),
    (
        Phase.PREFLIGHT,
        {"preflight_ok": True, "armed": True, "landed": True},
        Event.REFUSED,
        Phase.IDLE,
        AbortReason.PREFLIGHT_FAILED,
    ),
    (
        Phase.PREFLIGHT,
        {"preflight_ok": True, "armed": False, "landed": False},
        Event.REFUSED,
        Phase.IDLE,
        AbortReason.PREFLIGHT_FAILED,
    ),
    # a few ticks without frames that span more than stale_frames_hold periods: hold
    (Phase.SWING, {"stale": 3, "t": 2.2}, Event.ABORT, Phase.HOLD, AbortReason.MOCAP_STALE),
    (
        Phase.SWING,
        {"policy_fault": "non-finite action nan"},
        Event.POLICY_FAULT,
        Phase.HOLD,
        AbortReason.POLICY_FAULT,
    ),
    # the root cause wins: the drone lost by mocap (the policy's NaN may follow from it)
    (
        Phase.SWING,
        {"stale": 10, "policy_fault": "non-finite observation"},
        Event.ABORT,
        Phase.HOLD,
        AbortReason.MOCAP_STALE,
    ),
]


@pytest.mark.parametrize(("phase", "overrides", "event", "expected", "reason"), FAILSAFES)
def test_failsafe(
    phase: Phase,
    overrides: dict[str, object],
    event: Event,
    expected: Phase,
    reason: AbortReason,
    sup_params: SupervisorParams,
) -> None:
    overrides = dict(overrides)
    t = float(overrides.pop("t", 2.0))  # type: ignore[arg-type]
    s = in_phase(phase, t=0.0, last_good_t_s=1.99)
    s, d = supervisor_step(s, obs(t, **overrides), sup_params)
    assert (d.event, d.phase, d.reason) == (event, expected, reason), d.detail
    assert s.abort is reason
    if expected is Phase.HOLD:
        assert s.hold_ned_m is not None and np.all(np.isfinite(s.hold_ned_m))


def test_policy_fault_holds_on_the_current_position_then_lands(
    sup_params: SupervisorParams,
) -> None:
    p = sup_params
    here = (0.3, 0.0, -1.4)
    s, d = supervisor_step(
        in_phase(Phase.SWING), obs(2.0, pos=here, policy_fault="non-finite action nan"), p
    )
    assert (d.event, d.phase, d.reason, d.detail) == (
        Event.POLICY_FAULT, Phase.HOLD, AbortReason.POLICY_FAULT, "non-finite action nan",
    )  # fmt: skip
    assert s.abort is AbortReason.POLICY_FAULT and s.abort_detail == "non-finite action nan"
    np.testing.assert_allclose(s.hold_ned_m, here)
    s, phases = run(s, p, 2.0 + DT, int((p.hold_s + 0.1) / DT), pos=here)
    assert phases[-1] is Phase.LAND and s.abort is AbortReason.POLICY_FAULT
    for phase in (Phase.SETTLE, Phase.HOLD, Phase.LAND):  # the policy flies only the swing
        _, d = supervisor_step(in_phase(phase), obs(0.004, policy_fault="x"), p)
        assert d.reason is not AbortReason.POLICY_FAULT and d.event is not Event.POLICY_FAULT


def test_mocap_stale_holds_on_the_last_good_estimate_then_lands(
    sup_params: SupervisorParams,
) -> None:
    p = sup_params
    s = in_phase(Phase.SWING)
    s, _ = run(s, p, 0.0, 5, pos=(0.3, 0.0, -1.5))
    t0 = 5 * DT
    phases = []
    for k in range(int(0.6 / DT)):
        stale = k + 1
        s, d = supervisor_step(s, obs(t0 + k * DT, pos=(9.0, 9.0, 9.0), stale=stale), p)
        phases.append(d.phase)
        if stale < p.stale_frames_hold:
            assert d.phase is Phase.SWING
    assert Phase.HOLD in phases and phases[-1] is Phase.LAND
    np.testing.assert_allclose(
        s.hold_ned_m, [0.3, 0.0, -1.5]
    )  # the last good estimate, not the coasting one
    assert s.abort is AbortReason.MOCAP_STALE
    first_land = phases.index(Phase.LAND)
    assert (first_land + 1) * DT == pytest.approx(p.stale_s_land, abs=2 * DT)


def test_a_long_outage_seen_late_still_holds_before_landing(sup_params: SupervisorParams) -> None:
    """The first tick that sees the outage may already be past stale_s_land (ticks come on the
    autopilot's clock): an active phase holds first (MOCAP_STALE), and lands from the hold."""
    p = sup_params
    s = in_phase(Phase.SETTLE)
    s, _ = run(s, p, 0.0, 5, pos=(0.3, 0.0, -1.5))
    late = 5 * DT + 2.0 * p.stale_s_land
    s, d = supervisor_step(s, obs(late, pos=(9.0, 9.0, 9.0), stale=3), p)
    assert d.phase is Phase.HOLD and s.abort is AbortReason.MOCAP_STALE
    s, d = supervisor_step(s, obs(late + DT, pos=(9.0, 9.0, 9.0), stale=4), p)
    assert d.phase is Phase.LAND and s.abort is AbortReason.MOCAP_STALE


def test_link_lost_holds_until_the_link_returns_then_lands(sup_params: SupervisorParams) -> None:
    p = sup_params
    s = in_phase(Phase.SWING)
    s, phases = run(s, p, 0.0, int(3 * p.hold_s / DT), link_up=False)
    assert set(phases) == {Phase.HOLD}
    assert s.abort is AbortReason.LINK_LOST
    s, phases = run(
        s, p, 3 * p.hold_s, 3, link_up=True, in_offboard=False
    )  # rejoined; the autopilot is in its failsafe mode
    assert phases[0] is Phase.LAND
    s, phases = run(s, p, 10.0, 2, link_up=True, armed=False, landed=True)
    assert phases[-1] is Phase.IDLE


def test_link_lost_and_the_autopilot_already_landed(sup_params: SupervisorParams) -> None:
    s = in_phase(Phase.HOLD, abort=AbortReason.LINK_LOST)
    s, d = supervisor_step(s, obs(0.5, link_up=True, armed=False, landed=True), sup_params)
    assert d.phase is Phase.IDLE and d.event is Event.DISARMED


@pytest.mark.parametrize(
    ("length", "valid", "reason"),
    [
        (2.5, True, AbortReason.CABLE_OUT_OF_RANGE),
        (0.1, True, AbortReason.CABLE_OUT_OF_RANGE),
        (0.5, False, AbortReason.CABLE_UNMEASURED),
    ],
)
def test_refuses_to_swing_outside_the_validity(
    length: float, valid: bool, reason: AbortReason, sup_params: SupervisorParams
) -> None:
    s = in_phase(Phase.SETTLE)
    s, phases = run(s, sup_params, 0.0, int(4.0 / DT), cable_length_m=length, cable_valid=valid)
    assert Phase.SWING not in phases
    assert phases[phases.index(Phase.HOLD) :][-1] in (Phase.HOLD, Phase.LAND)
    assert s.abort is reason


def test_low_cable_confidence_refuses_to_swing(sup_params: SupervisorParams) -> None:
    s = in_phase(Phase.SETTLE)
    s, phases = run(s, sup_params, 0.0, int(2.0 / DT), cable_confidence=0.1)
    assert Phase.HOLD in phases and Phase.SWING not in phases
    assert s.abort is AbortReason.CABLE_UNMEASURED


def test_settle_waits_for_a_quiet_swing_and_times_out(sup_params: SupervisorParams) -> None:
    p = make_supervisor_params(settle_timeout_s=0.5)
    s = in_phase(Phase.SETTLE)
    s, phases = run(s, p, 0.0, int(0.4 / DT), swing_rate=(0.2, 0.0))
    assert set(phases) == {Phase.SETTLE}
    s, phases = run(s, p, 0.4, int(0.2 / DT), swing_rate=(0.2, 0.0))
    assert phases[-1] is Phase.HOLD and s.abort is AbortReason.TIMEOUT


def test_operator_stop_holds_then_lands(sup_params: SupervisorParams) -> None:
    s = in_phase(Phase.SWING)
    s, phases = run(s, sup_params, 0.0, int(1.5 * sup_params.hold_s / DT), stop_requested=True)
    assert phases[0] is Phase.HOLD and phases[-1] is Phase.LAND
    assert s.abort is AbortReason.OPERATOR_STOP


def test_first_abort_reason_is_kept(sup_params: SupervisorParams) -> None:
    s = in_phase(Phase.SWING)
    s, _ = supervisor_step(s, obs(0.1, link_up=False), sup_params)
    s, _ = supervisor_step(s, obs(0.2, pos=(5.0, 0.0, -1.0)), sup_params)
    assert s.abort is AbortReason.LINK_LOST and s.phase is Phase.HOLD


def test_deterministic(sup_params: SupervisorParams) -> None:
    a, pa = run(in_phase(Phase.SETTLE), sup_params, 0.0, 300, swing=(0.01, 0.0))
    b, pb = run(in_phase(Phase.SETTLE), sup_params, 0.0, 300, swing=(0.01, 0.0))
    assert pa == pb and a.phase is b.phase and a.swing_start_t_s == b.swing_start_t_s


def test_check_validity_messages() -> None:
    from companion.supervisor import ValidityRange

    v = ValidityRange(cable_length_m=(0.3, 1.0), mass_ratio=(0.05, 0.1))
    assert check_validity(0.5, 0.068, v) is None
    bad = check_validity(1.2, 0.068, v)
    assert (
        bad is not None
        and bad[0] is AbortReason.CABLE_OUT_OF_RANGE
        and "1.200 m outside [0.300, 1.000]" in bad[1]
    )
    bad = check_validity(0.5, 0.2, v)
    assert bad is not None and bad[0] is AbortReason.MASS_RATIO_OUT_OF_RANGE


def test_settle_plans_a_new_start_when_the_cable_estimate_moved(
    sup_params: SupervisorParams,
) -> None:
    """The start was computed for 0.5 m; the estimate now says 0.8 m: go to the 0.8 m start."""
    s = in_phase(Phase.SETTLE)
    s, phases = run(s, sup_params, 0.0, int(2.0 / DT), cable_length_m=0.8)
    assert Phase.SWING not in phases and phases[-1] is Phase.GO_TO_START
    assert s.cable_length_m == 0.8 and s.replans == 1
    np.testing.assert_allclose(s.start_ned_m, sup_params.start_ned_m(0.8))
    # an estimate that keeps moving is refused after max_replans new start points
    s = in_phase(Phase.SETTLE, replans=sup_params.max_replans)
    s, phases = run(s, sup_params, 0.0, int(2.0 / DT), cable_length_m=0.8)
    assert Phase.HOLD in phases and s.abort is AbortReason.CABLE_UNMEASURED


def test_no_cable_yet_settles_in_place_then_plans(sup_params: SupervisorParams) -> None:
    s = in_phase(Phase.TAKEOFF, start_ned_m=None)
    here = (0.01, 0.0, -1.49)
    s, d = supervisor_step(s, obs(0.0, pos=here, cable_valid=False), sup_params)
    assert d.phase is Phase.GO_TO_START and math.isnan(s.cable_length_m)
    np.testing.assert_allclose(s.start_ned_m, here)  # no far-away start for a guessed length


def test_start_outside_the_fence_is_refused(sup_params: SupervisorParams) -> None:
    s = in_phase(Phase.TAKEOFF)
    s, d = supervisor_step(s, obs(0.0, pos=(0.0, 0.0, -1.5), cable_length_m=1.9), sup_params)
    assert d.phase is Phase.GO_TO_START
    s, d = supervisor_step(s, obs(0.004, pos=(0.0, 0.0, -1.5), cable_length_m=1.9), sup_params)
    assert (
        d.phase is Phase.HOLD
        and s.abort is AbortReason.GEOFENCE
        and "outside the fence" in s.abort_detail
    )


def test_settle_timeout_scales_with_the_swing_period() -> None:
    """A 2 m cable's swing is twice as slow as a 0.5 m one's: so is its settle timeout."""
    p = make_supervisor_params(settle_timeout_s=1.0, settle_timeout_periods=2.0)
    period_2m = 2.0 * math.pi * math.sqrt(2.0 / p.g_m_s2)  # 2.84 s: 2 periods = 5.7 s
    swinging = {"swing": (0.1, 0.0), "cable_length_m": 2.0}
    s = in_phase(Phase.SETTLE, cable_length_m=2.0)
    s, phases = run(s, p, 0.0, int((2.0 * period_2m - 0.1) / DT), **swinging)
    assert set(phases) == {Phase.SETTLE}
    s, phases = run(s, p, 2.0 * period_2m - 0.1, int(0.2 / DT), **swinging)
    assert phases[-1] is Phase.HOLD and s.abort is AbortReason.TIMEOUT
    # a short cable keeps the floor of settle_timeout_s (2 periods of 1 cm = 0.4 s < 1 s)
    s = in_phase(Phase.SETTLE, cable_length_m=0.01)
    s, phases = run(s, p, 0.0, int(0.9 / DT), swing=(0.1, 0.0), cable_length_m=0.01)
    assert set(phases) == {Phase.SETTLE}
    s, phases = run(s, p, 0.9, int(0.2 / DT), swing=(0.1, 0.0), cable_length_m=0.01)
    assert phases[-1] is Phase.HOLD and s.abort is AbortReason.TIMEOUT


def test_go_to_start_timeout_scales_with_the_swing_period_too() -> None:
    p = make_supervisor_params(transfer_timeout_s=1.0, settle_timeout_periods=2.0)
    far = (START[0] + 3.0, START[1], START[2])  # never arrives
    period_2m = 2.0 * math.pi * math.sqrt(2.0 / p.g_m_s2)
    s = in_phase(Phase.GO_TO_START, cable_length_m=2.0)
    s, phases = run(s, p, 0.0, int((2.0 * period_2m - 0.1) / DT), pos=far, cable_length_m=2.0)
    assert set(phases) == {Phase.GO_TO_START}
    s, phases = run(s, p, 2.0 * period_2m - 0.1, int(0.2 / DT), pos=far, cable_length_m=2.0)
    assert phases[-1] is Phase.HOLD and s.abort is AbortReason.TIMEOUT

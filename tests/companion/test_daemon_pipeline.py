"""The synchronous per-frame pipeline flown against a small simulated vehicle (no sockets).

The vehicle: a point-mass drone whose acceleration follows the setpoint (PD on the
position and velocity plus the acceleration feed-forward, as PX4's position loop),
carrying the 3-D slung load of ``policies.models.slung_load_accel_rhs``. The commands
the daemon would run asynchronously (preflight, arm, land) are answered at once.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from companion.config import CompanionConfig, ControlMode, config_from_dict
from companion.estimation import quat_to_rot
from companion.estimator import ConfiguredCable, PoliciesCable
from companion.homogenized import PhysicalParams, PolicyRunner, load_artifact
from companion.pipeline import FlightPipeline, FrameInput, VehicleView
from companion.setpoints import AttitudeTarget, PositionTarget
from companion.supervisor import AbortReason, Phase
from policies.models import G_M_S2, SlungLoadParams, project_cable, rk4_step, slung_load_accel_rhs
from tests.companion.conftest import first_swing_policy, make_artifact

DT = 1.0 / 250.0


class SimVehicle:
    """Drone + slung load; takes the pipeline's setpoints."""

    def __init__(self, l_m: float, rng: np.random.Generator, noise_m: float = 0.0005) -> None:
        self.p = SlungLoadParams(l_m=l_m)
        self.x = np.zeros((1, 12))
        self.x[0, 8] = 1.0  # hanging
        self.rng = rng
        self.noise_m = noise_m
        self.armed = False
        self.offboard = False
        self.landing = False
        self.t = 0.0
        self.q = np.array([1.0, 0.0, 0.0, 0.0])

    def frame(self, k: int) -> FrameInput:
        pos = self.x[0, 0:3] + self.rng.normal(0, self.noise_m, 3)
        load = self.x[0, 0:3] + self.p.l_m * self.x[0, 6:9] + self.rng.normal(0, self.noise_m, 3)
        return FrameInput(self.t, k, pos, self.q.copy(), load)

    def view(self) -> VehicleView:
        on_ground = self.x[0, 2] >= -0.01
        return VehicleView(
            True, self.armed, self.offboard, bool(on_ground and abs(self.x[0, 5]) < 0.05)
        )

    def apply(self, sp: PositionTarget | AttitudeTarget) -> None:
        p, v = self.x[0, 0:3], self.x[0, 3:6]
        if not self.armed:
            a = np.zeros(3)
        elif self.landing:
            a = 4.0 * (np.array([p[0], p[1], 0.0]) - p) * np.array([1, 1, 0]) + 3.0 * (
                np.array([0, 0, 0.4]) - v
            )
        elif isinstance(sp, AttitudeTarget):
            z_b = quat_to_rot(sp.q_wxyz)[:, 2]
            a = G_M_S2 * np.array([0.0, 0.0, 1.0]) - (sp.thrust_nd / 0.5) * G_M_S2 * z_b
        else:
            a = np.zeros(3) if sp.acc_ned_m_s2 is None else sp.acc_ned_m_s2.copy()
            vel = np.zeros(3) if sp.vel_ned_m_s is None else sp.vel_ned_m_s
            if sp.pos_ned_m is not None:
                a += 6.0 * (sp.pos_ned_m - p)
            a += 5.0 * (vel - v)
        a = np.clip(a, -1.2 * G_M_S2, 1.2 * G_M_S2)
        self.x = project_cable(rk4_step(slung_load_accel_rhs, self.x, a[None, :], DT, self.p, 2))
        if self.x[0, 2] > 0.0:  # the ground
            self.x[0, 2] = 0.0
            self.x[0, 5] = min(self.x[0, 5], 0.0)
            if self.landing:
                self.armed = False
        self.t += DT


def _runner(tmp_path: Path, cfg: CompanionConfig) -> PolicyRunner:
    art = make_artifact(tmp_path)
    manifest = load_artifact(art.name, PhysicalParams(0.85, 0.062), zoo=tmp_path).manifest
    return PolicyRunner(manifest, first_swing_policy(manifest.dt_tau), PhysicalParams(0.85, 0.062))


def fly(
    cfg: CompanionConfig,
    runner: PolicyRunner,
    l_m: float,
    max_s: float = 40.0,
    seed: int = 0,
    hook=None,
):  # type: ignore[no-untyped-def]
    pipe = FlightPipeline(cfg, runner, ConfiguredCable(l_m))
    veh = SimVehicle(l_m, np.random.default_rng(seed))
    log: list[tuple[float, Phase, np.ndarray, np.ndarray]] = []
    setpoints = []
    for k in range(int(max_s / DT)):
        inp = veh.frame(k)
        if hook is not None:
            inp = hook(k, inp, pipe)
        out = pipe.step(inp, veh.view())
        pipe.finish(inp)
        setpoints.append(out.setpoint)
        ph = out.decision.phase
        if ph is Phase.PREFLIGHT:
            pipe.commands.preflight_ok = True
        elif ph is Phase.ARM:
            veh.armed = veh.offboard = True
        elif ph is Phase.LAND:
            veh.landing = True
        veh.apply(out.setpoint)
        load = veh.x[0, 0:3] + l_m * veh.x[0, 6:9]
        log.append((out.t_s, ph, veh.x[0, 0:3].copy(), load))
        if ph is Phase.IDLE:
            break
    return pipe, log, setpoints


def _closest(log, cfg: CompanionConfig) -> float:  # type: ignore[no-untyped-def]
    target = np.array(cfg.mission.target_load_ned_m)
    return min(float(np.linalg.norm(load - target)) for _, ph, _, load in log if ph is Phase.SWING)


@pytest.mark.parametrize("l_m", [0.5, 1.0])
def test_full_mission_load_reaches_the_target(tmp_path: Path, l_m: float) -> None:
    cfg = config_from_dict({"schema_version": 1, "mission": {"hold_s": 1.0}})
    pipe, log, setpoints = fly(cfg, _runner(tmp_path, cfg), l_m)
    phases = [Phase.CONNECT]
    for _, ph, _, _ in log:
        if not phases or phases[-1] is not ph:
            phases.append(ph)
    assert phases == [
        Phase.CONNECT, Phase.PREFLIGHT, Phase.ARM, Phase.TAKEOFF, Phase.GO_TO_START,
        Phase.SETTLE, Phase.SWING, Phase.HOLD, Phase.LAND, Phase.IDLE,
    ]  # fmt: skip
    assert pipe.supervisor.abort is None
    assert len(setpoints) == len(log)  # one setpoint per frame
    closest = _closest(log, cfg)
    assert closest < 0.02 * l_m / 0.5 + 0.01, closest
    # every position setpoint inside the fence minus the margin
    for sp in setpoints:
        if isinstance(sp, PositionTarget) and sp.pos_ned_m is not None:
            assert np.all(sp.pos_ned_m <= np.array(cfg.safety.geofence.max_ned_m) - 0.1 + 1e-9)
    # the start point followed the measured cable: the drone began the swing at target - l offset
    swing_start = next(p for _, ph, p, _ in log if ph is Phase.SWING)
    np.testing.assert_allclose(swing_start, cfg.mission.start_ned_m(l_m), atol=0.06)


def test_attitude_mode_flies_too(tmp_path: Path) -> None:
    cfg = config_from_dict(
        {"schema_version": 1, "policy": {"mode": "attitude"}, "mission": {"hold_s": 0.5}}
    )
    pipe, log, setpoints = fly(cfg, _runner(tmp_path, cfg), 0.5)
    assert pipe.phase is Phase.IDLE and pipe.supervisor.abort is None
    swing_sps = [sp for sp, (_, ph, _, _) in zip(setpoints, log, strict=True) if ph is Phase.SWING]
    assert swing_sps and all(isinstance(sp, AttitudeTarget) for sp in swing_sps[1:])
    assert _closest(log, cfg) < 0.1


def test_mocap_dropout_holds_then_lands(tmp_path: Path) -> None:
    cfg = config_from_dict({"schema_version": 1})
    dropped: list[int] = []

    def hook(k: int, inp: FrameInput, pipe: FlightPipeline) -> FrameInput:
        if pipe.phase is Phase.SWING or dropped:
            dropped.append(k)
            return replace(inp, drone_pos_ned_m=None, drone_q_wxyz=None, load_pos_ned_m=None)
        return inp

    pipe, log, setpoints = fly(cfg, _runner(tmp_path, cfg), 0.5, max_s=30.0, hook=hook)
    assert pipe.supervisor.abort is AbortReason.MOCAP_STALE
    phases = [ph for _, ph, _, _ in log]
    i_hold = phases.index(Phase.HOLD)
    assert i_hold - dropped[0] == cfg.safety.stale_frames_hold - 1
    i_land = phases.index(Phase.LAND)
    assert (i_land - dropped[0]) * DT == pytest.approx(cfg.safety.stale_s_land, abs=2 * DT)
    hold_sp = setpoints[i_hold + 1]
    assert isinstance(hold_sp, PositionTarget) and hold_sp.is_hold and hold_sp.vel_ned_m_s is None


def test_operator_stop_mid_swing(tmp_path: Path) -> None:
    cfg = config_from_dict({"schema_version": 1, "mission": {"hold_s": 0.5}})

    def hook(k: int, inp: FrameInput, pipe: FlightPipeline) -> FrameInput:
        if pipe.phase is Phase.SWING:
            pipe.commands.stop_requested = True
        return inp

    pipe, _log, _ = fly(cfg, _runner(tmp_path, cfg), 0.5, hook=hook)
    assert pipe.supervisor.abort is AbortReason.OPERATOR_STOP and pipe.phase is Phase.IDLE


def test_cable_outside_validity_refuses_to_swing(tmp_path: Path) -> None:
    cfg = config_from_dict({"schema_version": 1, "mission": {"hold_s": 0.5}})
    art = make_artifact(
        tmp_path, name="narrow", validity={"cable_length_m": (0.3, 0.6), "mass_ratio": (0.0, 0.5)}
    )
    runner = load_artifact(art.name, PhysicalParams(0.85, 0.062), zoo=tmp_path)
    pipe, log, _ = fly(cfg, runner, 0.9)
    assert Phase.SWING not in {ph for _, ph, _, _ in log}
    assert pipe.supervisor.abort is AbortReason.CABLE_OUT_OF_RANGE and pipe.phase is Phase.IDLE
    assert "0.900 m" in pipe.supervisor.abort_detail


def test_deterministic(tmp_path: Path) -> None:
    cfg = config_from_dict({"schema_version": 1, "mission": {"hold_s": 0.2}})
    _, a, _ = fly(cfg, _runner(tmp_path, cfg), 0.5, max_s=12.0, seed=3)
    _, b, _ = fly(cfg, _runner(tmp_path, cfg), 0.5, max_s=12.0, seed=3)
    assert [ph for _, ph, _, _ in a] == [ph for _, ph, _, _ in b]
    np.testing.assert_array_equal(np.array([p for *_, p in a]), np.array([p for *_, p in b]))


def test_mode_enum_is_used() -> None:
    assert ControlMode("attitude") is ControlMode.ATTITUDE


def test_dynamic_cable_source_excites_the_swing_then_flies(tmp_path: Path) -> None:
    """``cable_length_source: dynamic``: no length until the load swings, so settle excites the
    swing at the expected frequency, the RLS estimate converges, then the mission flies."""
    cfg = config_from_dict(
        {
            "schema_version": 1,
            "policy": {"cable_length_source": "dynamic"},
            "mission": {"hold_s": 0.5},
        }
    )
    pipe = FlightPipeline(cfg, _runner(tmp_path, cfg), PoliciesCable("dynamic", np.zeros(3), 0.5))
    veh = SimVehicle(0.5, np.random.default_rng(1))
    phases = []
    for k in range(int(40.0 / DT)):
        inp = veh.frame(k)
        out = pipe.step(inp, veh.view())
        pipe.finish(inp)
        ph = out.decision.phase
        if not phases or phases[-1] is not ph:
            phases.append(ph)
        if ph is Phase.PREFLIGHT:
            pipe.commands.preflight_ok = True
        elif ph is Phase.ARM:
            veh.armed = veh.offboard = True
        elif ph is Phase.LAND:
            veh.landing = True
        veh.apply(out.setpoint)
        if ph is Phase.IDLE:
            break
    assert pipe.supervisor.abort is None and Phase.SWING in phases and phases[-1] is Phase.IDLE
    assert abs(pipe.supervisor.cable_length_m - 0.5) < 0.01  # the swing flew the RLS length


@pytest.mark.parametrize("nan_after", [0, 10], ids=["first-sample", "mid-swing"])
def test_nan_policy_aborts_the_swing_holds_then_lands(tmp_path: Path, nan_after: int) -> None:
    cfg = config_from_dict({"schema_version": 1, "mission": {"hold_s": 0.5}})
    runner = _runner(tmp_path, cfg)
    inner, calls = runner.act, [0]

    def act(z: np.ndarray) -> np.ndarray:
        calls[0] += 1
        return np.array([np.nan]) if calls[0] > nan_after else inner(z)

    runner.act = act  # type: ignore[method-assign]
    pipe, log, setpoints = fly(cfg, runner, 0.5)
    assert pipe.supervisor.abort is AbortReason.POLICY_FAULT and pipe.phase is Phase.IDLE
    assert pipe.policy_faults == 1 and calls[0] == nan_after + 1  # refused once, then held
    phases = [ph for _, ph, _, _ in log]
    i_swing, i_hold = phases.index(Phase.SWING), phases.index(Phase.HOLD)
    # mid-swing: the supervisor holds at the faulty sample's own frame; a first sample is
    # only taken after the supervisor's tick, so that frame holds and the next one aborts
    frames_per_sample = round(0.02 / DT)  # dt_tau sqrt(l/g) = 20 ms at l = 0.5 m
    assert i_hold - i_swing == (1 if nan_after == 0 else nan_after * frames_per_sample)
    sp = setpoints[i_hold - 1 if nan_after == 0 else i_hold]
    assert isinstance(sp, PositionTarget) and sp.is_hold
    assert sp.pos_ned_m is not None and np.all(np.isfinite(sp.pos_ned_m))
    after = [p for i, p in enumerate(phases[i_hold:], i_hold) if p is not phases[i - 1]]
    assert after == [Phase.HOLD, Phase.LAND, Phase.IDLE]

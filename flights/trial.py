"""One trial: a lockstep mock vehicle and the real companion daemon, over MAVLink and NatNet.

:func:`fly_trial` starts a :class:`sitl_mock.vehicle.MockVehicle` on ephemeral
loopback ports (lockstep clock, the campaign's vehicle, load, cable, mocap
noise and attitude lag), configures the companion exactly as a vehicle's
``companion run`` would be configured (a :class:`companion.config.CompanionConfig`
built from a plain mapping, so the same validation applies), flies the mission
(take-off, measure the cable, go to the start computed from the measured
length, settle, swing, hold, land) and scores the load's first swing from the
mock's ground truth. Nothing here fakes a part: the companion talks to the
mock through real sockets, and the policy is the zoo artifact.
"""

from __future__ import annotations

import asyncio
import dataclasses
import math
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

os.environ.setdefault("MAVLINK20", "1")

from companion.config import CompanionConfig, config_from_dict
from companion.daemon import Daemon
from companion.estimation import PoliciesCable
from companion.homogenized import PhysicalParams, PolicyRunner, load_artifact
from companion.logs.framelog import read_framelog
from companion.supervisor import Phase
from flights.faults import FaultDriver, lockstep_timeout_s, log_check, needs_process
from flights.metrics import first_swing, forward_swing_angle, target_point
from flights.results import TrialResult, TrialSeries
from flights.spec import CampaignSpec
from policies.landing import first_swing_point
from policies.runtime import load_policy
from sitl_mock.clock import ClockConfig, ClockMode
from sitl_mock.vehicle import MockVehicle, VehicleOptions
from sitl_mock.vehicle_config import VehicleConfig

PHASE_SWING = Phase.SWING


@dataclass(frozen=True, slots=True)
class TrialJob:
    """Everything a worker process needs to fly one trial."""

    campaign: CampaignSpec
    index: int
    cable_m: float
    load_kg: float
    seed: int
    run_dir: Path | None = None
    """Where the companion writes its .tlog and per-frame log (None: a temporary folder)."""
    status_address: str | None = None
    """Where the companion publishes its status (the dashboard), e.g. ``udp:127.0.0.1:PORT``."""
    wall_timeout_s: float = 300.0


def geometry(
    c: CampaignSpec, cable_m: float, offset_nd: tuple[float, float] | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(axis_ned, target_ned_m, start_ned_m)`` of a trial; NED from the take-off point.

    The start is the target minus ``cable_m`` times ``offset_nd`` (along, down), by default
    the training target's ``(D + sin a, cos a)``.
    """
    h = math.radians(c.target.heading_deg)
    axis = np.array([math.cos(h), math.sin(h), 0.0])
    target = np.array([c.target.distance_m * axis[0], c.target.distance_m * axis[1], -c.target.height_m])
    if offset_nd is None:
        offset = target_point(np.zeros(3), axis, cable_m, c.target.step_nd, math.radians(c.target.swing_angle_deg))
    else:
        offset = cable_m * np.array([offset_nd[0] * axis[0], offset_nd[0] * axis[1], offset_nd[1]])
    return axis, target, target - offset


def vehicle_config(job: TrialJob) -> VehicleConfig:
    """The mock's vehicle: the campaign's vehicle file with this trial's load, cable and noise."""
    c = job.campaign
    base = VehicleConfig.default() if c.vehicle == "qdrone" else VehicleConfig.from_yaml(c.vehicle)
    m = base.to_mapping()
    m["drone"].update(
        mass_kg=c.drone_mass_kg,
        attitude_time_constant_s=c.attitude_lag_s,
        attitude_delay_s=c.attitude_delay_s,
    )
    m["load"].update(mass_kg=job.load_kg, cable_length_m=job.cable_m)
    m["mocap"].update(
        noise_pos_m=c.mocap_noise_m,
        latency_s=c.mocap_latency_s,
        dropout_probability=c.mocap_dropout_prob,
    )
    if c.wind_m_s > 0.0:
        m["wind"].update(enabled=True, gust_std_m_s=c.wind_m_s)
    return VehicleConfig.from_mapping(m, source=f"{c.name} trial {job.index}")


def start_offset_nd(job: TrialJob) -> tuple[float, float]:
    """Target minus start, in units of l: (along the axis, down).

    For a homogeneous policy with ``start_from: policy``, the policy's own first-swing point
    (:func:`policies.landing.first_swing_point`), measured on the nominal model with the
    vehicle's attitude lag and delay as a first-order lag in scaled time, when it lies within
    ``max_start_calibration_nd`` of the training target; otherwise the training target
    ``(D + sin a, cos a)``: a policy that does not do the task is not made to look as if it did.
    """
    c = job.campaign
    a = math.radians(c.target.swing_angle_deg)
    ideal = (c.target.step_nd + math.sin(a), math.cos(a))
    if c.start_from != "policy":
        return ideal
    pol = load_policy(c.policy if c.policy_dir is None else Path(c.policy_dir) / c.policy)
    if not pol.manifest.homogeneous or pol.manifest.system != "slung-load":
        return ideal
    lag_tau = (c.attitude_lag_s + c.attitude_delay_s) * math.sqrt(9.81 / job.cable_m)
    p = first_swing_point(pol, lag_tau)
    if p.miss_nd > c.max_start_calibration_nd:  # the policy does not do the task: no calibration
        return ideal
    return (p.along_nd, p.down_nd)


def companion_config(job: TrialJob, v: MockVehicle, run_dir: Path) -> CompanionConfig:
    """The companion's configuration for this trial, pointed at the mock's ephemeral ports."""
    c = job.campaign
    offset_nd = start_offset_nd(job)
    axis, target, start = geometry(c, job.cable_m, offset_nd)
    host, port = v.mavlink_address
    nhost, nport = v.natnet_command_address
    longest = max(c.cables_m)
    _, _, far_start = geometry(c, longest)
    lo = np.minimum(far_start, target) - 1.5
    hi = np.maximum(np.maximum(far_start, target), 0.0) + 1.5
    hi[2] = 0.5
    climb = float(-start[2])
    data: dict[str, Any] = {
        "schema_version": 1,
        "mocap": {"server_address": nhost, "command_port": nport, "data_port": 0, "local_address": "127.0.0.1"},
        "link": {"url": f"udpout:{host}:{port}", "link_lost_after_s": 3.0},
        "vehicle": {
            "drone_mass_kg": c.drone_mass_kg,
            "load_mass_kg": job.load_kg,
            "cable_length_m": job.cable_m,
            "takeoff_altitude_m": max(1.0, climb),
        },
        "policy": {"name": c.policy, "mode": c.setpoint_mode, **({"zoo_dir": c.policy_dir} if c.policy_dir else {})},
        "mission": {
            "swing_axis_ned": [float(axis[0]), float(axis[1]), 0.0],
            "target_load_ned_m": [float(x) for x in target],
            "target_offset_nd": list(offset_nd),
            "hold_s": 1.0,
        },
        "safety": {"geofence": {"min_ned_m": [float(x) for x in lo], "max_ned_m": [float(x) for x in hi]}},
        "logs": {"dir": str(run_dir)},
        "status": {"enabled": job.status_address is not None, "address": job.status_address or "udp:127.0.0.1:9"},
    }
    return config_from_dict(data)


@dataclass
class _Recorder:
    """Ground truth per simulated frame, with the companion's phase at that frame."""

    t: list[float]
    drone: list[np.ndarray]
    load: list[np.ndarray]
    swing: list[bool]


async def fly_trial(job: TrialJob) -> TrialResult:
    """Fly one trial and score it (see the module docstring)."""
    import tempfile

    c = job.campaign
    if needs_process(c.faults):  # the companion in its own process (SIGKILL), see flights.fault_process
        from flights.fault_process import fly_trial_process

        return await fly_trial_process(job)
    t_wall = time.perf_counter()
    clock = ClockConfig(
        mode=ClockMode.LOCKSTEP, lockstep_timeout_s=lockstep_timeout_s(c.faults, 0.5),
        lockstep_first_timeout_s=20.0, free_run_max_rtf=5.0,
    )
    options = VehicleOptions.ephemeral(clock, vehicle=vehicle_config(job), seed=job.seed)
    with tempfile.TemporaryDirectory(prefix="homolift-trial-") as tmp:
        run_dir = job.run_dir or Path(tmp)
        run_dir.mkdir(parents=True, exist_ok=True)
        async with MockVehicle.start(options) as v:
            cfg = companion_config(job, v, run_dir)
            zoo = None if c.policy_dir is None else Path(c.policy_dir)
            runner = load_artifact(c.policy, PhysicalParams(c.drone_mass_kg, job.load_kg), zoo=zoo)
            if c.fly_outside_validity:  # a baseline flown where it was not trained, on purpose
                wide = {"cable_length_m": (0.05, 20.0), "mass_ratio": (0.0, 1.0)}
                runner = PolicyRunner(
                    dataclasses.replace(runner.manifest, validity=wide), runner.act, runner.physical
                )
            cable = PoliciesCable("geometric", np.array(cfg.vehicle.attachment_offset_body_m), job.cable_m)
            daemon = Daemon(cfg, runner, cable, run_dir=run_dir)
            rec = _Recorder([], [], [], [])
            faults = FaultDriver(c.faults, v, lambda: daemon.pipeline.phase.value, lambda: _abort(daemon), runner)

            def listener(_k: int, s: Any) -> None:
                rec.t.append(float(s.t_s))
                rec.drone.append(np.array(s.drone_pos_ned_m, dtype=np.float64))
                rec.load.append(np.array(s.load_pos_ned_m, dtype=np.float64))
                rec.swing.append(daemon.pipeline.phase is PHASE_SWING)
                faults.on_frame(float(s.t_s))

            v.add_frame_listener(listener)
            outcome = "landed"
            try:
                async with asyncio.timeout(job.wall_timeout_s):
                    code = await daemon.run()
                if code != 0:
                    outcome = daemon.exit_reason or f"exit {code}"
            except TimeoutError:
                outcome = f"timeout after {job.wall_timeout_s:.0f} s wall"
        log = read_framelog(run_dir / "frames.hlf") if (run_dir / "frames.hlf").exists() else None
        checked = log_check(run_dir, daemon.counters["frames"]) if c.faults else {}
    reactions = faults.reactions(daemon.pipeline.phase.value, checked) if c.faults else ()
    along, down = cfg.mission.target_offset_nd
    offset = (float(along), float(down))
    return _score(job, rec, daemon, log, outcome, time.perf_counter() - t_wall, reactions, offset)


def _abort(daemon: Daemon) -> str | None:
    """The supervisor's abort reason (value), None while there is none."""
    a = daemon.pipeline.supervisor.abort
    return None if a is None else a.value


def _score(
    job: TrialJob,
    rec: _Recorder,
    daemon: Daemon,
    log: Any,
    outcome: str,
    wall_s: float,
    reactions: Any,
    offset_nd: tuple[float, float],
) -> TrialResult:
    """Score the first swing; ``offset_nd`` is the start offset the companion actually flew."""
    c = job.campaign
    axis, target, start = geometry(c, job.cable_m, offset_nd)
    t = np.array(rec.t)
    timings = {ph.value: float(ts) for ts, ph in daemon.phase_history}
    swing_idx = np.flatnonzero(np.array(rec.swing, dtype=bool))
    error, peak_deg, series = math.nan, math.nan, None
    cable_measured = math.nan
    if log is not None and log.rows:
        cols = log.columns
        in_swing = cols["phase"] == float(list(Phase).index(Phase.SWING))
        if np.any(in_swing):
            cable_measured = float(cols["cable_m"][np.flatnonzero(in_swing)[0]])
    if swing_idx.size:
        drone = np.stack(rec.drone)
        load = np.stack(rec.load)
        fs = first_swing(
            t, drone, load, target, axis, float(t[swing_idx[0]]), float(t[swing_idx[-1]]),
            job.cable_m, math.radians(c.target.swing_angle_deg),
        )
        error, peak_deg = fs.error_m, math.degrees(fs.peak_angle_rad)
        sl = slice(int(swing_idx[0]), int(swing_idx[-1]) + 1)
        rel_d, rel_l = drone[sl] - start, load[sl] - start
        u = np.full(sl.stop - sl.start, math.nan)
        if log is not None and log.rows:
            u = np.interp(t[sl], log.columns["t_s"], log.columns["u_nd"])
        series = TrialSeries(
            t_s=t[sl],
            drone_along_m=rel_d[:, :2] @ axis[:2],
            load_along_m=rel_l[:, :2] @ axis[:2],
            load_down_m=rel_l[:, 2],
            phi_rad=forward_swing_angle(drone[sl], load[sl], axis),
            u_nd=u,
            target_along_m=float((target - start)[:2] @ axis[:2]),
            target_down_m=float((target - start)[2]),
        )
    success = bool(math.isfinite(error) and error <= c.target.tolerance_m and outcome == "landed")
    return TrialResult(
        campaign=c.name, index=job.index, seed=job.seed, cable_m=job.cable_m, load_kg=job.load_kg,
        policy=c.policy, error_m=error, success=success, peak_angle_deg=peak_deg,
        cable_measured_m=cable_measured, outcome=outcome, timings_s=timings, wall_s=wall_s, series=series,
        faults=tuple(r.to_json() for r in reactions),
    )


def run_trial(job: TrialJob) -> TrialResult:
    """Synchronous entry point for a worker process."""
    return asyncio.run(fly_trial(job))

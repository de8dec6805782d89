"""The daemon against ``sitl_mock`` over real sockets (MAVLink 2 and NatNet on loopback), lockstep.

A full mission (take-off, go to start, settle, swing, hold, land) with the load
reaching the target at its first swing; the failsafes; garbage on both ports.
The policy is the open-loop first-swing test policy of ``conftest`` in a real
artifact's manifest (the trained zoo artifacts are tested by ``policies``).
"""

from __future__ import annotations

import asyncio
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

os.environ.setdefault("MAVLINK20", "1")

from companion.config import CompanionConfig, config_from_dict
from companion.daemon import Daemon
from companion.estimator import PoliciesCable
from companion.homogenized import PhysicalParams, PolicyLoadError, PolicyRunner, load_artifact
from companion.logs.framelog import read_framelog
from companion.supervisor import Phase
from sitl_mock.clock import ClockConfig, ClockMode
from sitl_mock.telemetry import DEFAULT_RATES_HZ
from sitl_mock.vehicle import MockVehicle, VehicleOptions
from tests.companion.conftest import first_swing_policy, make_artifact

pytestmark = pytest.mark.timeout(180)
PHYS = PhysicalParams(0.85, 0.062)


def lockstep_options(seed: int = 1, lockstep_timeout_s: float = 0.5, **kw: Any) -> VehicleOptions:
    """Lockstep, ephemeral ports; the vehicle free-runs at most 5x real time while unanswered."""
    clock = ClockConfig(
        mode=ClockMode.LOCKSTEP,
        lockstep_timeout_s=lockstep_timeout_s,
        lockstep_first_timeout_s=10.0,
        free_run_max_rtf=5.0,
    )
    # HEARTBEAT at 10 Hz of simulation time, so that the link-loss threshold (wall time) does not
    # fire because a loaded machine runs the lockstep vehicle slower than real time.
    kw.setdefault("telemetry_rates_hz", {**DEFAULT_RATES_HZ, 0: 10.0})
    return VehicleOptions.ephemeral(clock, seed=seed, **kw)


def companion_config(v: MockVehicle, tmp_path: Path, **sections: dict[str, Any]) -> CompanionConfig:
    host, port = v.mavlink_address
    nhost, nport = v.natnet_command_address
    data: dict[str, Any] = {
        "schema_version": 1,
        "mocap": {
            "server_address": nhost,
            "command_port": nport,
            "data_port": 0,
            "local_address": "127.0.0.1",
        },
        # 3 s of wall time without a HEARTBEAT (1 Hz of simulation time) = lost: a lockstep
        # vehicle on a loaded machine can run slower than real time.
        "link": {"url": f"udpout:{host}:{port}", "link_lost_after_s": 3.0},
        "logs": {"dir": str(tmp_path)},
        "status": {"enabled": False},
        "mission": {"hold_s": 1.0},
    }
    for key, value in sections.items():
        data[key] = {**data.get(key, {}), **value}
    return config_from_dict(data)


def make_runner(tmp_path: Path, **artifact: Any) -> PolicyRunner:
    art = make_artifact(tmp_path / "zoo", **artifact)
    manifest = load_artifact(art.name, PHYS, zoo=tmp_path / "zoo").manifest
    return PolicyRunner(manifest, first_swing_policy(manifest.dt_tau), PHYS)


async def fly(
    v: MockVehicle,
    cfg: CompanionConfig,
    runner: PolicyRunner,
    tmp_path: Path,
    on_frame: Callable[[int, Daemon], None] | None = None,
    timeout_s: float = 150.0,
) -> tuple[Daemon, int, list[tuple[int, Phase, np.ndarray, np.ndarray]]]:
    d = Daemon(cfg, runner, PoliciesCable("geometric", np.zeros(3), 0.5), run_dir=tmp_path / "run")
    trace: list[tuple[int, Phase, np.ndarray, np.ndarray]] = []

    def listener(k: int, state: Any) -> None:
        trace.append(
            (k, d.pipeline.phase, np.array(state.drone_pos_ned_m), np.array(state.load_pos_ned_m))
        )
        if on_frame is not None:
            on_frame(k, d)

    v.add_frame_listener(listener)
    async with asyncio.timeout(timeout_s):
        code = await d.run()
    return d, code, trace


def closest_approach(
    trace: list[tuple[int, Phase, np.ndarray, np.ndarray]], cfg: CompanionConfig
) -> float:
    target = np.array(cfg.mission.target_load_ned_m)
    return min(
        float(np.linalg.norm(load - target)) for _, ph, _, load in trace if ph is Phase.SWING
    )


async def test_full_lockstep_flight_reaches_the_target(tmp_path: Path) -> None:
    async with MockVehicle.start(lockstep_options()) as v:
        cfg = companion_config(v, tmp_path)
        d, code, trace = await fly(v, cfg, make_runner(tmp_path), tmp_path)
        stats = v.clock_stats
        stale_answers = v.events.counters.get("setpoint.stale", 0)
    assert code == 0, d.exit_reason
    phases = [ph for _, ph in d.phase_history]
    assert phases == [
        Phase.CONNECT, Phase.PREFLIGHT, Phase.ARM,
        Phase.TAKEOFF, Phase.GO_TO_START, Phase.SETTLE, Phase.SWING, Phase.HOLD, Phase.LAND, Phase.IDLE,
    ]  # fmt: skip
    err = closest_approach(trace, cfg)
    assert err < 0.05, f"closest approach {err:.4f} m"
    assert stats.answered >= 0.99 * stats.frames - 5  # every frame answered in lockstep
    assert stale_answers == 0  # each answer stamped with its own frame's time
    assert d.counters["send_errors"] == 0 and d.counters["vision"] > 0
    assert (tmp_path / "run" / "flight.tlog").stat().st_size > 0
    assert (tmp_path / "run" / "frames.hlf").stat().st_size > 0
    # the markers measured the cable (the length the swing was flown with), and the estimate
    # says the geometric reading is valid (what the dashboard shows; after landing it is the
    # marker distance to the load lying beside the drone)
    est = d.pipeline.estimator.last
    assert est is not None and est.cable_geometric_valid
    assert abs(d.pipeline.supervisor.cable_length_m - 0.5) < 0.01


async def test_attitude_mode_flight(tmp_path: Path) -> None:
    """``policy.mode: attitude``: the swing goes out as SET_ATTITUDE_TARGET (thrust vector + hover)."""
    async with MockVehicle.start(lockstep_options(seed=9)) as v:
        hover = v.options.vehicle.hover_thrust_nd  # the thrust that holds drone + load here
        cfg = companion_config(
            v, tmp_path, policy={"mode": "attitude"}, vehicle={"hover_thrust_nd": hover}
        )
        d, code, trace = await fly(v, cfg, make_runner(tmp_path), tmp_path)
        counters = dict(v.events.counters)
    assert code == 0, d.exit_reason
    assert d.link is not None
    err = closest_approach(trace, cfg)
    assert err < 0.05, f"closest approach {err:.4f} m"
    assert counters.get("setpoint.stale", 0) == 0
    log = read_framelog(tmp_path / "run" / "frames.hlf")
    swing = log.columns["phase"] == list(Phase).index(Phase.SWING)
    thrust = log.columns["sp_thrust_nd"][swing]
    assert np.isfinite(thrust).sum() > 0.99 * swing.sum() > 1000  # attitude targets all swing long
    assert np.all((thrust[np.isfinite(thrust)] > 0.3) & (thrust[np.isfinite(thrust)] < 0.8))
    q = np.stack([log.columns[f"sp_q{c}"][swing] for c in "wxyz"])  # the logged attitude targets
    sent = np.isfinite(thrust)
    assert np.allclose(np.linalg.norm(q[:, sent], axis=0), 1.0) and np.all(np.isnan(q[:, ~sent]))


async def test_shipped_policy_flies_the_first_swing(tmp_path: Path) -> None:
    """The trained ``slung_load_accel`` artifact from ``policies/zoo``, homogenized, on the mock."""
    try:
        runner = load_artifact("slung_load_accel", PHYS)
    except PolicyLoadError:
        pytest.skip("policies/zoo/slung_load_accel is not shipped in this tree")
    async with MockVehicle.start(lockstep_options(seed=10)) as v:
        cfg = companion_config(v, tmp_path, policy={"name": "slung_load_accel"})
        d, code, trace = await fly(v, cfg, runner, tmp_path)
    assert code == 0, d.exit_reason
    err = closest_approach(trace, cfg)
    assert err <= 0.05, f"closest approach {err:.4f} m (the paper's tolerance is 0.05 m)"

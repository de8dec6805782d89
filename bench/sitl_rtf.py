"""Real-time factor of the mock vehicle: physics alone, the whole vehicle, and lockstep with a client.

Prints ONE JSON object. Three measurements, each simulation seconds per wall second
(``*_rtf``) and per CPU second (``*_cpu_rtf``, ``time.process_time`` of the processes
involved; on a loaded machine the wall figure mostly measures the other jobs):

* ``physics_only_rtf``: :class:`SlungLoadPhysics` plus :class:`CascadedController`
  holding a hover, one step per mocap frame (250 Hz), no I/O (target >= 200x);
  ``physics_alone_rtf`` the physics without the controller (a fixed hover command);
* ``vehicle_free_run_rtf``: the whole :class:`MockVehicle` (autopilot, telemetry
  packed and sent, NatNet frames built and encoded), landed and disarmed, in
  LOCKSTEP with no client, so nothing is waited for;
  ``vehicle_free_run_no_mocap_rtf`` the same without the NatNet emitter;
* ``lockstep_client_rtf``: LOCKSTEP with a minimal pymavlink client in another
  process (:class:`sitl_mock.peer.LockstepPeer`) answering every NatNet frame with
  one SET_POSITION_TARGET_LOCAL_NED, flying a hover in OFFBOARD (target >= 20x);
  its CPU figure counts the vehicle's and the client's CPU time over the same frames
  (their sum exceeds the wall time: the vehicle sends each frame before its physics
  step, so the client answers while the vehicle computes);
  ``lockstep_prompt_answers`` the frames whose answer was already waiting when the
  vehicle was done with them (read at once, no event-loop pass: when nearly all are,
  the vehicle's CPU per frame is the loop's bound);
* ``companion_mission``: a whole ``ci_smoke`` mission flown by the real companion
  daemon (:class:`companion.daemon.Daemon`) in lockstep, in one event loop with the
  vehicle, per phase. That is the daemon's speed more than the mock's: a lockstep loop
  goes as fast as its slower side, and the daemon spends about 600 µs of CPU on a
  frame (its answer, then the cable estimators and the logs; ``bench/companion_frame.py``),
  which alone holds such a loop near 6x whatever the mock does. So the mock's target of
  20x "with a companion in the loop" is measured with a companion that answers at
  once: ``lockstep_client_rtf``.

Usage: ``.venv/bin/python bench/sitl_rtf.py [--seconds 60] [--repeat 3]``: the physics and the lockstep
loop run ``--repeat`` times, the median reported with every run beside it (``*_runs``).
"""

from __future__ import annotations

import argparse
import asyncio
import json
import math
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

os.environ.setdefault("MAVLINK20", "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sitl_mock.clock import ClockConfig, ClockMode
from sitl_mock.control import CascadedController, Setpoint
from sitl_mock.events import EventKind
from sitl_mock.mavlink_io import MavlinkConfig
from sitl_mock.mocap_link import MocapLinkConfig
from sitl_mock.native import loaded_modes
from sitl_mock.physics import AttitudeCommand, SlungLoadPhysics, hover_state
from sitl_mock.vehicle import MockVehicle, VehicleOptions
from sitl_mock.vehicle_config import VehicleConfig

ROOT = Path(__file__).resolve().parents[1]

CLIENT = r"""
import asyncio, json, sys, time
from pymavlink.dialects.v20 import common as mavlink
from sitl_mock.mavlink_client import MavlinkClient
from sitl_mock.peer import LockstepPeer

async def main(mav_port: int, natnet_port: int, frames: int) -> None:
    client = await MavlinkClient.open(("127.0.0.1", mav_port))
    done = asyncio.Event()
    cpu: dict[str, float] = {}

    def answer(k: int, c: MavlinkClient) -> None:
        if k in (50, frames):
            cpu[str(k)] = time.process_time()
        if k == 10:
            c.send(mavlink.MAVLink_command_long_message(1, 1, 176, 0, 1, 6, 0, 0, 0, 0, 0))
        if k == 11:
            c.send(mavlink.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0))
        c.position_target(k * 4, (0.0, 0.0, -1.0))
        if k >= frames:
            done.set()

    peer = await LockstepPeer.open(("127.0.0.1", natnet_port), client, answer)
    async with asyncio.timeout(600):
        await done.wait()
    peer.close()
    client.close()
    print(json.dumps({"client_cpu_s": cpu[str(frames)] - cpu["50"]}), flush=True)

asyncio.run(main(int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3])))
"""


def physics_only(cfg: VehicleConfig, seconds: float) -> tuple[float, float]:
    """Wall and CPU RTF of physics + controller holding a hover at 1 m."""
    physics = SlungLoadPhysics(cfg, np.random.default_rng(0), hover_state(cfg, (0.0, 0.0, -1.0)))
    controller = CascadedController(cfg)
    sp = Setpoint(pos_ned_m=np.array([0.0, 0.0, -1.0]))
    dt = 1.0 / cfg.mocap.rate_hz
    n = round(seconds / dt)
    state = physics.state
    t0, c0 = time.perf_counter(), time.process_time()
    for _ in range(n):
        state = physics.step(dt, controller.update(state, sp, dt))
    return n * dt / (time.perf_counter() - t0), n * dt / (time.process_time() - c0)


def physics_alone(cfg: VehicleConfig, seconds: float) -> tuple[float, float]:
    """Wall and CPU RTF of the physics alone under a fixed hover command."""
    physics = SlungLoadPhysics(cfg, np.random.default_rng(0), hover_state(cfg, (0.0, 0.0, -1.0)))
    cmd = AttitudeCommand.level(cfg.hover_thrust_nd)
    dt = 1.0 / cfg.mocap.rate_hz
    n = round(seconds / dt)
    t0, c0 = time.perf_counter(), time.process_time()
    for _ in range(n):
        physics.step(dt, cmd)
    return n * dt / (time.perf_counter() - t0), n * dt / (time.process_time() - c0)


async def frames_reached(v: MockVehicle, n: int, timeout_s: float) -> bool:
    """Wait until frame ``n`` is simulated: a frame listener resolves a future.

    Unlike :meth:`MockVehicle.wait_until` (a 2 ms poll) it adds no wake-ups of its
    own to the loop being measured; it checks the loop's health twice a second.
    """
    loop = asyncio.get_running_loop()
    reached: asyncio.Future[bool] = loop.create_future()

    def on_frame(k: int, _state: object) -> None:
        if k >= n and not reached.done():
            reached.set_result(True)

    v.add_frame_listener(on_frame)
    deadline = loop.time() + timeout_s
    while not reached.done() and loop.time() < deadline:
        if v.error is not None:
            raise RuntimeError("the simulation loop failed") from v.error
        await asyncio.wait([reached], timeout=0.5)
    return reached.done()


async def vehicle_free_run(seconds: float, mocap: bool = True) -> tuple[float, float]:
    """Wall and CPU RTF of the whole vehicle, lockstep with nobody answering (free-running).

    NatNet frames are built and encoded (the emitter's cost) but reach nobody;
    with ``mocap`` False no emitter runs at all.
    """
    options = VehicleOptions(
        mavlink=MavlinkConfig(bind_port=0, target_port=None),
        mocap=MocapLinkConfig(enabled=mocap, command_port=0, data_port_target=None),
        clock=ClockConfig(mode=ClockMode.LOCKSTEP, lockstep_timeout_s=0.01, lockstep_first_timeout_s=None),
    )
    async with MockVehicle.start(options) as v:
        assert await frames_reached(v, 10, 5.0)
        f0, t0, c0 = v.frame, time.perf_counter(), time.process_time()
        assert await frames_reached(v, f0 + round(seconds / v.dt_s), 600.0)
        sim_s = (v.frame - f0) * v.dt_s
        return sim_s / (time.perf_counter() - t0), sim_s / (time.process_time() - c0)


async def lockstep_with_client(seconds: float) -> dict[str, float]:
    """RTF with a pymavlink client process answering every frame."""
    options = VehicleOptions(
        mavlink=MavlinkConfig(bind_port=0, target_port=None),
        mocap=MocapLinkConfig(command_port=0, data_port_target=None),
        clock=ClockConfig(mode=ClockMode.LOCKSTEP, lockstep_timeout_s=0.5, lockstep_first_timeout_s=30.0),
    )
    async with MockVehicle.start(options) as v:
        frames = round(seconds / v.dt_s)
        marks: dict[int, tuple[float, float]] = {}

        def mark(k: int, _state: object) -> None:
            if k in (50, frames):
                marks[k] = (time.perf_counter(), time.process_time())

        v.add_frame_listener(mark)
        env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[1]))
        proc = subprocess.Popen(
            [sys.executable, "-c", CLIENT, str(v.mavlink_address[1]), str(v.natnet_command_address[1]), str(frames)],
            env=env,
            stdout=subprocess.PIPE,
            text=True,
        )
        try:
            ok = await frames_reached(v, frames, 600.0)
        finally:
            out, _ = proc.communicate(timeout=30)
        assert ok and 50 in marks and frames in marks
        client_cpu_s = float(json.loads(out.strip().splitlines()[-1])["client_cpu_s"])
        vehicle_cpu_s = marks[frames][1] - marks[50][1]
        sim_s = (frames - 50) * v.dt_s
        stats = v.clock_stats
        flown = v.events.first(EventKind.ARM) is not None and v.mode.name == "OFFBOARD"
        return {
            "rtf": sim_s / (marks[frames][0] - marks[50][0]),
            "cpu_rtf": sim_s / (vehicle_cpu_s + client_cpu_s),
            "vehicle_cpu_us_per_frame": vehicle_cpu_s / (frames - 50) * 1e6,
            "client_cpu_us_per_frame": client_cpu_s / (frames - 50) * 1e6,
            "answered": stats.answered,
            "prompt_answers": stats.prompt_answers,
            "timeouts": stats.timeouts,
            "frames": frames,
            "flew_offboard": flown,
            "altitude_m": float(-v.ground_truth.drone_pos_ned_m[2]),
        }


async def companion_mission(cable_m: float, seed: int, profile: Path | None = None) -> dict[str, Any]:
    """RTF of a whole mission flown by the real companion daemon (one process, real sockets).

    Composed as :func:`flights.trial.fly_trial` composes a trial: a lockstep
    :class:`MockVehicle` with the ``ci_smoke`` campaign's vehicle and the zoo's
    ``slung_load_accel`` artifact run by :class:`companion.daemon.Daemon`. Both
    share one event loop, so ``time.process_time`` counts the vehicle and the
    companion together. Per phase (the companion's phase at each frame): simulation
    seconds per wall second and per CPU second. With ``profile`` a cProfile of the
    whole mission (CPU time) is written there.
    """
    import cProfile
    import tempfile

    from companion.daemon import Daemon
    from companion.estimation import PoliciesCable
    from companion.homogenized import PhysicalParams, load_artifact
    from flights.spec import load_campaign
    from flights.trial import TrialJob, companion_config, vehicle_config

    campaign = load_campaign(ROOT / "flights" / "ci_smoke.yaml")
    job = TrialJob(campaign, 0, cable_m, campaign.load_masses_kg[0], seed)
    clock = ClockConfig(
        mode=ClockMode.LOCKSTEP, lockstep_timeout_s=0.5, lockstep_first_timeout_s=20.0, free_run_max_rtf=5.0
    )
    options = VehicleOptions.ephemeral(clock, vehicle=vehicle_config(job), seed=seed)
    # phase -> [frames, wall s, cpu s]
    spent: dict[str, list[float]] = {}
    with tempfile.TemporaryDirectory(prefix="homolift-bench-") as tmp:
        async with MockVehicle.start(options) as v:
            cfg = companion_config(job, v, Path(tmp))
            runner = load_artifact(campaign.policy, PhysicalParams(campaign.drone_mass_kg, job.load_kg))
            cable = PoliciesCable("geometric", np.array(cfg.vehicle.attachment_offset_body_m), cable_m)
            daemon = Daemon(cfg, runner, cable, run_dir=Path(tmp))
            last = [time.perf_counter(), time.process_time()]

            def on_frame(_k: int, _state: object) -> None:
                w, c = time.perf_counter(), time.process_time()
                row = spent.setdefault(daemon.pipeline.phase.value, [0, 0.0, 0.0])
                row[0] += 1
                row[1] += w - last[0]
                row[2] += c - last[1]
                last[0], last[1] = w, c

            v.add_frame_listener(on_frame)
            prof = cProfile.Profile(time.process_time) if profile is not None else None
            if prof is not None:
                prof.enable()
            async with asyncio.timeout(600):
                code = await daemon.run()
            if prof is not None:
                prof.disable()
                prof.dump_stats(str(profile))
            dt = v.dt_s
            truth = v.ground_truth
            exit_reason = daemon.exit_reason
    # frames before the companion's first answer wait in the first-peer timeout: not the loop's speed
    spent.pop("connect", None)

    def rtf(phases: tuple[str, ...]) -> dict[str, float]:
        rows = [spent[p] for p in phases if p in spent]
        n = sum(r[0] for r in rows)
        wall, cpu = sum(r[1] for r in rows), sum(r[2] for r in rows)
        return {
            "sim_s": round(n * dt, 2),
            "rtf": round(n * dt / wall, 1) if wall > 0 else math.nan,
            "cpu_rtf": round(n * dt / cpu, 1) if cpu > 0 else math.nan,
            "cpu_us_per_frame": round(cpu / n * 1e6, 1) if n else math.nan,
        }

    return {
        "exit_code": code,
        "exit_reason": exit_reason,
        "mission": rtf(tuple(spent)),
        "hover": rtf(("settle", "hold")),
        "phases": {p: rtf((p,)) for p in spent},
        "final_drone_pos_ned_m": [round(float(x), 4) for x in truth.drone_pos_ned_m],
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seconds", type=float, default=60.0, help="simulation seconds per measurement (the lockstep loop runs ~3 s of wall at 20x)")
    ap.add_argument("--companion-only", action="store_true", help="only the mission with the real companion")
    ap.add_argument("--cable", type=float, default=0.5, help="cable length of the companion mission [m]")
    ap.add_argument("--seed", type=int, default=11, help="seed of the companion mission")
    ap.add_argument("--profile", type=Path, default=None, help="write a cProfile of the companion mission here")
    ap.add_argument("--repeat", type=int, default=3, help="runs of the physics and of the lockstep loop (their median is reported, "
                    "every run beside it: the machine's speed drifts between runs)")
    args = ap.parse_args()
    repeat = max(1, args.repeat)
    mission = asyncio.run(companion_mission(args.cable, args.seed, args.profile))
    if args.companion_only:
        print(json.dumps({"bench": "sitl_rtf", "companion": mission, "sitl_mock_modules": loaded_modes(),
                          "cpus": os.cpu_count(),
                          "load_average_1min": round(os.getloadavg()[0], 2)}))
        return
    cfg = VehicleConfig.default()
    phys_runs = [physics_only(cfg, args.seconds) for _ in range(repeat)]
    alone_runs = [physics_alone(cfg, args.seconds) for _ in range(repeat)]
    phys, phys_cpu = (statistics.median(x) for x in zip(*phys_runs, strict=True))
    alone, alone_cpu = (statistics.median(x) for x in zip(*alone_runs, strict=True))
    free, free_cpu = asyncio.run(vehicle_free_run(args.seconds))
    free_no_mocap, free_no_mocap_cpu = asyncio.run(vehicle_free_run(args.seconds, mocap=False))
    loops = [asyncio.run(lockstep_with_client(args.seconds)) for _ in range(repeat)]
    loop = sorted(loops, key=lambda r: r["rtf"])[(repeat - 1) // 2]  # the median run (the lower one of an even count)
    print(json.dumps({
        "bench": "sitl_rtf",
        "frame_rate_hz": cfg.mocap.rate_hz,
        "sim_seconds": args.seconds,
        "runs": repeat,
        "physics_only_rtf": round(phys, 1),
        "physics_only_rtf_runs": [round(r[0], 1) for r in phys_runs],
        "physics_only_cpu_rtf": round(phys_cpu, 1),
        "physics_only_target": 200.0,
        "physics_alone_rtf": round(alone, 1),
        "physics_alone_rtf_runs": [round(r[0], 1) for r in alone_runs],
        "physics_alone_cpu_rtf": round(alone_cpu, 1),
        "vehicle_free_run_rtf": round(free, 1),
        "vehicle_free_run_cpu_rtf": round(free_cpu, 1),
        "vehicle_free_run_no_mocap_rtf": round(free_no_mocap, 1),
        "vehicle_free_run_no_mocap_cpu_rtf": round(free_no_mocap_cpu, 1),
        "lockstep_client_rtf": round(loop["rtf"], 1),
        "lockstep_client_rtf_runs": [round(r["rtf"], 1) for r in loops],
        "lockstep_client_cpu_rtf": round(loop["cpu_rtf"], 1),
        "lockstep_client_target": 20.0,
        "lockstep_vehicle_cpu_us_per_frame": round(loop["vehicle_cpu_us_per_frame"], 1),
        "lockstep_client_cpu_us_per_frame": round(loop["client_cpu_us_per_frame"], 1),
        "lockstep_frames_answered": loop["answered"],
        "lockstep_prompt_answers": loop["prompt_answers"],  # already waiting when the frame was done
        "lockstep_timeouts": loop["timeouts"],
        "lockstep_flew_offboard": loop["flew_offboard"],
        "lockstep_altitude_m": round(loop["altitude_m"], 3),
        "companion_mission": mission,
        "sitl_mock_modules": loaded_modes(),  # compiled (mypyc) or python
        "cpus": os.cpu_count(),
        "load_average_1min": round(os.getloadavg()[0], 2),
    }))


if __name__ == "__main__":
    main()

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
  (the two alternate in lockstep, so their sum bounds the wall time on idle cores).

Usage: ``.venv/bin/python bench/sitl_rtf.py [--seconds 20]``.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

os.environ.setdefault("MAVLINK20", "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sitl_mock.clock import ClockConfig, ClockMode
from sitl_mock.control import CascadedController, Setpoint
from sitl_mock.events import EventKind
from sitl_mock.mavlink_io import MavlinkConfig
from sitl_mock.mocap_link import MocapLinkConfig
from sitl_mock.physics import AttitudeCommand, SlungLoadPhysics, hover_state
from sitl_mock.vehicle import MockVehicle, VehicleOptions
from sitl_mock.vehicle_config import VehicleConfig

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
            "timeouts": stats.timeouts,
            "frames": frames,
            "flew_offboard": flown,
            "altitude_m": float(-v.ground_truth.drone_pos_ned_m[2]),
        }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seconds", type=float, default=20.0, help="simulation seconds per measurement")
    args = ap.parse_args()
    cfg = VehicleConfig.default()
    phys, phys_cpu = physics_only(cfg, args.seconds)
    alone, alone_cpu = physics_alone(cfg, args.seconds)
    free, free_cpu = asyncio.run(vehicle_free_run(args.seconds))
    free_no_mocap, free_no_mocap_cpu = asyncio.run(vehicle_free_run(args.seconds, mocap=False))
    loop = asyncio.run(lockstep_with_client(args.seconds))
    print(json.dumps({
        "bench": "sitl_rtf",
        "frame_rate_hz": cfg.mocap.rate_hz,
        "sim_seconds": args.seconds,
        "physics_only_rtf": round(phys, 1),
        "physics_only_cpu_rtf": round(phys_cpu, 1),
        "physics_only_target": 200.0,
        "physics_alone_rtf": round(alone, 1),
        "physics_alone_cpu_rtf": round(alone_cpu, 1),
        "vehicle_free_run_rtf": round(free, 1),
        "vehicle_free_run_cpu_rtf": round(free_cpu, 1),
        "vehicle_free_run_no_mocap_rtf": round(free_no_mocap, 1),
        "vehicle_free_run_no_mocap_cpu_rtf": round(free_no_mocap_cpu, 1),
        "lockstep_client_rtf": round(loop["rtf"], 1),
        "lockstep_client_cpu_rtf": round(loop["cpu_rtf"], 1),
        "lockstep_client_target": 20.0,
        "lockstep_vehicle_cpu_us_per_frame": round(loop["vehicle_cpu_us_per_frame"], 1),
        "lockstep_client_cpu_us_per_frame": round(loop["client_cpu_us_per_frame"], 1),
        "lockstep_frames_answered": loop["answered"],
        "lockstep_timeouts": loop["timeouts"],
        "lockstep_flew_offboard": loop["flew_offboard"],
        "lockstep_altitude_m": round(loop["altitude_m"], 3),
        "cpus": os.cpu_count(),
        "load_average_1min": round(os.getloadavg()[0], 2),
    }))


if __name__ == "__main__":
    main()

"""Companion latency: mocap frame arrival to setpoint leaving, 10 000 frames at 250 Hz.

Runs the real :class:`companion.daemon.Daemon` (NatNet in, MAVLink out) against a
lockstep ``sitl_mock`` vehicle on loopback with a 400-300 numpy policy flying a long
swing, and records per frame the time from the frame's arrival (the NatNet client's
timestamp, right after the datagram is parsed) to the return of the setpoint's
``sendto``: the estimate, the supervisor, the homogenized policy, the setpoint, its
encoding and the .tlog tap. The headline numbers have the vehicle in the same process
(its physics runs between frames, not inside the window); the same run with
``sitl-mock`` as a separate process and the synchronous core alone (no event loop)
are reported beside them, each with the lockstep loop's real-time factor (``rtf``).

Prints ONE JSON object. Target: p99 <= 0.5 ms. On a shared machine the wall-clock tails are
the scheduler's (other processes preempt this one); ``core_only_cpu`` is the same work in
thread CPU time, which they cannot inflate, and ``load_average_1min`` says how busy it was. Usage: ``python bench/companion_latency.py
[--frames 10000]``.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import AsyncIterator
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np

from companion.config import CompanionConfig, config_from_dict
from companion.daemon import Daemon
from companion.estimator import CableSource, PoliciesCable
from companion.homogenized import PhysicalParams, PolicyLoadError, PolicyRunner, load_artifact
from companion.pipeline import FlightPipeline
from companion.supervisor import Phase, SupervisorState
from policies.artifacts import SCHEMA_VERSION, PolicyManifest, save_artifact
from policies.runtime import limit_blas_threads


def random_artifact(root: Path) -> Path:
    """A 400-300 actor with random weights (the shipped network's size, hence its cost)."""
    rng = np.random.default_rng(0)
    sizes = [(4, 400), (400, 300), (300, 1)]
    layers: dict[str, np.ndarray] = {}
    for i, (a, b) in enumerate(sizes):
        layers[f"w{i}"] = rng.normal(0, 1 / math.sqrt(a), (a, b)).astype(np.float32)
        layers[f"b{i}"] = np.zeros(b, dtype=np.float32)
    manifest = PolicyManifest(
        schema_version=SCHEMA_VERSION, name="bench_400_300", system="slung-load",
        action_form="acceleration", homogeneous=True,
        observation=("theta", "theta_rate_nd", "x_nd", "x_rate_nd"), action_limit_nd=0.05,
        dt_tau=0.02 * math.sqrt(9.81 / 0.5), sample_period_s=None,
        nominal={"cable_length_m": 0.5}, validity={"cable_length_m": (0.1, 5.0), "mass_ratio": (0.0, 0.5)},
        task={}, network={"hidden": [400, 300], "activation": "relu", "output": "tanh", "weights": "actor.npz"},
        training={"command": "bench/companion_latency.py", "seed": 0}, final_evaluation={},
    )  # fmt: skip
    return save_artifact(root / manifest.name, manifest, layers)


def runner(root: Path) -> tuple[PolicyRunner, str]:
    phys = PhysicalParams(0.85, 0.062)
    try:
        return load_artifact("slung_load_accel", phys), "zoo:slung_load_accel"
    except PolicyLoadError:
        art = random_artifact(root)
        return load_artifact(art.name, phys, zoo=root), "random 400-300 (the shipped size)"


def start_mock() -> tuple[subprocess.Popen[str], dict[str, object]]:
    cmd = [
        sys.executable, "-m", "sitl_mock.cli", "--mavlink-port", "0", "--mavlink-target", "none",
        "--natnet-command-port", "0", "--natnet-data-port", "none", "--clock", "lockstep",
        "--lockstep-timeout", "0.5", "--lockstep-wait-peer", "20",
    ]  # fmt: skip
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
                            cwd=Path(__file__).resolve().parents[1])  # fmt: skip
    assert proc.stdout is not None
    deadline = time.monotonic() + 30.0
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if line.startswith("{"):
            ready = json.loads(line)
            if ready.get("event") == "ready":
                return proc, ready
    proc.kill()
    raise RuntimeError("sitl-mock did not report ready within 30 s")


def percentiles_ms(samples: list[float]) -> dict[str, float]:
    a = np.array(samples) * 1e3
    return {"p50_ms": round(float(np.percentile(a, 50)), 4), "p99_ms": round(float(np.percentile(a, 99)), 4),
            "max_ms": round(float(a.max()), 4)}  # fmt: skip


@contextlib.asynccontextmanager
async def mock_vehicle(
    separate_process: bool,
) -> AsyncIterator[tuple[tuple[str, int], tuple[str, int]]]:
    """The mock's MAVLink and NatNet command addresses: a ``sitl-mock`` process, or in this loop."""
    if separate_process:
        proc, ready = start_mock()
        try:
            yield tuple(ready["mavlink"]), tuple(ready["natnet_command"])  # type: ignore[misc]
        finally:
            proc.terminate()
            try:
                proc.wait(5)
            except subprocess.TimeoutExpired:
                proc.kill()
        return
    from sitl_mock.clock import ClockConfig, ClockMode
    from sitl_mock.vehicle import MockVehicle, VehicleOptions

    clock = ClockConfig(
        mode=ClockMode.LOCKSTEP, lockstep_timeout_s=0.5, lockstep_first_timeout_s=20.0
    )
    async with MockVehicle.start(VehicleOptions.ephemeral(clock)) as v:
        yield v.mavlink_address, v.natnet_command_address


async def measure(n_frames: int, work: Path, separate_process: bool) -> dict[str, object]:
    async with mock_vehicle(separate_process) as ((mhost, mport), (nhost, nport)):
        cfg = config_from_dict({
            "schema_version": 1,
            "mocap": {"server_address": nhost, "command_port": nport, "data_port": 0, "local_address": "127.0.0.1"},
            "link": {"url": f"udpout:{mhost}:{mport}"},
            "mission": {"swing_duration_tau": 10_000.0},
            "logs": {"dir": str(work), "tlog": os.environ.get("BENCH_TLOG", "1") == "1", "framelog": os.environ.get("BENCH_TLOG", "1") == "1"}, "status": {"enabled": True, "address": "udp:127.0.0.1:9"},
        })  # fmt: skip
        run, source = runner(work)
        d = Daemon(cfg, run, PoliciesCable("geometric", np.zeros(3), 0.5), run_dir=work / "run",
                   latency_window=4 * n_frames)  # fmt: skip

        marks: list[tuple[int, float, float]] = []  # (frames answered, wall clock, CPU), every 0.1 s

        async def stop_when_done() -> None:
            while d.counters["frames"] < n_frames + 1:
                await asyncio.sleep(0.1)
                marks.append((d.counters["frames"], time.perf_counter(), time.process_time()))
            d.request_stop()

        watcher = asyncio.create_task(stop_when_done())
        async with asyncio.timeout(600):
            await d.run()
        watcher.cancel()
    lat = list(d.latencies_s)[1 : n_frames + 1]
    phases = list(d.latency_phases)[1 : n_frames + 1]
    swing = [x for x, p in zip(lat, phases, strict=True) if p is Phase.SWING]
    # the loop's real-time factor from the 250th frame on (before it: the lockstep's first-peer wait)
    steady = [m for m in marks if m[0] >= 250]
    period_s = cfg.mocap.period_s
    rtf, cpu_us = math.nan, math.nan
    if len(steady) > 1:
        frames = steady[-1][0] - steady[0][0]
        rtf = frames * period_s / (steady[-1][1] - steady[0][1])
        cpu_us = (steady[-1][2] - steady[0][2]) / frames * 1e6  # this process: the daemon (and the vehicle, if here)
    return {"lat": lat, "swing": swing, "source": source, "phases": phases, "daemon": d, "rtf": rtf, "cpu_us": cpu_us}


def swing_pipeline(cfg: CompanionConfig, run: PolicyRunner, cable: CableSource) -> tuple[FlightPipeline, np.ndarray]:
    """A pipeline already in the swing phase at the start point (and that point), for the
    synchronous core's benchmarks: every frame it gets runs the policy's whole path."""
    pipe = FlightPipeline(cfg, run, cable)
    start = pipe.params.start_ned_m(0.5)
    pipe.supervisor = SupervisorState(phase=Phase.SWING, phase_since_t_s=0.0, start_ned_m=start, hold_ned_m=start,
                                      takeoff_ned_m=start, cable_length_m=0.5, swing_start_t_s=0.0,
                                      last_good_pos_ned_m=start, last_good_t_s=0.0)  # fmt: skip
    pipe._on_enter(
        Phase.SWING,
        pipe.estimator.update(
            0.0, start, np.array([1.0, 0, 0, 0]), start + np.array([0.0, 0.0, 0.5])
        ),
    )
    return pipe, start


def core_only(d: Daemon, n_frames: int) -> tuple[list[float], list[float]]:
    """The synchronous core on synthetic swing frames: pipeline.step + encode + sendto (loopback)."""
    import socket

    from companion.link.codec import make_codec
    from companion.pipeline import FrameInput, VehicleView

    pipe, start = swing_pipeline(d.cfg, d.pipeline.runner, d.pipeline.estimator.cable)
    mav = make_codec(1, 191)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink.bind(("127.0.0.1", 0))
    addr = sink.getsockname()
    view = VehicleView(True, True, True, False)
    rng = np.random.default_rng(1)
    out: list[float] = []
    cpu: list[float] = []
    q = np.array([1.0, 0.0, 0.0, 0.0])
    for k in range(1, n_frames + 1):
        t = k / 250.0
        th = 0.3 * math.sin(4.43 * t)
        p = start + np.array([0.2 * math.sin(0.5 * t), 0.0, 0.0]) + rng.normal(0, 5e-4, 3)
        load = p + 0.5 * np.array([-math.sin(th), 0.0, math.cos(th)])
        c0 = time.thread_time()
        t0 = time.perf_counter()
        res = pipe.step(FrameInput(t, k, p, q, load), view)
        sp = res.setpoint
        msg = mav.set_position_target_local_ned_encode(res.time_boot_ms, 1, 1, 1, 0, *sp.pos_ned_m,  # type: ignore[union-attr]
                                                       *sp.vel_ned_m_s, *sp.acc_ned_m_s2, 0.0, 0.0)  # type: ignore[union-attr]  # fmt: skip
        sock.sendto(msg.pack(mav), addr)
        out.append(time.perf_counter() - t0)
        cpu.append(time.thread_time() - c0)
        pipe.finish(FrameInput(t, k, p, q, load))
        if k % 512 == 0:
            while True:
                try:
                    sink.setblocking(False)
                    sink.recv(4096)
                except BlockingIOError:
                    break
    sock.close()
    sink.close()
    return out, cpu


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=10_000)
    args = ap.parse_args()
    limit_blas_threads(1)  # as `companion run` does
    with tempfile.TemporaryDirectory() as tmp:
        inproc = asyncio.run(measure(args.frames, Path(tmp) / "a", separate_process=False))
        sep = asyncio.run(measure(args.frames, Path(tmp) / "b", separate_process=True))
        d = inproc["daemon"]
        core, core_cpu = core_only(d, args.frames)  # type: ignore[arg-type]
    lat: list[float] = inproc["lat"]  # type: ignore[assignment]
    swing: list[float] = inproc["swing"]  # type: ignore[assignment]
    full = percentiles_ms(lat)
    result = {
        "bench": "companion_latency",
        "what": "mocap frame arrival (the NatNet client's stamp after the parse) to the return of the "
        "setpoint's sendto, in the real daemon flying a lockstep sitl_mock vehicle (same process: "
        "the vehicle runs between frames, never inside this window)",
        "command": "python bench/companion_latency.py --frames " + str(args.frames),
        "frames": len(lat),
        "rate_hz": 250.0,
        **full,
        "target_p99_ms": 0.5,
        "meets_target": full["p99_ms"] <= 0.5,
        "swing_frames": len(swing),
        "swing": percentiles_ms(swing) if swing else None,
        "rtf": round(inproc["rtf"], 2),  # type: ignore[call-overload]
        "rtf_what": "simulation seconds per wall second of the whole lockstep loop (vehicle and daemon "
        "in one event loop)",
        "cpu_us_per_frame": round(inproc["cpu_us"], 1),  # type: ignore[call-overload]
        "cpu_what": "process CPU per frame of that loop: the vehicle's and the daemon's",
        "separate_process": {
            **percentiles_ms(sep["lat"]),  # type: ignore[arg-type]
            "rtf": round(sep["rtf"], 2),  # type: ignore[call-overload]
            "cpu_us_per_frame": round(sep["cpu_us"], 1),  # type: ignore[call-overload]
            "cpu_what": "the daemon's process CPU per frame (its writer threads included)",
            "what": "the same with sitl-mock in its own process: sendto on loopback wakes the waiting "
            "vehicle, so the OS scheduler's context switch lands inside the window",
        },
        "core_only": {**percentiles_ms(core), "what": "FlightPipeline.step + encode + sendto, swing phase, no event loop"},
        "core_only_cpu": {**percentiles_ms(core_cpu), "what": "the same frames in CPU time of the thread "
                          "(time.thread_time): the compute itself, without the preemption a shared machine adds"},
        "policy": inproc["source"],
        "load_average_1min": round(os.getloadavg()[0], 2),
        "cpus": os.cpu_count(),
        "python": sys.version.split()[0],
    }  # fmt: skip
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())

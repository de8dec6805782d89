"""Companion memory over a long lockstep flight: RSS and file descriptors flat within 5 %.

Flies the real :class:`companion.daemon.Daemon` against a lockstep ``sitl_mock``
vehicle in one process (the composition of :mod:`flights.trial`), with the
mission's hold stretched to ``--minutes`` of simulated time, and samples this
process's resident memory (after a garbage collection) and open file
descriptors once per simulated minute. The growth is measured from the first
sample after warm-up (the swing is over, every buffer has filled once) to the
last. Prints ONE JSON object. Usage: ``python bench/companion_memory.py [--minutes 30]``.
"""

from __future__ import annotations

import argparse
import asyncio
import dataclasses
import gc
import json
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np

from companion.daemon import Daemon
from companion.estimator import PoliciesCable
from companion.homogenized import PhysicalParams, load_artifact
from flights.spec import parse_campaign
from flights.trial import TrialJob, companion_config, vehicle_config
from sitl_mock.clock import ClockConfig, ClockMode
from sitl_mock.vehicle import MockVehicle, VehicleOptions


def rss_mb() -> float:
    """Resident set size of this process, MiB (Linux /proc)."""
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    return float("nan")


def open_fds() -> int:
    """Open file descriptors of this process."""
    return len(os.listdir("/proc/self/fd"))


async def fly(minutes: float, policy: str) -> dict[str, object]:
    spec = parse_campaign({"name": "memory", "policy": policy, "cables_m": [0.5], "trials": 1})
    job = TrialJob(spec, 0, 0.5, 0.062, 1)
    clock = ClockConfig(mode=ClockMode.LOCKSTEP, lockstep_timeout_s=0.5, lockstep_first_timeout_s=20.0)
    opts = VehicleOptions.ephemeral(clock, vehicle=vehicle_config(job), seed=1)
    samples: list[tuple[float, float, int, str]] = []
    with tempfile.TemporaryDirectory() as tmp:
        async with MockVehicle.start(opts) as v:
            cfg = companion_config(job, v, Path(tmp))
            cfg = dataclasses.replace(cfg, mission=dataclasses.replace(cfg.mission, hold_s=60.0 * minutes))
            runner = load_artifact(policy, PhysicalParams(0.85, 0.062))
            d = Daemon(cfg, runner, PoliciesCable("geometric", np.zeros(3), 0.5), run_dir=Path(tmp) / "run")
            per_minute = round(60.0 / v.dt_s)

            def listener(k: int, _s: object) -> None:
                if k % per_minute == 0:
                    gc.collect()
                    samples.append((v.sim_time_s, rss_mb(), open_fds(), d.pipeline.phase.value))

            v.add_frame_listener(listener)
            t0 = time.perf_counter()
            code = await d.run()
            wall = time.perf_counter() - t0
            exit_reason = d.exit_reason
            sim = v.sim_time_s
    hold = [s for s in samples if s[3] == "hold"]
    base, last = (hold[1], hold[-1]) if len(hold) >= 3 else (samples[0], samples[-1])
    return {
        "bench": "companion_memory",
        "policy": policy,
        "exit_code": code,
        "exit_reason": exit_reason,
        "sim_minutes": sim / 60.0,
        "wall_s": wall,
        "rtf": sim / wall,
        "rss_mb_start": base[1],
        "rss_mb_end": last[1],
        "rss_growth_pct": 100.0 * (last[1] - base[1]) / base[1],
        "fds_start": base[2],
        "fds_end": last[2],
        "fd_growth_pct": 100.0 * (last[2] - base[2]) / base[2],
        "samples": [{"t_s": round(t, 1), "rss_mb": round(r, 2), "fds": f, "phase": p} for t, r, f, p in samples],
        "target": "rss and fds within 5 % over the flight",
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=30.0, help="simulated minutes of hold")
    ap.add_argument("--policy", default="slung_load_accel")
    args = ap.parse_args()
    print(json.dumps(asyncio.run(fly(args.minutes, args.policy))))


if __name__ == "__main__":
    main()

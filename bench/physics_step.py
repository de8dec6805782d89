"""Benchmark: the mock's physics (and physics + cascaded controller) per 250 Hz frame.

Prints one JSON object: steps per second and the real-time factor at the
mocap rate, for ``SlungLoadPhysics.step`` alone and for one controller
update + one physics step (the mock vehicle's inner loop without MAVLink).
Usage: ``python bench/physics_step.py [--seconds 20] [--vehicle FILE]``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import time
from collections.abc import Callable

import numpy as np

from sitl_mock.control import CascadedController, Setpoint
from sitl_mock.native import loaded_modes
from sitl_mock.physics import AttitudeCommand, SlungLoadPhysics, hover_state
from sitl_mock.vehicle_config import DEFAULT_VEHICLE_FILE, VehicleConfig


def _timed(fn: Callable[[], None]) -> tuple[float, float]:
    """Wall-clock and CPU seconds of one call."""
    w0, c0 = time.perf_counter(), time.process_time()
    fn()
    return time.perf_counter() - w0, time.process_time() - c0


def _physics_only(cfg: VehicleConfig, n: int, dt_s: float) -> None:
    ph = SlungLoadPhysics(cfg, np.random.default_rng(0), hover_state(cfg, (0.0, 0.0, -2.0)))
    cmds = [AttitudeCommand.level(cfg.hover_thrust_nd * (1.0 + 0.01 * math.sin(k / 50.0))) for k in range(256)]
    for k in range(n):
        ph.step(dt_s, cmds[k & 255])


def _closed_loop(cfg: VehicleConfig, n: int, dt_s: float) -> None:
    ph = SlungLoadPhysics(cfg, np.random.default_rng(0), hover_state(cfg, (0.0, 0.0, -2.0)))
    ctl = CascadedController(cfg)
    sps = [Setpoint(pos_ned_m=np.array([0.5 * math.sin(k / 40.0), 0.0, -2.0])) for k in range(256)]
    s = ph.state
    for k in range(n):
        s = ph.step(dt_s, ctl.update(s, sps[k & 255], dt_s))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=20.0, help="simulated seconds per measurement")
    ap.add_argument("--vehicle", default=str(DEFAULT_VEHICLE_FILE), help="vehicle YAML file")
    args = ap.parse_args()
    cfg = VehicleConfig.from_yaml(args.vehicle)
    dt_s = 1.0 / cfg.mocap.rate_hz
    n = round(args.seconds / dt_s)
    phys_runs = [_timed(lambda: _physics_only(cfg, n, dt_s)) for _ in range(3)]
    loop_runs = [_timed(lambda: _closed_loop(cfg, n, dt_s)) for _ in range(3)]
    phys, phys_cpu = min(r[0] for r in phys_runs), min(r[1] for r in phys_runs)
    loop, loop_cpu = min(r[0] for r in loop_runs), min(r[1] for r in loop_runs)
    substeps = max(1, math.ceil(dt_s / cfg.physics.max_substep_s - 1e-9))
    print(
        json.dumps(
            {
                "bench": "physics_step",
                "vehicle": cfg.name,
                "rate_hz": cfg.mocap.rate_hz,
                "rk4_substeps_per_frame": substeps,
                "frames": n,
                "physics_steps_per_s": round(n / phys),
                "physics_us_per_step": round(phys / n * 1e6, 2),
                "physics_rtf": round(n * dt_s / phys, 1),
                "physics_cpu_us_per_step": round(phys_cpu / n * 1e6, 2),
                "physics_cpu_rtf": round(n * dt_s / phys_cpu, 1),
                "control_physics_steps_per_s": round(n / loop),
                "control_physics_us_per_step": round(loop / n * 1e6, 2),
                "control_physics_rtf": round(n * dt_s / loop, 1),
                "control_physics_cpu_us_per_step": round(loop_cpu / n * 1e6, 2),
                "control_physics_cpu_rtf": round(n * dt_s / loop_cpu, 1),
                "load_average_1min": round(os.getloadavg()[0], 2),
                "python": platform.python_version(),
                "sitl_mock_modules": loaded_modes(),  # compiled (mypyc) or python
                "note": "best of 3 runs; wall-clock numbers vary with the machine's load, CPU time much less",
            }
        )
    )


if __name__ == "__main__":
    main()

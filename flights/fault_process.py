"""A trial with the companion in its own process: ``companion run --config`` against the mock.

The mode of :func:`flights.trial.fly_trial` for faults that need a process
(``kill_companion``). The lockstep mock vehicle runs here; the companion is a
real ``companion run`` subprocess with the trial's configuration written as
YAML. Its phases are read from its log lines on stderr (``phase A -> B``). The
:class:`flights.faults.FaultDriver` SIGKILLs it (mid-swing: ``at_phase: swing``
fires :data:`flights.faults.KILL_AFTER_PHASE_S` into the phase); the vehicle
then flies on until its offboard-loss failsafe has acted. Verified from the
mock's event log: the failsafe within ``COM_OF_LOSS_T`` of the kill and its
action within ``COM_OF_LOSS_T + COM_FAIL_ACT_T``; and from the dead process's
files: ``flight.tlog`` and ``frames.hlf`` parse to their last complete record, and
the loss window (age at the kill of the oldest frame the log is missing, wall
time) is at most 100 ms.
"""

from __future__ import annotations

import asyncio
import bisect
import math
import os
import re
import signal
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from companion.config import config_to_dict
from companion.supervisor import AbortReason
from flights.faults import FaultDriver, log_check, read_tlog_stamps
from flights.results import TrialResult
from flights.trial import TrialJob, companion_config, vehicle_config
from sitl_mock.clock import ClockConfig, ClockMode
from sitl_mock.vehicle import MockVehicle, VehicleOptions

REPO = Path(__file__).resolve().parents[1]
_PHASE_LINE = re.compile(r"phase (\w+) -> (\w+)")
FRAME_MARGIN_S = 0.012
"""Three mocap frames: the failsafe timers are checked once per frame."""


@dataclass
class _Companion:
    """What the parent knows of the child: its phase and abort (from stderr), the kill."""

    proc: asyncio.subprocess.Process
    phase: str = "connect"
    abort: str | None = None
    lines: list[str] = field(default_factory=list)
    kill_unix_s: float = math.nan
    kill_wall_s: float = math.nan
    kill_sim_s: float = math.nan

    async def read_stderr(self) -> None:
        assert self.proc.stderr is not None
        async for raw in self.proc.stderr:
            line = raw.decode(errors="replace").rstrip()
            self.lines.append(line)
            m = _PHASE_LINE.search(line)
            if m is None:
                continue
            self.phase = m.group(2)
            if self.abort is None:
                for r in AbortReason:
                    if r.message in line:
                        self.abort = r.value
                        break


def _run_dir(root: Path) -> Path | None:
    runs = sorted(p for p in root.glob("run-*") if p.is_dir())
    return runs[-1] if runs else None


async def fly_trial_process(job: TrialJob, flush_interval_s: float | None = None) -> TrialResult:
    """Fly one trial against a ``companion run`` subprocess; see the module docstring.

    ``flush_interval_s`` overrides the companion's ``logs.flush_interval_s`` (None: its default).
    """
    c = job.campaign
    t_wall = time.perf_counter()
    clock = ClockConfig(
        mode=ClockMode.LOCKSTEP, lockstep_timeout_s=0.5, lockstep_first_timeout_s=30.0, free_run_max_rtf=5.0
    )
    options = VehicleOptions.ephemeral(clock, vehicle=vehicle_config(job), seed=job.seed)
    with tempfile.TemporaryDirectory(prefix="homolift-proc-") as tmp:
        root = job.run_dir or Path(tmp)
        root.mkdir(parents=True, exist_ok=True)
        async with MockVehicle.start(options) as v:
            cfg_path = root / "companion.yaml"
            data = config_to_dict(companion_config(job, v, root))
            if flush_interval_s is not None:
                data["logs"]["flush_interval_s"] = flush_interval_s
            cfg_path.write_text(yaml.safe_dump(data))
            env = dict(os.environ, PYTHONPATH=str(REPO), MAVLINK20="1")
            proc = await asyncio.create_subprocess_exec(
                sys.executable, "-m", "companion.cli", "run", "--config", str(cfg_path),
                stdin=asyncio.subprocess.DEVNULL, stdout=asyncio.subprocess.DEVNULL,
                stderr=asyncio.subprocess.PIPE, env=env, cwd=str(REPO),
            )  # fmt: skip
            comp = _Companion(proc)
            reader = asyncio.create_task(comp.read_stderr())
            frame_t: list[float] = []
            frame_wall: list[float] = []

            def kill() -> None:
                comp.kill_unix_s, comp.kill_wall_s, comp.kill_sim_s = time.time(), time.perf_counter(), v.sim_time_s
                if proc.returncode is None:
                    os.kill(proc.pid, signal.SIGKILL)

            driver = FaultDriver(c.faults, v, lambda: comp.phase, lambda: comp.abort, kill=kill)

            def listener(_k: int, s: Any) -> None:
                frame_t.append(float(s.t_s))
                frame_wall.append(time.perf_counter())
                driver.on_frame(float(s.t_s))

            v.add_frame_listener(listener)
            loss_t = float(v.params["COM_OF_LOSS_T"])
            act_t = float(v.params["COM_FAIL_ACT_T"])
            outcome = "companion exited before the kill"
            try:
                async with asyncio.timeout(job.wall_timeout_s):
                    await proc.wait()
                    if math.isfinite(comp.kill_sim_s):
                        outcome = "killed (SIGKILL)"
                        end_s = comp.kill_sim_s + loss_t + act_t + 1.0
                        await v.wait_until(lambda veh: veh.sim_time_s >= end_s, job.wall_timeout_s)
            except TimeoutError:
                outcome = f"timeout after {job.wall_timeout_s:.0f} s wall"
                if proc.returncode is None:
                    proc.kill()
                    await proc.wait()
            reader.cancel()
            await asyncio.gather(reader, return_exceptions=True)
        run_dir = _run_dir(root)
        checked = log_check(run_dir) if run_dir is not None else {"frame_rows": 0.0, "tlog_records": 0.0}
        extra = dict(checked, com_of_loss_t_s=loss_t, com_fail_act_t_s=act_t)
        if run_dir is not None and math.isfinite(comp.kill_sim_s):
            extra.update(_loss_windows(run_dir, checked, comp, frame_t, frame_wall))
    reactions = driver.reactions(comp.phase, extra)
    timings = {"kill": comp.kill_sim_s} if math.isfinite(comp.kill_sim_s) else {}
    return TrialResult(
        campaign=c.name, index=job.index, seed=job.seed, cable_m=job.cable_m, load_kg=job.load_kg,
        policy=c.policy, error_m=math.nan, success=False, peak_angle_deg=math.nan, cable_measured_m=math.nan,
        outcome=outcome, timings_s=timings, wall_s=time.perf_counter() - t_wall,
        faults=tuple(r.to_json() for r in reactions),
    )  # fmt: skip


def _loss_windows(
    run_dir: Path, checked: dict[str, float], comp: _Companion, frame_t: list[float], frame_wall: list[float]
) -> dict[str, float]:
    """Loss windows of both logs at the kill (wall seconds), and the frame log's in simulation time.

    Frame log: the oldest frame the mock emitted before the kill that has no row
    (the first after the last logged one); its age at the kill, on the wall clock
    (a vehicle's clock) and on the simulation clock. ``.tlog``: the kill's unix time
    minus the last whole record's stamp (the companion writes one every frame).
    """
    out: dict[str, float] = {}
    last_t = checked.get("last_frame_t_s", -math.inf)
    i = bisect.bisect_right(frame_t, last_t + 1e-9)
    if i < len(frame_t) and frame_t[i] <= comp.kill_sim_s + 1e-9:
        out["frame_loss_window_s"] = max(0.0, comp.kill_wall_s - frame_wall[i])
        out["frame_loss_window_sim_s"] = max(0.0, comp.kill_sim_s - frame_t[i])
    else:
        out["frame_loss_window_s"] = out["frame_loss_window_sim_s"] = 0.0
    stamps = read_tlog_stamps(run_dir / "flight.tlog") if (run_dir / "flight.tlog").exists() else []
    out["tlog_loss_window_s"] = max(0.0, comp.kill_unix_s - stamps[-1]) if stamps else math.inf
    out["loss_window_s"] = max(out["frame_loss_window_s"], out["tlog_loss_window_s"])
    return out


def failsafe_in_time(reaction: dict[str, Any]) -> bool:
    """The vehicle's offboard failsafe within COM_OF_LOSS_T of the kill, its action within + COM_FAIL_ACT_T."""
    x = reaction.get("extra", {})
    loss_t, act_t = x.get("com_of_loss_t_s", math.nan), x.get("com_fail_act_t_s", math.nan)
    fs, act = reaction.get("vehicle_failsafe_after_s", math.nan), reaction.get("vehicle_action_after_s", math.nan)
    return bool(
        reaction.get("vehicle_failsafe") == "offboard"
        and fs <= loss_t + FRAME_MARGIN_S
        and act <= loss_t + act_t + FRAME_MARGIN_S
    )

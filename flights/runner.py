"""The campaign runner: trials in parallel worker processes, results and status back to the parent.

``N`` worker processes (``--jobs N``, spawned, not forked: each starts clean
with no event loop or threads inherited) take :class:`flights.trial.TrialJob`
items from a queue and fly them one after another; each worker owns a slot
and its companion publishes status datagrams to that slot's loopback port,
which the parent reads for the dashboard. Results come back on a result
queue. A worker that dies (a crash is a result too) is reported as a failed
trial with the reason, never a hung campaign: the parent notices a dead
worker and a trial that overran its wall timeout.
"""

from __future__ import annotations

import math
import multiprocessing as mp
import queue
import socket
import time
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from flights.results import CampaignResult, TrialResult
from flights.spec import CampaignSpec

STOP = None


@dataclass(frozen=True, slots=True)
class Progress:
    """What the parent knows at one instant (for the dashboard)."""

    running: dict[int, tuple[str, int, float]]
    """slot -> (campaign, trial index, cable) now flying."""
    status: dict[int, dict[str, Any]]
    """slot -> the latest status document of its companion."""
    done: list[TrialResult]


def _worker(slot: int, jobs: Any, results: Any, status_port: int | None) -> None:
    """A worker process: fly jobs until the STOP marker.

    The companion's log lines go to ``companion.log`` in the trial's run folder
    (when there is one) and, without a dashboard, warnings also to stderr; with
    a dashboard nothing is printed, which would tear the live display.
    """
    import dataclasses
    import logging

    from flights.trial import run_trial

    root = logging.getLogger()
    root.setLevel(logging.INFO)
    # with a dashboard a NullHandler, so that logging's last-resort handler stays silent too
    console = logging.NullHandler() if status_port is not None else logging.StreamHandler()
    console.setLevel(logging.WARNING)
    root.addHandler(console)
    import os

    parent = os.getppid()
    while True:
        try:
            job = jobs.get(timeout=1.0)
        except queue.Empty:
            if os.getppid() != parent:  # the campaign process is gone: nobody reads results
                return
            continue
        if job is STOP:
            return
        if status_port is not None:
            job = dataclasses.replace(job, status_address=f"udp:127.0.0.1:{status_port}")
        results.put(("start", slot, (job.campaign.name, job.index, job.cable_m)))
        file_handler = None
        if job.run_dir is not None:
            job.run_dir.mkdir(parents=True, exist_ok=True)
            file_handler = logging.FileHandler(job.run_dir / "companion.log")
            file_handler.setFormatter(logging.Formatter("%(asctime)s %(name)s %(levelname)s %(message)s"))
            root.addHandler(file_handler)
        try:
            res = run_trial(job)
        except Exception as exc:  # a crash is a failed trial with its reason, not a hung campaign
            res = _failed(job, f"crashed: {type(exc).__name__}: {exc}")
            logging.getLogger(__name__).error("%s", traceback.format_exc())
        finally:
            if file_handler is not None:
                root.removeHandler(file_handler)
                file_handler.close()
        results.put(("done", slot, res))


def _failed(job: Any, reason: str) -> TrialResult:
    return TrialResult(
        campaign=job.campaign.name, index=job.index, seed=job.seed, cable_m=job.cable_m,
        load_kg=job.load_kg, policy=job.campaign.policy, error_m=math.nan, success=False,
        peak_angle_deg=math.nan, cable_measured_m=math.nan, outcome=reason,
    )


def fly_campaigns(
    campaigns: Sequence[CampaignSpec],
    jobs: int = 2,
    run_root: Path | None = None,
    on_progress: Callable[[Progress], None] | None = None,
    status: bool = False,
    wall_timeout_s: float = 300.0,
) -> list[CampaignResult]:
    """Fly every trial of every campaign; results in campaign order, trials in index order."""
    from flights.trial import TrialJob

    ctx = mp.get_context("spawn")
    job_q: Any = ctx.Queue()
    res_q: Any = ctx.Queue()
    all_jobs = []
    for c in campaigns:
        for index, cable, load, seed in c.trial_layout():
            run_dir = None if run_root is None else run_root / c.name / f"trial_{index:03d}"
            all_jobs.append(TrialJob(c, index, cable, load, seed, run_dir, None, wall_timeout_s))
    n_workers = max(1, min(jobs, len(all_jobs)))
    socks: list[socket.socket] = []
    if status:
        for _ in range(n_workers):
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            s.bind(("127.0.0.1", 0))
            s.setblocking(False)
            socks.append(s)
    for j in all_jobs:
        job_q.put(j)
    for _ in range(n_workers):
        job_q.put(STOP)
    def spawn(k: int) -> Any:
        w = ctx.Process(
            target=_worker,
            args=(k, job_q, res_q, socks[k].getsockname()[1] if socks else None),
            name=f"trial-worker-{k}",
            daemon=True,
        )
        w.start()
        return w

    t0 = time.perf_counter()
    workers = [spawn(k) for k in range(n_workers)]
    running: dict[int, tuple[str, int, float]] = {}
    started_at: dict[int, float] = {}
    status_docs: dict[int, dict[str, Any]] = {}
    done: list[TrialResult] = []
    try:
        while len(done) < len(all_jobs):
            try:
                kind, slot, payload = res_q.get(timeout=0.1)
                if kind == "start":
                    running[slot] = payload
                    started_at[slot] = time.perf_counter()
                else:
                    done.append(payload)
                    running.pop(slot, None)
                    status_docs.pop(slot, None)
            except queue.Empty:
                pass
            _read_status(socks, status_docs)
            _reap(workers, running, started_at, all_jobs, done, wall_timeout_s, spawn)
            if on_progress is not None:
                on_progress(Progress(dict(running), dict(status_docs), list(done)))
    finally:
        for w in workers:
            w.join(timeout=5.0)
            if w.is_alive():
                w.kill()
        for s in socks:
            s.close()
    wall = time.perf_counter() - t0
    out = []
    for c in campaigns:
        trials = sorted((t for t in done if t.campaign == c.name), key=lambda t: t.index)
        out.append(CampaignResult(c.name, c.policy, c.target.tolerance_m, tuple(trials), wall))
    return out


def _read_status(socks: list[socket.socket], docs: dict[int, dict[str, Any]]) -> None:
    from companion.status import parse_status

    for slot, s in enumerate(socks):
        for _ in range(64):
            try:
                data = s.recv(65536)
            except BlockingIOError:
                break
            try:
                docs[slot] = parse_status(data)
            except ValueError:
                continue


def _reap(
    workers: list[Any],
    running: dict[int, tuple[str, int, float]],
    started_at: dict[int, float],
    all_jobs: list[Any],
    done: list[TrialResult],
    wall_timeout_s: float,
    spawn: Callable[[int], Any],
) -> None:
    """A dead worker or an overrun trial becomes a failed result; the slot gets a new worker."""
    now = time.perf_counter()
    for slot, w in enumerate(workers):
        if slot not in running:
            continue
        overran = now - started_at[slot] > wall_timeout_s + 30.0
        if w.is_alive() and not overran:
            continue
        name, index, _cable = running.pop(slot)
        job = next(j for j in all_jobs if j.campaign.name == name and j.index == index)
        reason = f"worker died (exit code {w.exitcode})" if not w.is_alive() else "trial overran its wall timeout"
        done.append(_failed(job, reason))
        if w.is_alive():
            w.kill()
            w.join(timeout=5.0)
        workers[slot] = spawn(slot)

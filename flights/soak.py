"""The soak run: hours of lockstep trials with random faults, in one process, checked for leaks.

``python -m flights.soak flights/soak.yaml [--trials N] [--json OUT]`` flies the
campaign's trials one after the other *in this process* (:func:`flights.trial.fly_trial`:
a lockstep mock vehicle and the real daemon over loopback sockets), so whatever a
trial leaks stays here to be measured. Each trial gets 1 to 3 faults drawn from
the campaign's ``faults`` (the pool) with a generator seeded by the campaign's
seed: a drawn fault keeps its kind and value, fires at a random flight phase
(or its own ``at_s``) and lasts its duration scaled by a factor in [0.5, 2].
After every trial the process's resident memory and open file descriptors are
sampled. The verdict (one JSON object, and a table):

* simulated time flown (the campaign is sized for at least two hours);
* memory and descriptors flat (and, for the record, the number of Python objects): the median of the last tenth of the samples within
  5 % (memory) and equal within 5 % (descriptors) of the median of the first tenth
  after a warm-up trial;
* no lost frames: every trial's ``frames.hlf`` holds a row for every frame the
  daemon processed, in order, and its ``.tlog`` parses (:func:`flights.faults.log_check`);
* every trial ended in a defined phase: the companion idle, the vehicle disarmed
  (no timeout, no crash).

It is a command, not a test: the full campaign flies for about an hour of wall time.
"""

from __future__ import annotations

import argparse
import asyncio
import dataclasses
import gc
import json
import math
import os
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from flights.spec import CampaignSpec, FaultSpec, load_campaign

PHASES = ("takeoff", "go_to_start", "settle", "swing", "hold", "land")
FLAT_TOLERANCE = 0.05


def draw_faults(pool: tuple[FaultSpec, ...], rng: np.random.Generator) -> tuple[FaultSpec, ...]:
    """1 to 3 faults from the pool: random phase (for phase-triggered ones), duration x [0.5, 2]."""
    if not pool:
        return ()
    k = int(rng.integers(1, min(3, len(pool)) + 1))
    out = []
    for i in rng.choice(len(pool), size=k, replace=False):
        f = pool[int(i)]
        phase = f.at_phase if f.at_phase is None else str(rng.choice(PHASES))
        scale = float(rng.uniform(0.5, 2.0))
        out.append(dataclasses.replace(f, at_phase=phase, duration_s=f.duration_s * scale))
    return tuple(out)


def rss_bytes() -> int:
    """Resident set size of this process (Linux ``/proc/self/statm``) after a full collection and
    ``malloc_trim`` (freed heap handed back, so the figure is live memory, not the allocator's peak)."""
    import contextlib
    import ctypes

    gc.collect()
    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL("libc.so.6").malloc_trim(0)
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def open_fds() -> int:
    """Open file descriptors of this process."""
    return len(os.listdir("/proc/self/fd"))


def _flat(samples: list[float]) -> dict[str, float | bool]:
    """First-tenth vs last-tenth medians (after the first, warm-up sample)."""
    body = samples[1:] if len(samples) > 2 else samples
    n = max(1, len(body) // 10)
    first, last = statistics.median(body[:n]), statistics.median(body[-n:])
    growth = (last - first) / first if first else 0.0
    return {"first": first, "last": last, "growth": growth, "flat": growth <= FLAT_TOLERANCE}


def soak(spec: CampaignSpec, trials: int, log_root: Path, progress: Any = None) -> dict[str, Any]:
    """Fly ``trials`` trials of ``spec`` with random faults, here; the verdict document."""
    from flights.trial import TrialJob, fly_trial

    rng = np.random.default_rng(spec.seed)
    rows: list[dict[str, Any]] = []
    mem: list[float] = []
    fds: list[float] = []
    objects: list[float] = []
    t0 = time.perf_counter()
    for index, cable, load, seed in spec.trial_layout()[:trials]:
        faults = draw_faults(spec.faults, rng)
        job = TrialJob(dataclasses.replace(spec, faults=faults), index, cable, load, seed,
                       run_dir=log_root / f"trial_{index:04d}")  # fmt: skip
        try:
            r = asyncio.run(fly_trial(job))
            outcome, reactions, sim_s = r.outcome, r.faults, max(r.timings_s.values(), default=0.0)
        except Exception as exc:  # a crash is an undefined ending, recorded, and the soak goes on
            outcome, reactions, sim_s = f"crashed: {type(exc).__name__}: {exc}", (), 0.0
        extra = reactions[0]["extra"] if reactions else {}
        final = reactions[0]["final_phase"] if reactions else ""
        armed = bool(reactions[0]["vehicle_armed_at_end"]) if reactions else True
        lost = extra.get("frames_lost", math.nan)
        row = {
            "index": index, "cable_m": cable, "faults": [f"{f.kind}@{f.at_phase or f.at_s}" for f in faults],
            "outcome": outcome, "sim_s": sim_s, "final_phase": final, "vehicle_armed_at_end": armed,
            "frames_lost": lost, "frame_gaps": extra.get("frame_gaps", math.nan),
            "tlog_records": extra.get("tlog_records", 0.0),
            "defined": final == "idle" and not armed and not outcome.startswith(("timeout", "crashed")),
            "logs_ok": lost == 0 and extra.get("frame_gaps", 1.0) == 0 and extra.get("tlog_records", 0.0) > 0,
        }  # fmt: skip
        rows.append(row)
        mem.append(float(rss_bytes()))
        fds.append(float(open_fds()))
        objects.append(float(len(gc.get_objects())))
        for p in sorted((log_root / f"trial_{index:04d}").glob("*")):
            p.unlink()  # the logs were checked; the disk stays flat too
        if progress is not None:
            progress(row, mem[-1], fds[-1])
    sim_total = sum(r["sim_s"] for r in rows)
    doc = {
        "trials": len(rows),
        "simulated_s": sim_total,
        "simulated_h": sim_total / 3600.0,
        "wall_s": time.perf_counter() - t0,
        "memory_rss_bytes": _flat(mem),
        "open_fds": _flat(fds),
        "python_objects": _flat(objects),
        "trials_with_lost_frames": sum(not r["logs_ok"] for r in rows),
        "trials_without_defined_ending": sum(not r["defined"] for r in rows),
        "faults_injected": sum(len(r["faults"]) for r in rows),
    }
    doc["ok"] = bool(
        doc["memory_rss_bytes"]["flat"] and doc["open_fds"]["flat"]
        and doc["trials_with_lost_frames"] == 0 and doc["trials_without_defined_ending"] == 0
    )  # fmt: skip
    doc["rows"] = rows
    return doc


def main(argv: list[str] | None = None) -> int:
    """The command; exit 0 when the soak passed, 1 when a check failed, 2 on a bad file."""
    import logging
    import tempfile

    from rich.console import Console
    from rich.table import Table

    from flights.spec import SpecError

    p = argparse.ArgumentParser(prog="python -m flights.soak", description=__doc__.splitlines()[0])
    p.add_argument("file", type=Path, nargs="?", default=Path(__file__).with_name("soak.yaml"))
    p.add_argument("--trials", type=int, default=None, help="fly only the first N trials (a shortened soak)")
    p.add_argument("--json", type=Path, default=None, metavar="OUT", help="write the verdict and every trial")
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.ERROR)
    console = Console(stderr=True)
    try:
        spec = load_campaign(args.file)
    except SpecError as exc:
        console.print(f"[red]cannot fly:[/] {exc}")
        return 2
    n = spec.trials if args.trials is None else max(1, min(args.trials, spec.trials))

    def progress(row: dict[str, Any], mem: float, fds: float) -> None:
        console.print(f"#{row['index']} {row['outcome'][:40]} sim {row['sim_s']:.1f} s "
                      f"rss {mem / 2**20:.1f} MiB fds {fds:.0f} {'' if row['logs_ok'] else 'LOST FRAMES'}")  # fmt: skip

    with tempfile.TemporaryDirectory(prefix="homolift-soak-") as tmp:
        doc = soak(spec, n, Path(tmp), progress)
    table = Table(title=f"soak {spec.name}: {doc['trials']} trials, {doc['simulated_h']:.2f} simulated hours")
    table.add_column("check")
    table.add_column("value", justify="right")
    table.add_column("ok")
    m, f = doc["memory_rss_bytes"], doc["open_fds"]
    table.add_row("memory RSS (first -> last tenth)",
                  f"{m['first'] / 2**20:.1f} -> {m['last'] / 2**20:.1f} MiB ({100 * m['growth']:+.1f} %)", str(m["flat"]))
    table.add_row("open fds (first -> last tenth)", f"{f['first']:.0f} -> {f['last']:.0f}", str(f["flat"]))
    table.add_row("trials with lost frames", str(doc["trials_with_lost_frames"]), str(doc["trials_with_lost_frames"] == 0))
    table.add_row("trials without a defined ending", str(doc["trials_without_defined_ending"]),
                  str(doc["trials_without_defined_ending"] == 0))
    table.add_row("faults injected", str(doc["faults_injected"]), "")  # fmt: skip
    console.print(table)
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(doc, indent=2))
    print(json.dumps({k: v for k, v in doc.items() if k != "rows"}))
    return 0 if doc["ok"] else 1


if __name__ == "__main__":
    sys.exit(main())

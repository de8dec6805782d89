"""Crash-safe logs of the whole daemon: ``companion run`` SIGKILLed mid-swing against the mock.

The real ``companion run --config`` process flies a lockstep mock vehicle
(:func:`flights.fault_process.fly_trial_process`) and is killed one second into
the swing. Then, from the mock's event log, the vehicle's offboard-loss failsafe
fired within ``COM_OF_LOSS_T`` of the kill and its action within
``COM_OF_LOSS_T + COM_FAIL_ACT_T``; and from the dead process's files, the
``.tlog`` (read by pymavlink) and ``frames.hlf`` parse to their last complete
record, the frame numbers without a hole, and the oldest frame missing from each
log was at most 100 ms old at the kill. The companion runs with
``logs.flush_interval_s: 0.05`` (the default): each log's writer thread wakes every half
interval and writes what the control loop buffered since (the frame rows used to pass a
second, event-loop buffer as well, which under load put the worst case past 100 ms). (The
writers alone are tested in ``tests/companion/test_logs.py``.)
"""

from __future__ import annotations

import asyncio
import json
import math
from pathlib import Path

import numpy as np
import pytest

from companion.logs.framelog import read_framelog
from flights.fault_process import failsafe_in_time, fly_trial_process
from flights.faults import read_tlog_stamps
from flights.spec import parse_campaign
from flights.trial import TrialJob
from tests.companion.conftest import make_artifact

pytestmark = pytest.mark.timeout(120)


def test_sigkill_mid_swing_failsafe_and_logs(tmp_path: Path) -> None:
    zoo = tmp_path / "zoo"
    make_artifact(zoo, name="tiny_accel")
    campaign = parse_campaign({
        "schema_version": 1, "name": "kill", "policy": "tiny_accel", "policy_dir": str(zoo),
        "cables_m": [0.5], "trials": 1, "seed": 4,
        "faults": [{"kind": "kill_companion", "at_phase": "swing"}],
    })  # fmt: skip
    run_root = tmp_path / "run"
    result = asyncio.run(
        fly_trial_process(TrialJob(campaign, 0, 0.5, 0.062, 4, run_dir=run_root, wall_timeout_s=90.0), 0.05)
    )
    assert result.outcome == "killed (SIGKILL)", result.outcome
    (r,) = result.faults
    x = r["extra"]
    print(json.dumps({k: x[k] for k in sorted(x)}))
    assert r["phase_at_start"] == "swing"
    # the vehicle's own failsafe flew it: offboard lost after COM_OF_LOSS_T, its action after the grace
    assert r["vehicle_failsafe"] == "offboard"
    assert r["vehicle_action"].startswith("action.")
    assert failsafe_in_time(r), r
    assert x["com_of_loss_t_s"] - 0.01 <= r["vehicle_failsafe_after_s"]
    # the dead process's logs parse to their last complete record
    (run_dir,) = [p for p in run_root.glob("run-*") if p.is_dir()]
    log = read_framelog(run_dir / "frames.hlf")
    real = log.columns["synthetic"] == 0.0
    assert log.rows > 1000 and x["frame_gaps"] == 0
    numbers = log.columns["frame"][real]
    assert np.all(np.diff(numbers) == 1)  # lockstep: every frame answered and logged, in order
    assert math.isclose(float(log.columns["t_s"][-1]), x["last_frame_t_s"])
    stamps = read_tlog_stamps(run_dir / "flight.tlog")
    assert len(stamps) == x["tlog_records"] > 1000 and stamps == sorted(stamps)
    # ... losing at most 100 ms (age at the kill of the oldest missing frame / record)
    assert x["frame_loss_window_s"] <= 0.1, x
    assert x["tlog_loss_window_s"] <= 0.1, x

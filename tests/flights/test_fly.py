"""``companion fly --sim`` end to end: worker processes, mock vehicles, the real daemon, outputs."""

from __future__ import annotations

import asyncio
import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from companion.cli import main
from companion.logs.framelog import read_framelog
from flights.spec import parse_campaign
from flights.trial import TrialJob, fly_trial
from tests.companion.conftest import make_artifact

pytestmark = pytest.mark.timeout(240)


def test_fly_two_trials_writes_json_report_and_logs(tmp_path: Path) -> None:
    zoo = tmp_path / "zoo"
    make_artifact(zoo, name="tiny_accel")
    campaign = {
        "schema_version": 1, "name": "smoke", "policy": "tiny_accel", "policy_dir": str(zoo),
        "cables_m": [0.5, 0.75], "trials": 2, "seed": 5,
    }  # fmt: skip
    f = tmp_path / "smoke.yaml"
    f.write_text(yaml.safe_dump(campaign))
    out, rep, logs = tmp_path / "r.json", tmp_path / "rep", tmp_path / "logs"
    code = main(["fly", str(f), "--sim", "--jobs", "2", "--json", str(out), "--report", str(rep), "--logs", str(logs)])
    assert code == 0
    doc = json.loads(out.read_text())
    trials = doc["campaigns"][0]["trials"]
    assert [t["index"] for t in trials] == [0, 1]
    assert [t["cable_m"] for t in trials] == [0.5, 0.75]
    for t in trials:
        # a random tiny policy does not reach the target, but the mission is whole and scored
        assert t["outcome"] == "landed", t["outcome"]
        assert math.isfinite(t["error_m"]) and t["error_m"] > 0.05 and not t["success"]
        assert abs(t["cable_measured_m"] - t["cable_m"]) < 0.01
        assert list(t["timings_s"])[:3] == ["connect", "preflight", "arm"]
    assert doc["campaigns"][0]["overall"]["success_rate"] == 0.0
    assert (rep / "report.md").exists() and (rep / "smoke_path.png").exists()
    for k in (0, 1):
        d = logs / "smoke" / f"trial_{k:03d}"
        assert (d / "flight.tlog").stat().st_size > 0 and (d / "frames.hlf").stat().st_size > 0
    # the success floor turns a miss into a failing exit code (what .ci/run relies on)
    assert main(["fly", str(f), "--sim", "--trials", "1", "--jobs", "1", "--min-success", "1.0"]) == 1


def test_fly_refuses_bad_input(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("schema_version: 1\nname: x\npolicy: p\ncables_m: [0.5]\ntrials: 1\ncolour: red\n")
    assert main(["fly", str(bad), "--sim"]) == 2
    good = Path(__file__).parents[2] / "flights" / "ci_smoke.yaml"
    assert main(["fly", str(good)]) == 2  # no --sim: nothing to fly against
    assert main(["fly", str(good), str(good), "--sim"]) == 2  # the same campaign twice


def test_a_lockstep_trial_is_repeatable_frame_for_frame(tmp_path: Path) -> None:
    """The same trial twice (mock vehicle + real daemon over loopback, lockstep, one seed):
    the companion's frame logs agree in every column but its own compute time."""
    zoo = tmp_path / "zoo"
    make_artifact(zoo, name="tiny_accel")
    spec = parse_campaign({
        "schema_version": 1, "name": "again", "policy": "tiny_accel", "policy_dir": str(zoo),
        "cables_m": [0.5], "trials": 1, "seed": 11, "mocap_noise_m": 0.0005,
    })  # fmt: skip
    logs = []
    for rep in range(2):
        run = tmp_path / f"run{rep}"
        result = asyncio.run(fly_trial(TrialJob(spec, 0, 0.5, 0.062, 11, run_dir=run)))
        assert result.outcome == "landed", result.outcome
        logs.append(read_framelog(next(run.rglob("frames.hlf"))).columns)
    a, b = logs
    assert a.keys() == b.keys() and len(a["frame"]) > 2000
    for name in a.keys() - {"compute_s"}:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)

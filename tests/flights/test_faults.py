"""The fault campaign's parts: the driver's timing and knobs, the expectations, the soak's draws,
and one real trial with a fault hooked into :func:`flights.trial.fly_trial`."""

from __future__ import annotations

import asyncio
import math
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from flights.fault_report import evaluate, expected, fault_campaign, load_fault_campaign
from flights.faults import FaultDriver, lockstep_timeout_s, needs_process
from flights.soak import draw_faults
from flights.spec import FaultSpec, parse_campaign
from flights.trial import TrialJob, fly_trial
from sitl_mock.events import EventKind, EventLog
from tests.companion.conftest import make_artifact

REPO = Path(__file__).resolve().parents[2]


class _Faults:
    def __init__(self) -> None:
        self.calls: list[tuple[str, Any]] = []

    def __getattr__(self, name: str) -> Any:
        return lambda *a, **k: self.calls.append((name, a or k))


def _vehicle() -> Any:
    return SimpleNamespace(
        faults=_Faults(), events=EventLog(), is_armed=False, _pacer=SimpleNamespace(is_free_running=False),
        options=SimpleNamespace(clock=SimpleNamespace(free_run_max_rtf=5.0)),
    )


def test_driver_applies_at_phase_for_duration_and_observes() -> None:
    v = _vehicle()
    phase = ["takeoff"]
    abort: list[str | None] = [None]
    spec = (FaultSpec("mocap_dropout", at_phase="swing", duration_s=0.1),
            FaultSpec("packet_loss", at_s=0.02, value=0.3))  # fmt: skip
    d = FaultDriver(spec, v, lambda: phase[0], lambda: abort[0])
    dt = 0.004
    for k in range(1, 101):
        t = k * dt
        if k == 10:
            phase[0] = "swing"
        if k == 20:
            abort[0], phase[0] = "mocap_stale", "hold"
            v.events.add(t, EventKind.FAILSAFE, "offboard")
        d.on_frame(t)
        if k == 12:
            assert v._pacer.is_free_running  # withheld frames pace the lockstep vehicle as free-running
    calls = v.faults.calls
    assert calls[0] == ("set_link", {"loss_probability": 0.3})  # at t = 0.02 s, never undone (duration 0)
    assert ("mocap_dropped", (True,)) in calls and ("mocap_dropped", (False,)) in calls
    dropout, loss = d.reactions("idle")
    assert dropout.started_s == pytest.approx(0.04) and dropout.ended_s == pytest.approx(0.14)
    assert dropout.abort == "mocap_stale" and dropout.abort_after_s == pytest.approx(0.04)
    assert dropout.phases_after == ("swing", "hold")
    assert dropout.vehicle_failsafe == "offboard" and dropout.vehicle_failsafe_after_s == pytest.approx(0.04)
    assert loss.started_s == pytest.approx(0.02) and math.isnan(loss.ended_s)


def test_a_phase_passed_between_two_frames_still_triggers_its_fault() -> None:
    """A go-to-start that is already at the start lasts less than a frame: its fault fires at
    the first frame of the next phase of the chain, and never after an abort skipped it."""
    v = _vehicle()
    phase = ["takeoff"]
    d = FaultDriver((FaultSpec("mocap_dropout", at_phase="go_to_start", duration_s=0.1),), v, lambda: phase[0])
    for k in range(1, 51):
        if k == 10:
            phase[0] = "settle"  # go_to_start came and went between frames 9 and 10
        d.on_frame(k * 0.004)
    (r,) = d.reactions("idle")
    assert r.started_s == pytest.approx(0.04) and r.phase_at_start == "settle"
    v2 = _vehicle()
    phase2 = ["takeoff"]
    d2 = FaultDriver((FaultSpec("mocap_dropout", at_phase="go_to_start", duration_s=0.1),), v2, lambda: phase2[0])
    for k in range(1, 51):
        if k == 10:
            phase2[0] = "hold"  # an abort in take-off: go_to_start never happens
        d2.on_frame(k * 0.004)
    (r2,) = d2.reactions("idle")
    assert math.isnan(r2.started_s) and v2.faults.calls == []


def test_driver_wraps_the_policy_for_nan_and_needs_a_process_to_kill() -> None:
    runner = SimpleNamespace(act=lambda obs: np.array([0.25]))
    d = FaultDriver((FaultSpec("nan_policy", at_phase="swing", duration_s=0.008),), _vehicle(), lambda: "swing",
                    runner=runner)  # fmt: skip
    assert runner.act(np.zeros(4))[0] == 0.25
    d.on_frame(0.004)
    assert math.isnan(runner.act(np.zeros(4))[0])
    d.on_frame(0.008)
    d.on_frame(0.012)
    assert runner.act(np.zeros(4))[0] == 0.25
    assert d.reactions()[0].policy_nan_outputs == 1
    kill = (FaultSpec("kill_companion", at_phase="swing"),)
    assert needs_process(kill)
    with pytest.raises(ValueError, match="own process"):
        FaultDriver(kill, _vehicle(), lambda: "swing")
    assert lockstep_timeout_s((FaultSpec("link_loss", at_s=1.0),), 0.5) == 0.05
    assert lockstep_timeout_s((FaultSpec("mocap_dropout", at_s=1.0),), 0.5) == 0.5


def test_shipped_fault_campaign_and_its_expectations() -> None:
    fc = load_fault_campaign(REPO / "flights" / "faults.yaml")
    assert len(fc.cases) == 34 and len({c.name for c in fc.cases}) == 34
    by = {c.name: c for c in fc.cases}
    assert by["mocap_dropout_20ms_swing"].expect == ("none",)
    assert by["mocap_dropout_100ms_swing"].expect == ("none", "mocap_stale")  # at the 25-frame threshold
    assert by["mocap_dropout_500ms_settle"].expect == ("mocap_stale",)
    assert by["mocap_dropout_2000ms_land"].expect == ("none",)
    assert by["link_loss_10s_swing"].expect == ("link_lost",)
    assert by["link_loss_1.5s_swing"].expect_vehicle == ("offboard",)
    assert by["kill_companion_swing"].expect_vehicle == ("offboard",)
    assert [s.trials for s in fc.specs()] == [1] * 34
    spec = fc.spec
    assert expected(FaultSpec("cable_change", at_phase="settle", value=9.0), spec)[0] == ("cable_out_of_range",)
    # a NaN policy aborts the swing (hold, then land) whenever the swing samples it while it is on
    assert by["nan_policy_swing"].expect == ("policy_fault",)
    assert by["nan_policy_swing"].expect_vehicle == ("none",)
    assert expected(FaultSpec("nan_policy", at_phase="takeoff"), spec)[0] == ("policy_fault",)
    assert expected(FaultSpec("nan_policy", at_phase="swing", duration_s=0.001), spec)[0] == ("none", "policy_fault")
    assert expected(FaultSpec("nan_policy", at_phase="swing", duration_s=0.5), spec)[0] == ("policy_fault",)
    assert expected(FaultSpec("nan_policy", at_phase="hold"), spec)[0] == ("none",)


def test_soak_draws_are_seeded() -> None:
    pool = (FaultSpec("mocap_dropout", at_phase="swing", duration_s=1.0), FaultSpec("packet_loss", at_s=2.0, value=0.1))
    a = [draw_faults(pool, np.random.default_rng(3)) for _ in range(2)]
    assert a[0] == a[1] and 1 <= len(a[0]) <= 2
    for f in draw_faults(pool * 3, np.random.default_rng(4)):
        assert f.at_phase is None or f.at_phase in ("takeoff", "go_to_start", "settle", "swing", "hold", "land")
        if f.kind == "mocap_dropout":
            assert 0.5 <= f.duration_s <= 2.0


@pytest.mark.timeout(180)
def test_a_real_trial_with_a_mocap_dropout_mid_swing(tmp_path: Path) -> None:
    zoo = tmp_path / "zoo"
    make_artifact(zoo, name="tiny_accel")
    spec = parse_campaign({
        "schema_version": 1, "name": "dropout", "policy": "tiny_accel", "policy_dir": str(zoo),
        "cables_m": [0.5], "trials": 1, "seed": 6,
        "faults": [{"kind": "mocap_dropout", "at_phase": "swing", "duration_s": 0.5}],
    })  # fmt: skip
    r = asyncio.run(fly_trial(TrialJob(spec, 0, 0.5, 0.062, 6)))
    (f,) = r.faults
    assert f["phase_at_start"] == "swing" and f["ended_s"] - f["started_s"] == pytest.approx(0.5, abs=0.005)
    assert f["abort"] == "mocap_stale" and 0.09 <= f["abort_after_s"] <= 0.3
    assert f["phases_after"][:2] == ["swing", "hold"] and f["final_phase"] == "idle"
    assert f["extra"]["frames_lost"] == 0 and f["extra"]["frame_gaps"] == 0 and f["extra"]["tlog_records"] > 0
    (case,) = fault_campaign(spec).cases
    row = evaluate(case, r)
    assert row.matches and row.logs_ok and row.defined


def test_faults_command_refuses_bad_input(tmp_path: Path) -> None:
    from companion.cli import main

    shipped = str(REPO / "flights" / "faults.yaml")
    assert main(["faults", shipped]) == 2  # no --sim
    assert main(["faults", shipped, "--sim", "--only", "no_such_case"]) == 2
    bad = tmp_path / "bad.yaml"
    bad.write_bytes(b"\xff\xfe not utf-8")
    assert main(["faults", str(bad), "--sim"]) == 2

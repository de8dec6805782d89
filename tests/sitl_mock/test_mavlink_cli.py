"""The ``sitl-mock`` process: help, a short lockstep run on ephemeral ports, bad options."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from sitl_mock.cli import main

pytestmark = pytest.mark.timeout(60)

CMD = [sys.executable, "-m", "sitl_mock.cli"]


def test_help(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    for option in ("--mavlink-port", "--natnet-command-port", "--clock", "--vehicle", "--seed", "--loss", "--param"):
        assert option in out


def test_process_runs_and_reports(tmp_path: pytest.TempPathFactory) -> None:
    out_json = tmp_path / "summary.json"  # type: ignore[operator]
    proc = subprocess.run(
        [*CMD, "--mavlink-port", "0", "--mavlink-target", "none", "--natnet-command-port", "0",
         "--natnet-data-port", "none", "--clock", "lockstep", "--lockstep-timeout", "0.01", "--lockstep-wait-peer", "0",
         "--duration", "2.0", "--param", "COM_OF_LOSS_T=0.5", "--json", str(out_json)],
        capture_output=True, text=True, timeout=50, check=False,
    )
    assert proc.returncode == 0, proc.stderr
    lines = [json.loads(line) for line in proc.stdout.splitlines()]
    ready, summary = lines[0], lines[-1]
    assert ready["event"] == "ready" and ready["mavlink"][1] > 0 and ready["natnet_command"][1] > 0
    assert summary["event"] == "summary" and summary["sim_time_s"] >= 2.0
    # no NatNet client: frames reach nobody, so the lockstep clock has nothing to wait for
    assert summary["clock"]["timeouts"] == 0 and summary["clock"]["unanswerable"] == summary["frames"]
    assert summary["clock"]["prompt_answers"] == summary["clock"]["answered"] == 0
    assert json.loads(out_json.read_text())["frames"] == summary["frames"]  # type: ignore[attr-defined]


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--param", "NOT_A_PARAM=1"], "NOT_A_PARAM"),
        (["--param", "COM_OBL_RC_ACT=9"], "COM_OBL_RC_ACT"),
        (["--loss", "1.5"], "loss_probability"),
        (["--vehicle", "/nonexistent.yaml"], "cannot read"),
    ],
)
def test_bad_options_exit_2(args: list[str], message: str, capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["--mavlink-port", "0", "--mavlink-target", "none", "--no-mocap", "--duration", "0.1", *args])
    assert code == 2
    assert message in capsys.readouterr().err


def test_run_time_faults_on_stdin() -> None:
    proc = subprocess.Popen(
        [*CMD, "--mavlink-port", "0", "--mavlink-target", "none", "--no-mocap", "--speed", "4", "--control-stdin"],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    try:
        out, err = proc.communicate("link down\nlink loss 0.5\nmocap frozen\ncable 0.8\nload 0.1\nwarp 9\nquit\n", timeout=40)
    finally:
        proc.kill()
    assert proc.returncode == 0, err
    lines = [json.loads(line) for line in out.splitlines()]
    replies = [r for r in lines if r["event"] == "fault"]
    assert [r["ok"] for r in replies] == [True, True, True, True, True, False]
    assert "expected one of" in replies[-1]["error"]
    tags = [f[1] for f in lines[-1]["faults"]]
    assert tags == ["link_down", "link", "mocap_frozen", "cable", "load_mass"]

"""The ``companion`` console script: subcommand discovery, help, and refusals before flying."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from companion.cli import build_parser, main
from companion.status import SCHEMA, StatusPublisher, encode_status, parse_status

ROOT = Path(__file__).resolve().parents[2]


def test_help_lists_the_run_subcommand(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        main(["--help"])
    assert info.value.code == 0
    assert "run" in capsys.readouterr().out
    assert main([]) == 2


def test_run_requires_a_config() -> None:
    with pytest.raises(SystemExit):
        build_parser().parse_args(["run"])


def test_config_error_names_the_key(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "c.yaml"
    bad.write_text("schema_version: 1\nsafety:\n  tilt_max_deg: 80\n")
    assert main(["run", "--config", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "safety.tilt_max_deg: must be in (0, 60], got 80" in err


def test_unknown_policy_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cfg = tmp_path / "c.yaml"
    cfg.write_text(f"schema_version: 1\npolicy:\n  name: no_such_policy\n  zoo_dir: {tmp_path}\n")
    assert main(["run", "--config", str(cfg)]) == 2
    assert "no_such_policy" in capsys.readouterr().err


def test_console_script_entry_point_runs() -> None:
    out = subprocess.run(
        [sys.executable, "-m", "companion.cli", "run", "--help"],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=60,
    )
    assert out.returncode == 0 and "--config" in out.stdout


def test_status_documents_round_trip_over_udp() -> None:
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", 0))
    rx.settimeout(2.0)
    host, port = rx.getsockname()
    pub = StatusPublisher(f"udp:{host}:{port}")
    try:
        assert pub.publish({"phase": "swing", "t_s": 1.5, "estimate": {"swing_rad": np.float64(0.1), "pos": np.zeros(3)},
                            "loop": {"p99_s": float("nan")}})  # fmt: skip
        doc = parse_status(rx.recv(65536))
    finally:
        pub.close()
        rx.close()
    assert doc["schema"] == SCHEMA and doc["phase"] == "swing"
    assert doc["estimate"] == {"swing_rad": 0.1, "pos": [0.0, 0.0, 0.0]}
    assert doc["loop"]["p99_s"] is None  # NaN travels as null
    with pytest.raises(ValueError):
        parse_status(b"\xff\x00")
    with pytest.raises(ValueError):
        parse_status(b'{"schema": "other"}')


def test_status_to_nobody_is_counted_not_raised(tmp_path: Path) -> None:
    pub = StatusPublisher(f"unix:{tmp_path / 'nobody.sock'}")
    assert not pub.publish({"phase": "idle"})
    assert pub.dropped == 1
    pub.close()
    assert len(encode_status({"x": 1})) < 100


@pytest.mark.timeout(240)
def test_companion_run_flies_a_mission_against_a_sitl_mock_process(tmp_path: Path) -> None:
    """``companion run --config FILE`` as its own process against ``sitl-mock`` in its own process."""
    pytest.importorskip("sitl_mock.cli")
    if not (ROOT / "policies" / "zoo" / "slung_load_accel" / "manifest.yaml").is_file():
        pytest.skip("the shipped slung_load_accel policy is not in this tree")
    mock = subprocess.Popen(
        [sys.executable, "-m", "sitl_mock.cli", "--mavlink-port", "0", "--mavlink-target", "none",
         "--natnet-command-port", "0", "--natnet-data-port", "none", "--clock", "lockstep",
         "--lockstep-timeout", "0.5", "--lockstep-wait-peer", "30"],
        stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True, cwd=ROOT,
    )  # fmt: skip
    try:
        assert mock.stdout is not None
        ready = json.loads(mock.stdout.readline())
        mhost, mport = ready["mavlink"]
        nhost, nport = ready["natnet_command"]
        cfg = tmp_path / "companion.yaml"
        cfg.write_text(
            "schema_version: 1\n"
            f"mocap: {{server_address: {nhost}, command_port: {nport}, data_port: 0, local_address: 127.0.0.1}}\n"
            f"link: {{url: 'udpout:{mhost}:{mport}'}}\n"
            f"logs: {{dir: '{tmp_path / 'logs'}'}}\n"
            "status: {enabled: false}\n"
            "mission: {hold_s: 0.5}\n"
        )
        out = subprocess.run(
            [sys.executable, "-m", "companion.cli", "run", "--config", str(cfg)],
            capture_output=True, text=True, cwd=ROOT, timeout=200,
        )  # fmt: skip
    finally:
        mock.terminate()
        mock.wait(10)
    assert out.returncode == 0, out.stdout + out.stderr[-2000:]
    assert "mission complete" in out.stdout
    runs = list((tmp_path / "logs").glob("run-*"))
    assert len(runs) == 1 and (runs[0] / "flight.tlog").stat().st_size > 10_000
    assert (runs[0] / "frames.hlf").stat().st_size > 10_000
    dump = Path(sys.executable).parent / "mavlogdump.py"
    if (
        dump.is_file()
    ):  # the .tlog reads with pymavlink's own tool: our setpoints and its heartbeats
        text = subprocess.run(
            [sys.executable, str(dump), "--types", "SET_POSITION_TARGET_LOCAL_NED,HEARTBEAT", str(runs[0] / "flight.tlog")],
            capture_output=True, text=True, timeout=120, env={**os.environ, "MAVLINK20": "1"},
        ).stdout  # fmt: skip
        assert text.count("SET_POSITION_TARGET_LOCAL_NED") > 1000 and "HEARTBEAT" in text

"""The ``companion`` console script: subcommand discovery, help, and refusals before flying."""

from __future__ import annotations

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

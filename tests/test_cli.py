"""The console scripts exist, answer --help, and the demonstration runs."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest


@pytest.mark.parametrize("script", ["policies", "companion", "sitl-mock"])
def test_console_script_help(script):
    exe = shutil.which(script, path=str(Path(sys.executable).parent))
    assert exe is not None, f"{script} is not installed next to {sys.executable}"
    res = subprocess.run([exe, "--help"], capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    assert "usage" in res.stdout.lower()


def test_demo_writes_residuals_and_figure(tmp_path):
    from policies.cli import main

    out_json, out_png = tmp_path / "h.json", tmp_path / "h.png"
    assert main(["demo", "--json", str(out_json), "--plot", str(out_png)]) == 0
    data = json.loads(out_json.read_text())
    assert data["surprises"] == 0
    exact = [r["residual"] for r in data["rows"] if r["expected"] == "exact"]
    broken = [r["residual"] for r in data["rows"] if r["expected"] == "breaks"]
    assert max(exact) < 1e-9 and min(broken) > 1e-3
    assert out_png.stat().st_size > 10_000


@pytest.mark.parametrize("bad", [["--n-step", "0"], ["--n-envs", "-2"], ["--batch-size", "x"],
                                 ["--steps", "0"], ["--init-angle-noise", "4"],
                                 ["--init-angle-noise", "nan"]])
def test_policies_train_rejects_bad_counts_before_training(bad, tmp_path, capsys):
    """A count that is not a positive integer, or a start spread beyond pi, is a usage error
    (exit 2), before any training."""
    from policies.cli import main

    with pytest.raises(SystemExit) as exc:
        main(["train", "pendulum", "--out", str(tmp_path / "p"), *bad])
    assert exc.value.code == 2
    assert bad[0] in capsys.readouterr().err
    assert not (tmp_path / "p").exists()


def test_pendulum_training_starts_half_near_hanging_half_anywhere_by_default():
    """`policies train pendulum` deals the start spreads (0.2, pi) to its copies; the option
    replaces them."""
    import argparse
    import math

    import numpy as np

    from policies.commands import _train_setups, train

    parser = argparse.ArgumentParser()
    train.add_arguments(parser)

    def spreads(*extra: str) -> list[float]:
        args = parser.parse_args(["pendulum", "--out", "unused", *extra])
        return np.atleast_1d(_train_setups.make_setup("pendulum", args).env.config.init_angle_noise_rad).tolist()

    assert spreads() == [0.2, math.pi] == spreads("--dr")
    assert spreads("--init-angle-noise", "1.5") == [1.5]

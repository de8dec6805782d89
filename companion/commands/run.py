"""``companion run --config FILE``: the onboard daemon, one mission per run.

Exit codes: 0 mission complete, 1 mission aborted (the reason is printed), 2 the
configuration, the policy or the start-up failed (nothing was flown).
"""

from __future__ import annotations

import argparse
import asyncio
import logging
import sys
import time
from pathlib import Path

NAME = "run"
HELP = "run the onboard daemon: fly one mission from a configuration file"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """``--config`` (required), ``--log-dir``, ``--verbose``."""
    parser.add_argument(
        "--config", required=True, type=Path, metavar="FILE", help="companion YAML configuration"
    )
    parser.add_argument("--log-dir", type=Path, default=None, help="override logs.dir")
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")


def build_daemon(cfg: object, run_dir: Path | None) -> object:
    """The :class:`companion.daemon.Daemon` for a checked configuration (policy and cable source)."""
    from companion.config import CableLengthSource, CompanionConfig
    from companion.daemon import Daemon
    from companion.estimator import CableSource, ConfiguredCable, PoliciesCable
    from companion.homogenized import PhysicalParams, load_artifact

    assert isinstance(cfg, CompanionConfig)
    v = cfg.vehicle
    runner = load_artifact(
        cfg.policy.name, PhysicalParams(v.drone_mass_kg, v.load_mass_kg), cfg.policy.zoo_dir
    )
    src = cfg.policy.cable_length_source
    cable: CableSource
    if src is CableLengthSource.CONFIGURED:
        cable = ConfiguredCable(v.cable_length_m)
    else:
        import numpy as np

        cable = PoliciesCable(src.value, np.array(v.attachment_offset_body_m), v.cable_length_m)
    return Daemon(cfg, runner, cable, run_dir=run_dir, install_signal_handlers=True)


def run(args: argparse.Namespace) -> int:
    """Load, check, fly; returns the exit code."""
    from companion.config import ConfigError, load_config
    from companion.homogenized import PolicyLoadError

    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.INFO,
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
    )
    try:
        cfg = load_config(args.config)
    except ConfigError as exc:
        print(f"companion: configuration error: {exc}", file=sys.stderr)
        return 2
    log_root = args.log_dir if args.log_dir is not None else cfg.logs.dir
    run_dir = log_root / time.strftime("run-%Y%m%d-%H%M%S")
    try:
        daemon = build_daemon(cfg, run_dir)
    except (PolicyLoadError, ValueError) as exc:
        print(f"companion: cannot fly policy {cfg.policy.name!r}: {exc}", file=sys.stderr)
        return 2
    from companion.daemon import Daemon
    from policies.runtime import limit_blas_threads

    assert isinstance(daemon, Daemon)
    limit_blas_threads(1)  # an action's products are too small to gain from a second thread
    code = asyncio.run(daemon.run())
    print(f"companion: {daemon.exit_reason} (logs in {run_dir})")
    return code

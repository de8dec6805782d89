"""The ``companion`` console script: the onboard daemon and its tools as subcommands.

Each subcommand lives in its own module under :mod:`companion.commands` and is
found by listing that package (``run`` here; ``fly`` and ``dashboard`` are added as
modules of their own); heavy imports stay inside the subcommand that needs them,
so ``companion --help`` is fast.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

import companion.commands as _commands
from policies.cli import build_subcommand_parser, run_parser


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every subcommand found under :mod:`companion.commands`."""
    return build_subcommand_parser(
        "companion",
        "homolift onboard companion: mocap in, homogenized policy, offboard setpoints out.",
        _commands,
    )


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the process exit code."""
    return run_parser(build_parser(), argv)


if __name__ == "__main__":
    sys.exit(main())

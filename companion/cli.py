"""The ``companion`` console script: the onboard daemon and its tools as subcommands.

Each subcommand lives in its own module under :mod:`companion.commands` and is
found by listing that package (``run`` here; ``fly`` and ``dashboard`` are added as
modules of their own); heavy imports stay inside the subcommand that needs them,
so ``companion --help`` is fast.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys
from collections.abc import Sequence
from types import ModuleType

import companion.commands as _commands


def _subcommand_modules() -> list[ModuleType]:
    mods = []
    for info in sorted(pkgutil.iter_modules(_commands.__path__), key=lambda i: i.name):
        if info.name.startswith("_"):
            continue
        mods.append(importlib.import_module(f"{_commands.__name__}.{info.name}"))
    return mods


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every subcommand found under :mod:`companion.commands`."""
    parser = argparse.ArgumentParser(
        prog="companion",
        description="homolift onboard companion: mocap in, homogenized policy, offboard setpoints out.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for mod in _subcommand_modules():
        p = sub.add_parser(mod.NAME, help=mod.HELP, description=mod.HELP)
        mod.add_arguments(p)
        p.set_defaults(_run=mod.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the process exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not hasattr(args, "_run"):
        parser.print_help()
        return 2
    return int(args._run(args))


if __name__ == "__main__":
    sys.exit(main())

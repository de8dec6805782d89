"""The ``policies`` console script: the science as commands (train, eval, rls, homogenize, demo).

Each subcommand lives in its own module under :mod:`policies.commands` and is
found by listing that package; heavy imports (torch, DEAP) stay inside the
subcommand that needs them, so ``policies --help`` is fast.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys
from collections.abc import Sequence
from types import ModuleType

import policies.commands as _commands


def subcommand_modules(package: ModuleType) -> list[ModuleType]:
    """The subcommand modules of ``package`` (each defines NAME, HELP, add_arguments, run)."""
    mods = []
    for info in sorted(pkgutil.iter_modules(package.__path__), key=lambda i: i.name):
        if info.name.startswith("_"):
            continue
        mods.append(importlib.import_module(f"{package.__name__}.{info.name}"))
    return mods


def build_subcommand_parser(prog: str, description: str, package: ModuleType) -> argparse.ArgumentParser:
    """An argument parser with one subcommand per module of ``package`` (shared by the console scripts)."""
    parser = argparse.ArgumentParser(prog=prog, description=description)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for mod in subcommand_modules(package):
        p = sub.add_parser(mod.NAME, help=mod.HELP, description=mod.HELP)
        mod.add_arguments(p)
        p.set_defaults(_run=mod.run)
    return parser


def run_parser(parser: argparse.ArgumentParser, argv: Sequence[str] | None) -> int:
    """Parse and run the chosen subcommand; help and exit code 2 without one."""
    args = parser.parse_args(argv)
    if not hasattr(args, "_run"):
        parser.print_help()
        return 2
    return int(args._run(args))


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every subcommand found under :mod:`policies.commands`."""
    return build_subcommand_parser(
        "policies", "homolift science: train, evaluate and homogenize nominal policies.", _commands
    )


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the process exit code."""
    return run_parser(build_parser(), argv)


if __name__ == "__main__":
    sys.exit(main())

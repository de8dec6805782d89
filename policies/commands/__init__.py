"""Subcommands of the ``policies`` console script, one module each.

A module here defines ``NAME`` (the subcommand), ``HELP`` (one line),
``add_arguments(parser)`` and ``run(args) -> int``; :mod:`policies.cli` finds
them by listing this package, so a new subcommand is a new file.
"""

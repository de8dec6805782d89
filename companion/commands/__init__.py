"""Subcommands of the ``companion`` console script, one module each.

A module here defines ``NAME`` (the subcommand), ``HELP`` (one line),
``add_arguments(parser)`` and ``run(args) -> int``; :mod:`companion.cli` finds them
by listing this package, so a new subcommand (``fly``, ``dashboard``) is a new file.
"""

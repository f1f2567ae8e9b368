"""Subcommands of ``npr-cluster``: thin argument shells over the packages.

Each module defines ``NAME``, ``HELP``, ``add_arguments(parser)`` and
``run(args) -> int`` and is listed in ``cluster.cli.COMMANDS``.
"""

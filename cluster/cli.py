"""The ``npr-cluster`` command line.

Each subcommand lives in its own module under ``cluster/commands/`` and
exposes ``NAME``, ``HELP``, ``add_arguments(parser)`` and ``run(args) -> int``.
User errors (:class:`cluster.errors.UserError`) print one line and exit 2.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from cluster.errors import InternalError, UserError
from cluster.version import __version__

# Order here is the order in ``--help``.
COMMANDS = [
    "prep",
    "info",
    "render",
    "serve",
    "launch",
    "client",
    "web",
    "keys",
    "cache",
    "bench",
]


class _Parser(argparse.ArgumentParser):
    """argparse exits 2 on bad arguments already; keep its one-line style."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The full parser, or with ``only`` just that subcommand (faster start-up:
    each command module imports its heavy dependencies, GL, MPI, zmq)."""
    parser = _Parser(
        prog="npr-cluster",
        description="Parallel non-photorealistic volume rendering (Lum & Ma, NPAR 2002).",
    )
    parser.add_argument("--version", action="version", version=f"npr-cluster {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name in COMMANDS if only is None else [only]:
        module = importlib.import_module(f"cluster.commands.{name}")
        p = sub.add_parser(module.NAME, help=module.HELP, description=module.HELP)
        module.add_arguments(p)
        p.set_defaults(_run=module.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    first = next((a for a in argv if not a.startswith("-")), None)
    parser = build_parser(first if first in COMMANDS and "-h" not in argv[:1] else None)
    args = parser.parse_args(argv)
    if not getattr(args, "_run", None):
        parser.print_help()
        return 2
    try:
        return int(args._run(args) or 0)
    except UserError as exc:
        print(f"npr-cluster: {exc}", file=sys.stderr)
        return exc.exit_code
    except InternalError as exc:
        print(f"npr-cluster: internal failure: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("npr-cluster: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())

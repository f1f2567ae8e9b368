"""``npr-cluster serve VOLUME``: the service, under ``mpiexec -n P+1``.

Rank 0 resolves (and if needed prepares) the volume, binds the ZeroMQ front
and runs the host loop; ranks 1..P each load their own brick and render
(``cluster.service.assemble``).
"""

from __future__ import annotations

import argparse

from cluster.commands.prep import add_brick_arguments
from cluster.compositing import STRATEGIES
from cluster.host.policy import DEFAULT_FPS
from cluster.protocol.messages import DEFAULT_BIND
from cluster.service.options import BACKENDS, DEFAULT_PREFETCH, ServeOptions

NAME = "serve"
HELP = "run the rendering service (start under mpiexec -n P+1; rank 0 is the host)"
#: The end of ``--brick``'s help where VOLUME may be a prepared file.
PREPARED_NOTE = (
    " (an input is prepared into the cache; a prepared file keeps its bricks, and is "
    "prepared again for its own request when the worker count differs)"
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "volume",
        help="input volume or time series, prepared file, builtin:phantom[@N] or "
        "builtin:series@N:T",
    )
    p.add_argument("--bind", default=DEFAULT_BIND, help=f"ZeroMQ endpoint (default {DEFAULT_BIND})")
    p.add_argument("--strategy", default="binary-swap", choices=list(STRATEGIES))
    p.add_argument("--log", metavar="FILE", help="append one JSON line per frame to FILE")
    add_brick_arguments(p, PREPARED_NOTE)
    add_bricks_argument(p)
    p.add_argument("--style", help="initial style: S.json or preset:NAME")
    p.add_argument("--view", help="initial view: V.json")
    p.add_argument("--keys", metavar="DIR", help="CURVE key folder (npr-cluster keys generate)")
    p.add_argument(
        "--insecure", action="store_true", help="allow a network-reachable bind without CURVE"
    )
    p.add_argument(
        "--state",
        metavar="FILE",
        help="save view + style to FILE on every change and resume from it on start",
    )
    p.add_argument(
        "--interactive-fps",
        type=float,
        default=DEFAULT_FPS,
        metavar="F",
        help=f"frame rate to hold with draft frames while the view or style moves "
        f"(default {DEFAULT_FPS:g}; 0 = every frame a full still)",
    )
    p.add_argument(
        "--backend",
        default="auto",
        choices=BACKENDS,
        help="brick renderer: gl, cpu (numba) or auto (cpu where GL is software; default)",
    )
    p.add_argument(
        "--prefetch",
        type=int,
        default=DEFAULT_PREFETCH,
        metavar="N",
        help=f"steps of a time series each worker holds ahead of the one shown, read "
        f"in the background while it renders (default {DEFAULT_PREFETCH})",
    )
    p.add_argument(
        "--draft-levels",
        action="store_true",
        help="drafts sample the coarser levels of a file prepared with prep --levels "
        "(docs/contract.md#sampling; stills and refinement: level 0; default: level 0 always)",
    )
    p.add_argument(
        "--frame-timeout",
        type=float,
        default=None,
        metavar="S",
        help="abort the job when one frame takes longer than S seconds (default 120)",
    )


def add_bricks_argument(p: argparse.ArgumentParser) -> None:
    """``--bricks L`` of serve and launch (prep's own says the same for a prepared file)."""
    p.add_argument(
        "--bricks",
        type=int,
        default=None,
        metavar="L",
        help="k-d leaves to prepare the input into (default: one per worker; L >= P): "
        "each worker holds the bricks of one subtree (docs/compositing.md#bricks-per-worker); "
        "a prepared file of another brick count is prepared again from its input",
    )


def run(args: argparse.Namespace) -> int:
    # deferred: cluster.service.assemble imports mpi4py, which initialises MPI;
    # `npr-cluster --help` imports every command module and must not.
    from cluster.service.assemble import serve

    return serve(ServeOptions.from_namespace(args))

"""``npr-cluster serve VOLUME``: the service, under ``mpiexec -n P+1``.

Rank 0 resolves (and if needed prepares) the volume, binds the ZeroMQ front
and runs the host loop; ranks 1..P each load their own brick and render.
"""

from __future__ import annotations

import argparse
import sys
import traceback
from typing import Any

from cluster.errors import UserError
from cluster.host.protocol import DEFAULT_BIND

NAME = "serve"
HELP = "run the rendering service (start under mpiexec -n P+1; rank 0 is the host)"
STRATEGY_NAMES = ["binary-swap", "direct-send", "gather"]


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("volume", help="input volume, prepared file, or builtin:phantom[@N]")
    p.add_argument("--bind", default=DEFAULT_BIND, help=f"ZeroMQ endpoint (default {DEFAULT_BIND})")
    p.add_argument("--strategy", default="binary-swap", choices=STRATEGY_NAMES)
    p.add_argument("--log", metavar="FILE", help="append one JSON line per frame to FILE")
    p.add_argument("--brick", type=int, default=256, help="brick resolution (default 256)")
    p.add_argument("--style", help="initial style: S.json or preset:NAME")
    p.add_argument("--view", help="initial view: V.json")
    p.add_argument("--keys", metavar="DIR", help="CURVE key folder (npr-cluster keys generate)")
    p.add_argument(
        "--insecure", action="store_true", help="allow a network-reachable bind without CURVE"
    )


def _initial_style(arg: str | None, meta: Any) -> Any:
    from cluster import style as st

    loader = getattr(st, "load_style", None)
    if loader is not None:
        return loader(arg, meta)
    if arg is None:
        return st.Style()
    if arg.startswith("preset:"):
        raise UserError(f"--style {arg!r}: presets are not available in this build")
    return st.Style.from_json(arg)


def _initial_view(arg: str | None) -> Any:
    from cluster import style as st

    loader = getattr(st, "load_view", None)
    if loader is not None:
        return loader(arg)
    return st.View() if arg is None else st.View.from_json(arg)


def volume_info(meta: Any, name: str) -> dict[str, Any]:
    """The ``volume`` map of the hello reply (plain lists and numbers)."""

    def plain(value: Any) -> Any:
        if hasattr(value, "tolist"):
            return value.tolist()
        if isinstance(value, tuple | list):
            return [plain(v) for v in value]
        return value

    info: dict[str, Any] = {"name": str(getattr(meta, "name", "") or name)}
    for key in (
        "shape_zyx",
        "spacing_zyx",
        "value_range",
        "histogram",
        "histogram_edges",
        "world_size_xyz",
        "dref",
        "radius",
        "workers",
        "brick",
    ):
        if hasattr(meta, key):
            info[key] = plain(getattr(meta, key))
    if hasattr(meta, "dtype"):
        info["dtype"] = str(meta.dtype)
    return info


def _prepare_host(args: argparse.Namespace, workers: int) -> dict[str, Any]:
    """Everything rank 0 does before the workers start; raises UserError."""
    from cluster import security
    from cluster.host.front import Front
    from cluster.host.stats import FrameLog
    from cluster.volume import open_prepared, resolve

    if args.brick < 8:
        raise UserError(f"--brick must be at least 8, got {args.brick}")
    keys = security.load_server(args.keys) if args.keys else None
    security.check_bind(args.bind, keys, args.insecure)
    path = str(resolve(args.volume, workers, args.brick, progress=False))
    with open_prepared(path) as prepared:
        meta = prepared.meta
    if getattr(meta, "workers", workers) != workers:
        raise UserError(
            f"prepared file {path} has {meta.workers} bricks but {workers} workers are running"
        )
    style = _initial_style(args.style, meta)
    view = _initial_view(args.view)
    try:
        log = FrameLog(args.log)
    except OSError as exc:
        raise UserError(f"cannot open --log {args.log!r}: {exc.strerror}") from None
    front = Front(args.bind, keys=keys)
    return {"path": path, "meta": meta, "style": style, "view": view, "log": log, "front": front}


def run(args: argparse.Namespace) -> int:
    from mpi4py import MPI

    from cluster.service import mpi as wire

    world = MPI.COMM_WORLD
    rank, size = world.Get_rank(), world.Get_size()
    if size < 2:
        raise UserError(
            "serve needs at least 2 MPI ranks (rank 0 = host, 1..P = workers): "
            "run it as mpiexec -n P+1 npr-cluster serve ..., or use npr-cluster launch"
        )
    workers = size - 1

    setup: dict[str, Any] = {}
    if rank == 0:
        try:
            setup = _prepare_host(args, workers)
            wire.bcast_command(world, {"path": setup["path"]})
        except UserError as exc:
            wire.bcast_command(world, {"error": str(exc)})
            raise
        except BaseException:
            wire.bcast_command(world, {"error": "host failed to start"})
            raise
    else:
        got = wire.bcast_command(world, None)
        if "error" in got:
            return 2
        setup = {"path": got["path"]}

    comm = world.Split(0 if rank > 0 else MPI.UNDEFINED, rank)
    if rank > 0:
        from cluster.service.worker import run_worker

        return run_worker(world, comm, setup["path"], args.strategy)
    return _run_host(world, args, setup, workers)


def _run_host(world: Any, args: argparse.Namespace, setup: dict[str, Any], workers: int) -> int:
    from cluster.host.service import HostService, WorkerFailure
    from cluster.host.state import State

    front, log = setup["front"], setup["log"]
    state = State(setup["style"], setup["view"], setup["meta"])
    info = volume_info(setup["meta"], args.volume)
    host = HostService(world, front, state, info, args.strategy, log)
    host.install_signals()
    try:
        try:
            host.wait_ready()
        except WorkerFailure as exc:
            print(f"npr-cluster serve: {exc}", file=sys.stderr, flush=True)
            log.write({"event": "error", "message": str(exc)})
            host.shutdown_workers()
            return 1
        print(
            f"npr-cluster serve: listening on {front.address} ({workers} workers, {args.strategy})",
            flush=True,
        )
        status = host.run()
        print(f"npr-cluster serve: stopped ({host.stop_reason or 'error'})", flush=True)
        return status
    except BaseException:
        # The workers wait on the host; a host bug must not leave them hanging.
        traceback.print_exc(file=sys.stderr)
        sys.stderr.flush()
        world.Abort(1)
        return 1
    finally:
        front.close(linger_s=0.5)
        log.close()

"""``npr-cluster serve VOLUME``: the service, under ``mpiexec -n P+1``.

Rank 0 resolves (and if needed prepares) the volume, binds the ZeroMQ front
and runs the host loop; ranks 1..P each load their own brick and render.
"""

from __future__ import annotations

import argparse
import sys
import time
import traceback
from typing import Any

from cluster.errors import UserError, check_writable
from cluster.host.protocol import DEFAULT_BIND

NAME = "serve"
HELP = "run the rendering service (start under mpiexec -n P+1; rank 0 is the host)"
STRATEGY_NAMES = ["binary-swap", "direct-send", "gather"]
BACKENDS = ["auto", "gl", "cpu"]  # cluster.node.backend.BACKENDS (not imported: no GL here)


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
    p.add_argument(
        "--state",
        metavar="FILE",
        help="save view + style to FILE on every change and resume from it on start",
    )
    p.add_argument(
        "--backend",
        default="auto",
        choices=BACKENDS,
        help="brick renderer: gl, cpu (numba) or auto (cpu where GL is software; default)",
    )
    p.add_argument(
        "--frame-timeout",
        type=float,
        default=None,
        metavar="S",
        help="abort the job when one frame takes longer than S seconds (default 120)",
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
        "index_histogram",
        "levels",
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
    if args.frame_timeout is not None and not args.frame_timeout > 0:
        raise UserError(f"--frame-timeout must be a positive number, got {args.frame_timeout}")
    if args.state:
        from cluster.host import persist

        check_writable(args.state, "--state")
        restored = persist.restore(args.state, _warn)
        if restored is not None:
            view, style = restored
            print(f"npr-cluster serve: resumed view and style from {args.state}", flush=True)
    try:
        log = FrameLog(args.log)
    except OSError as exc:
        raise UserError(f"cannot open --log {args.log!r}: {exc.strerror}") from None
    front = Front(args.bind, keys=keys)
    return {"path": path, "meta": meta, "style": style, "view": view, "log": log, "front": front}


def _warn(message: str) -> None:
    print(f"npr-cluster serve: warning: {message}", file=sys.stderr, flush=True)


def run(args: argparse.Namespace) -> int:
    import os
    import socket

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
            host = (socket.gethostname(), os.getpid())
            wire.bcast_command(world, {"path": setup["path"], "host": host})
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
        setup = {"path": got["path"], "host": got.get("host")}

    comm = world.Split(0 if rank > 0 else MPI.UNDEFINED, rank)
    if rank > 0:
        from cluster.service.worker import run_worker

        return run_worker(
            world,
            comm,
            setup["path"],
            args.strategy,
            setup["host"],
            getattr(args, "backend", "auto"),
        )
    return _run_host(world, args, setup, workers)


def _run_host(world: Any, args: argparse.Namespace, setup: dict[str, Any], workers: int) -> int:
    from cluster.host.liveness import FRAME_TIMEOUT_S, Watchdog
    from cluster.host.service import HostService, WorkerFailure, WorkerStartError
    from cluster.host.state import State

    front, log = setup["front"], setup["log"]
    state = State(setup["style"], setup["view"], setup["meta"])
    info = volume_info(setup["meta"], args.volume)
    persist_fn = None
    if args.state:
        from cluster.host import persist

        def persist_fn(st: State) -> None:
            persist.save(args.state, st.view.to_dict(), st.style.to_dict())

    host = HostService(world, front, state, info, args.strategy, log, persist=persist_fn)
    host.install_signals()
    watchdog = None
    try:
        try:
            host.wait_ready()
        except WorkerStartError as exc:
            print(f"npr-cluster: {exc}", file=sys.stderr, flush=True)
            log.write({"event": "error", "message": str(exc)})
            host.shutdown_workers(2)
            return 2
        except WorkerFailure as exc:
            print(f"npr-cluster serve: {exc}", file=sys.stderr, flush=True)
            log.write({"event": "error", "message": str(exc)})
            host.shutdown_workers(1)
            return 1

        def on_failure(message: str) -> None:
            # Runs on the watchdog thread: no zmq or log calls here (the main
            # thread owns them); MPI_Abort is safe at MPI_THREAD_MULTIPLE.
            print(f"npr-cluster serve: {message}", file=sys.stderr, flush=True)
            # mpiexec forwards our output through its proxies; give it a moment
            # to pass the line on before Abort tears them down.
            time.sleep(0.5)
            world.Abort(1)

        timeout = args.frame_timeout or FRAME_TIMEOUT_S
        watchdog = host.watchdog = Watchdog(host.worker_processes, on_failure, timeout)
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
        if watchdog is not None:
            watchdog.stop()
        front.close(linger_s=0.5)
        log.close()

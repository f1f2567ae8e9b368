"""``npr-cluster serve`` put together: every rank's start, the host's set-up and run.

::

    rank 0: validate options -> bind the front, answer it from a thread with the
            start-up status (cluster/host/startup.py) -> resolve (prepare) the volume
            -> broadcast the prepared path -> wait for the workers (their stages
            in the status) -> the front to HostService(MPIWorkers) until stopped
    ranks 1..P: wait for the path (or the host's failure) -> load, compile -> worker loop

The command module only parses arguments into
:class:`~cluster.service.options.ServeOptions`. Importing this module imports
mpi4py, which initialises MPI: only ``serve`` itself does.
"""

from __future__ import annotations

import os
import socket
import sys
import time
import traceback
from pathlib import Path
from typing import Any

from mpi4py import MPI

from cluster import security
from cluster.errors import UserError
from cluster.host import persist
from cluster.host.front import Front
from cluster.host.liveness import FRAME_TIMEOUT_S, Watchdog
from cluster.host.policy import Policy
from cluster.host.service import HostService, WorkerFailure, WorkerStartError
from cluster.host.startup import StartupResponder, StartupStatus
from cluster.host.state import State
from cluster.host.stats import FrameLog
from cluster.protocol.startup import READY
from cluster.service import mpi
from cluster.service.mpi_prep import (
    PreparationFailed,
    RankFailed,
    prepare_for_service,
    skip_preparation,
)
from cluster.service.mpi_workers import MPIWorkers
from cluster.service.options import ServeOptions, check_options, volume_info
from cluster.service.worker_rank import run_worker
from cluster.style import load_style, load_view
from cluster.style.session import VolumeId
from cluster.volume import open_prepared, open_prepared_series, resolve
from cluster.volume.cache import resolve_series
from cluster.volume.cachefiles import in_use
from cluster.volume.joint import joint_histogram


def open_front(opts: ServeOptions, workers: int) -> StartupResponder:
    """Rank 0's first step: check the options, bind the front, answer it with the
    start-up status from a thread of its own; raises UserError."""
    check_options(opts)
    opts.brick_count(workers)
    keys = security.load_server(opts.keys) if opts.keys else None
    security.check_bind(opts.bind, keys, opts.insecure)
    front = Front(opts.bind, keys=keys)
    print(f"npr-cluster serve: starting at {front.address} ({workers} workers)", flush=True)
    return StartupResponder(front, StartupStatus(), workers).start()


def prepare_host(opts: ServeOptions, workers: int, status: StartupStatus) -> dict[str, Any]:
    """Everything rank 0 does before the workers start; raises UserError."""
    brick, bricks = opts.brick_spec(), opts.brick_count(workers)
    times = None  # a time series' times (docs/contract.md#time-series)
    report = status.preparing
    series = resolve_series(opts.volume, workers, brick, False, report=report, bricks=bricks)
    if series is not None:
        path = str(series)
        with open_prepared_series(path) as ps:
            meta, times = ps.meta, [float(t) for t in ps.times]
    else:
        path = str(resolve(opts.volume, workers, brick, False, report=report, bricks=bricks))
        with open_prepared(path) as prepared:
            meta = prepared.meta
            if meta.histogram2d is None:  # prepared without it: counted from the bricks
                joint_histogram(prepared)
                print(
                    f"npr-cluster serve: {path} stores no 2-D histogram; counted it from "
                    "its bricks (npr-cluster prep stores it in the file)",
                    flush=True,
                )
    if opts.draft_levels and not meta.pyramid:
        _warn(
            f"--draft-levels: {path} has no coarser levels; drafts sample level 0 "
            "(npr-cluster prep ... --levels N stores them)"
        )
    if meta.workers < workers:  # more bricks than workers: a subtree each
        raise UserError(
            f"prepared file {path} has {meta.workers} bricks, fewer than the "
            f"{workers} workers running"
        )
    style = load_style(opts.style, meta)
    view = load_view(opts.view)
    if opts.state:
        served = VolumeId.of(volume_info(meta, opts.volume, times))
        restored = persist.restore(opts.state, _warn, served, (view, style))
        if restored is not None:
            view, style = restored
            print(f"npr-cluster serve: resumed view and style from {opts.state}", flush=True)
    try:
        log = FrameLog(opts.log)
    except OSError as exc:
        raise UserError(f"cannot open --log {opts.log!r}: {exc.strerror}") from None
    return {"path": path, "meta": meta, "style": style, "view": view, "log": log, "times": times}


def _warn(message: str) -> None:
    print(f"npr-cluster serve: warning: {message}", file=sys.stderr, flush=True)


def serve(opts: ServeOptions) -> int:
    """One rank of the service (run under ``mpiexec -n P+1``); the exit status."""
    world = MPI.COMM_WORLD
    rank, size = world.Get_rank(), world.Get_size()
    if size < 2:
        tasks = os.environ.get("SLURM_STEP_NUM_TASKS", "")
        if tasks.isdigit() and int(tasks) > 1:
            # srun's MPI plugin "none": every task is an MPI world of its own.
            raise UserError(
                f"srun started {tasks} tasks but MPI sees 1: srun needs --mpi=pmi2 "
                "(or SLURM_MPI_TYPE=pmi2) for this MPI; deploy/slurm.sh passes it"
            )
        raise UserError(
            "serve needs at least 2 MPI ranks (rank 0 = host, 1..P = workers): "
            "run it as mpiexec -n P+1 npr-cluster serve ..., or use npr-cluster launch"
        )
    workers = size - 1
    if rank == 0:
        return _serve_host(world, opts, workers)

    # An unprepared input: the workers prepare their own bricks, rank 0 writes
    # the cache file; no rank holds the volume (cluster/service/mpi_prep.py).
    try:
        prepare_for_service(world, opts.volume, workers, None)  # rank 0 sends the brick
    except RankFailed:
        return 2
    got = mpi.bcast_command(world, None)
    if "error" in got:
        return 2
    comm = world.Split(0, rank)
    return run_worker(
        world,
        comm,
        got["path"],
        opts.strategy,
        got.get("host"),
        opts.backend,
        opts.prefetch,
        opts.draft_levels,
    )


def _serve_host(world: Any, opts: ServeOptions, workers: int) -> int:
    """Rank 0: the front first (clients see the start-up), then the same steps as the workers."""
    try:
        responder = open_front(opts, workers)
    except BaseException as exc:
        skip_preparation(world)  # the workers wait for the preparation's plan, then the path
        mpi.bcast_command(world, {"error": str(exc) if isinstance(exc, UserError) else "failed"})
        raise
    status = responder.status
    handed = False
    try:
        try:
            brick = opts.brick_spec()  # checked by open_front
            bricks = opts.brick_count(workers)
            prepare_for_service(
                world, opts.volume, workers, brick, report=status.preparing, bricks=bricks
            )
            setup = prepare_host(opts, workers, status)
            host = (socket.gethostname(), os.getpid())
            mpi.bcast_command(world, {"path": setup["path"], "host": host})
        except BaseException as exc:
            message = str(exc) if isinstance(exc, UserError) else "host failed to start"
            responder.fail(message)
            if not isinstance(exc, PreparationFailed):  # else the workers have stopped
                mpi.bcast_command(world, {"error": message})
            raise
        world.Split(MPI.UNDEFINED, 0)
        setup.update(front=responder.front, responder=responder)
        handed = True  # run_host closes the front
        with in_use(Path(setup["path"])):  # the cache's cap leaves it while we serve
            return run_host(world, opts, setup, workers)
    finally:
        responder.stop()
        if not handed:
            responder.front.close(linger_s=0.5)


def run_host(world: Any, opts: ServeOptions, setup: dict[str, Any], workers: int) -> int:
    """Rank 0 after the set-up: wait for the workers, serve, shut down."""
    front, log, responder = setup["front"], setup["log"], setup["responder"]
    times = setup["times"]
    state = State(setup["style"], setup["view"], setup["meta"], steps=len(times or [0]))
    info = volume_info(setup["meta"], opts.volume, times)
    persist_fn = None
    if opts.state:
        state_path, served = opts.state, VolumeId.of(info)

        def persist_fn(st: State) -> None:
            persist.save(state_path, st.view.to_dict(), st.style.to_dict(), served)

    mpi_workers = MPIWorkers(world)
    policy = Policy(opts.interactive_fps)
    host = HostService(
        mpi_workers, front, state, info, opts.strategy, log, persist=persist_fn, policy=policy
    )
    host.install_signals()
    watchdog = None
    try:
        try:
            host.wait_ready(progress=lambda stages: responder.status.workers(stages, workers))
        except WorkerStartError as exc:
            print(f"npr-cluster: {exc}", file=sys.stderr, flush=True)
            log.write({"event": "error", "message": str(exc)})
            responder.fail(str(exc))
            host.shutdown_workers(2)
            return 2
        except WorkerFailure as exc:
            print(f"npr-cluster serve: {exc}", file=sys.stderr, flush=True)
            log.write({"event": "error", "message": str(exc)})
            responder.fail(str(exc))
            host.shutdown_workers(1)
            return 1
        responder.stop()  # the front is the host loop's from here on
        responder.status.set(READY)

        def on_failure(message: str) -> None:
            # Runs on the watchdog thread: no zmq or log calls here (the main
            # thread owns them); MPIWorkers.abort is safe from any thread.
            print(f"npr-cluster serve: {message}", file=sys.stderr, flush=True)
            # mpiexec forwards our output through its proxies; give it a moment
            # to pass the line on before Abort tears them down.
            time.sleep(0.5)
            mpi_workers.abort(1)

        timeout = opts.frame_timeout or FRAME_TIMEOUT_S
        watchdog = host.watchdog = Watchdog(host.worker_processes, on_failure, timeout)
        print(
            f"npr-cluster serve: listening on {front.address} ({workers} workers, {opts.strategy})",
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

"""The worker loop (ranks 1..P): its bricks, render, compose, gather, report.

Each worker opens only its own bricks of the prepared file (one, or the
leaves of one k-d subtree, composited locally first:
cluster/service/worker_bricks.py), builds palettes
from the validated view and style the host broadcasts, renders with the brick
renderer :func:`cluster.node.create_renderer` picks for ``backend`` (GL, or
the numba caster where GL is a software rasteriser), composites among the workers'
communicator and gathers the result to the host over the world.

A frame command's ``quality`` entry (the fields of
:class:`cluster.style.sampling.Quality`: kind, ratio, spacing, seed,
pass_index, passes; absent = an unjittered still) says how to sample it: a
draft renders, composites and gathers on its reduced grid, so it sends
``ratio^2`` of a still's bytes.

Serving a time series, a worker holds its brick of a few steps
(:class:`cluster.service.steps.StepWindow`): each frame renders the step of
its view's ``time`` (swapped into the renderer when it changes), the
command's ``window`` is read ahead in a thread, and every report says which
steps are held. A ``hold`` command only moves the window and answers that.

A failure while rendering does not stall the others: the worker composites an
empty image instead (so every collective completes), then reports the error
to the host, which tells the clients and shuts the job down. A failure
anywhere else (compositing itself) is reported and the job aborted.
"""

from __future__ import annotations

import os
import signal
import socket
import sys
import time
import traceback
from typing import Any

from mpi4py import MPI

from cluster.compositing import SparseImage, compose, gather, visibility_order
from cluster.errors import UserError
from cluster.host.liveness import process_alive
from cluster.node.levels import choose_level
from cluster.protocol.quality import Quality
from cluster.service.mpi import (
    CMD_FRAME,
    CMD_HOLD,
    CMD_SHUTDOWN,
    TAG_ERROR,
    TAG_HELD,
    TAG_READY,
    TAG_REPORT,
    TAG_STAGE,
    bcast_command,
    send_object,
    wait_request,
)
from cluster.service.steps import DEFAULT_PREFETCH, StepWindow, UnreadableStep
from cluster.service.worker_bricks import create_renderers, load_bricks
from cluster.style import Camera, Style, View
from cluster.style.sampling import frame_inputs, reduced_size

#: Failure injection for tests: the worker of world rank NPR_CLUSTER_FAIL_RANK
#: (default 1) raises while rendering frame number NPR_CLUSTER_FAIL_AFTER + 1.
FAIL_AFTER_ENV = "NPR_CLUSTER_FAIL_AFTER"
FAIL_RANK_ENV = "NPR_CLUSTER_FAIL_RANK"
#: Seconds a worker waits for the host's shutdown after SIGINT/SIGTERM.
SIGNAL_GRACE_S = 5.0
#: Longest error text sent to the host.
MAX_ERROR_CHARS = 4000
#: Seconds between checks that the host process (on this machine) still exists.
HOST_CHECK_S = 0.5


class InjectedFailure(RuntimeError):
    """Raised on purpose by the failure-injection hook."""


def _short(exc: BaseException) -> str:
    text = f"{type(exc).__name__}: {exc}"
    return text[:MAX_ERROR_CHARS]


class _Signals:
    """Workers leave shutdown to the host; a signal only starts a grace timer.

    ``check`` (the idle callback while waiting for the next command) also
    notices a host process on this machine that has vanished, so a worker
    never waits forever for a dead host even if the MPI launcher misses it.
    """

    def __init__(self, host: tuple[str, int] | None = None) -> None:
        self.since: float | None = None
        self.host_pid = host[1] if host and host[0] == socket.gethostname() else None
        self._next_host_check = 0.0
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, self._handle)

    def _handle(self, signum: int, frame: Any) -> None:
        if self.since is None:
            self.since = time.monotonic()

    def check(self) -> None:
        now = time.monotonic()
        if self.since is not None and now - self.since > SIGNAL_GRACE_S:
            raise SystemExit("worker: no shutdown from the host after a signal")
        if self.host_pid is not None and now >= self._next_host_check:
            self._next_host_check = now + HOST_CHECK_S

            if not process_alive(self.host_pid):
                print("npr-cluster serve: worker: the host is gone; exiting", file=sys.stderr)
                os._exit(1)


def _fail_after() -> tuple[int | None, int]:
    raw = os.environ.get(FAIL_AFTER_ENV)
    rank = int(os.environ.get(FAIL_RANK_ENV, "1"))
    return (int(raw) if raw else None), rank


def run_worker(
    world: MPI.Comm,
    workers: MPI.Comm,
    path: str,
    strategy: str,
    host: tuple[str, int] | None = None,
    backend: str = "auto",
    prefetch: int = DEFAULT_PREFETCH,
    draft_levels: bool = False,
) -> int:
    """Serve frames until the host broadcasts shutdown; returns the exit status.

    ``host`` is the host's ``(host name, pid)``, for the liveness check;
    ``backend`` the brick renderer (``cluster.node.BACKENDS``); ``prefetch``
    the steps of a time series held ahead; ``draft_levels``: drafts sample the
    file's coarser levels where it has them (cluster.node.levels).
    """

    rank = world.Get_rank()
    signals = _Signals(host)
    renderer = window = None
    me = {"rank": rank, "host": socket.gethostname(), "pid": os.getpid()}
    try:
        send_object(world, {"stage": "loading"}, 0, TAG_STAGE)
        meta, bricks, subtree, order_tree, window = load_bricks(
            path, rank - 1, workers.Get_size(), prefetch, draft_levels
        )
        send_object(world, {"stage": "compiling"}, 0, TAG_STAGE)
        renderer = create_renderers(bricks, subtree, meta, backend)
        if window is not None:  # the next steps are read and packed ahead, in a thread
            window.prepare = renderer.prepare_step
    except BaseException as exc:  # noqa: BLE001 - reported to the host, which exits
        user = isinstance(exc, UserError)
        error = str(exc) if user else _short(exc)
        send_object(world, {**me, "error": error, "user": user}, 0, TAG_READY)
        return _wait_shutdown(world, signals)
    send_object(world, {**me, "error": None}, 0, TAG_READY)

    try:
        with renderer:
            return _loop(world, workers, renderer, meta, order_tree, strategy, signals, window)
    except SystemExit:
        raise
    except BaseException as exc:  # noqa: BLE001 - the collectives are broken now
        message = f"worker rank {rank}: {_short(exc)}"
        traceback.print_exc(file=sys.stderr)
        print(f"npr-cluster serve: {message}", file=sys.stderr, flush=True)
        try:
            wait_request(
                world.isend({"rank": rank, "error": message}, dest=0, tag=TAG_ERROR),
                timeout=2.0,
            )
        except Exception:  # noqa: BLE001 - aborting anyway
            pass
        time.sleep(1.0)  # let the host tell its clients if it can
        world.Abort(1)
    return 0


def _wait_shutdown(world: MPI.Comm, signals: _Signals) -> int:
    """Wait for the host's shutdown; the exit status it asks for (default 1)."""
    while True:
        cmd = bcast_command(world, None, 0, idle=signals.check)
        if cmd.get("cmd") == CMD_SHUTDOWN:
            return int(cmd.get("status", 1)) or 1


def _holding(window: StepWindow | None) -> dict[str, Any]:
    """What a report says of the worker's steps: ``held`` and ``failed`` (step -> why)."""
    if window is None:
        return {"held": [], "failed": {}}
    return {"held": window.held(), "failed": window.failed()}


def _loop(
    world: MPI.Comm,
    workers: MPI.Comm,
    renderer: Any,
    meta: Any,
    order_tree: Any,
    strategy: str,
    signals: _Signals,
    window: StepWindow | None = None,
) -> int:
    """Frames until shutdown; ``order_tree`` orders the workers (their subtrees)."""

    rank = world.Get_rank()
    fail_after, fail_rank = _fail_after()
    rendered = 0
    style_key: Any = None
    style: Style | None = None
    shown = 0  # the step the renderer holds (a time series)
    while True:
        cmd = bcast_command(world, None, 0, idle=signals.check)
        if cmd.get("cmd") == CMD_SHUTDOWN:
            return int(cmd.get("status", 0))
        if cmd.get("cmd") == CMD_HOLD:
            if window is not None:
                window.want(list(cmd.get("window", [])), shown)
            send_object(world, {"rank": rank, **_holding(window)}, 0, TAG_HELD)
            continue
        if cmd.get("cmd") != CMD_FRAME:
            continue
        times: dict[str, Any] = {}
        error = None
        view = View.from_dict(cmd["view"])
        quality = Quality(**cmd.get("quality", {}))
        camera = None
        image = None
        step_error = None
        try:
            t0 = time.perf_counter()
            if "style" in cmd:  # sent only when it changed
                style = Style.from_dict(cmd["style"])
                style_key = cmd["style_version"]
            if style is None or cmd["style_version"] != style_key:
                raise RuntimeError(f"no style for style version {cmd['style_version']}")
            if window is not None:
                if view.time != shown:
                    t_step = time.perf_counter()
                    renderer.swap_brick(window.get(view.time))
                    shown = view.time
                    times["step_swap"] = time.perf_counter() - t_step
                window.want(list(cmd.get("window", [])), shown)
            palettes, camera = frame_inputs(style, view, meta, quality)
            t1 = time.perf_counter()
            if fail_after is not None and rank == fail_rank and rendered >= fail_after:
                raise InjectedFailure(f"injected failure after {fail_after} frames")
            choose_level(renderer, quality)  # (a brick's pyramid, serve --draft-levels)
            image = renderer.render(palettes, camera, seed=quality.seed)
            t2 = time.perf_counter()
            times["palette"] = t1 - t0
            # The renderer times its readback; report it as its own stage.
            readback = float(renderer.stats.get("last_readback_s", 0.0))
            times["render"] = t2 - t1 - readback
            times["readback"] = readback
            times["upload_bytes"] = float(renderer.stats.get("last_frame_bytes", 0))
            rendered += 1
        except UnreadableStep as exc:  # this step only: the host shows another
            step_error, image = str(exc), None
        except Exception as exc:  # noqa: BLE001 - reported; collectives go on
            error, image = f"worker rank {rank}: {_short(exc)}", None
            traceback.print_exc(file=sys.stderr)
        if image is None:  # nothing of this worker's in the frame; compositing goes on
            w, h = reduced_size(view.width, view.height, quality.ratio)
            image = SparseImage.empty((h, w), style is not None and style.halo.enabled)
        if camera is None:  # the same order on every rank, whatever failed here
            camera = Camera.from_view(view)
        order = visibility_order(order_tree, camera)
        cstats: dict[str, Any] = {}
        piece = compose(workers, image, order, strategy, cstats)
        gstats: dict[str, Any] = {}
        gather(world, piece, 0, gstats)
        times["compose"] = float(cstats.get("compose_s", 0.0))
        for i, seconds in enumerate(cstats.get("rounds", [])):
            times[f"swap_{i}"] = float(seconds)
        times["gather"] = float(gstats.get("gather_s", 0.0))
        times["bytes_sent"] = float(cstats.get("bytes_sent", 0)) + float(
            gstats.get("gather_bytes_sent", 0)
        )
        report = {"rank": rank, "seq": cmd["seq"], "times": times, "error": error}
        if window is not None:
            report.update(step=shown, **_holding(window))
            if step_error is not None:
                report["step_error"] = step_error
        send_object(world, report, 0, TAG_REPORT)

"""Non-blocking waits and command broadcast between the host and the workers.

MPICH's blocking calls busy-poll; an idle service would burn one core per
rank. Every wait here tests a request and sleeps with a growing back-off, so
an idle rank costs a few hundred cheap wake-ups per second at most.
"""

from __future__ import annotations

import pickle
import time
from collections.abc import Callable
from typing import Any

import numpy as np
from mpi4py import MPI

# Point-to-point tags (host <-> workers).
TAG_READY = 11  # worker -> host once its brick is loaded (or failed to load)
TAG_REPORT = 12  # worker -> host after each frame: stage times, error or None
TAG_ERROR = 13  # worker -> host: an unexpected failure outside a frame's render

# Commands (the "cmd" field of a broadcast).
CMD_FRAME = "frame"
CMD_SHUTDOWN = "shutdown"

#: Idle back-off: first sleep and cap (seconds). After IDLE_RELAX_S of waiting
#: the cap rises to IDLE_MAX_SLEEP_S: a long-idle service costs almost nothing,
#: and the first frame after a pause is at most that much later.
MIN_SLEEP_S = 50e-6
MAX_SLEEP_S = 10e-3
IDLE_RELAX_S = 2.0
IDLE_MAX_SLEEP_S = 25e-3


def wait_request(
    request: MPI.Request,
    *,
    max_sleep: float = MAX_SLEEP_S,
    idle: Callable[[], None] | None = None,
    timeout: float | None = None,
) -> None:
    """Wait for one request by Test + sleep; ``idle()`` is called between tests.

    Waits with an ``idle`` callback (waiting for the next command) relax their
    back-off cap after IDLE_RELAX_S.

    ``idle`` may raise to abandon the wait (the request is then left pending;
    only do that on the way to exit). ``timeout`` raises TimeoutError.
    """
    sleep = MIN_SLEEP_S
    start = time.monotonic()
    deadline = None if timeout is None else start + timeout
    cap = max_sleep
    while not request.Test():
        if idle is not None:
            idle()
            if cap < IDLE_MAX_SLEEP_S and time.monotonic() - start > IDLE_RELAX_S:
                cap = max(cap, IDLE_MAX_SLEEP_S)
        if deadline is not None and time.monotonic() > deadline:
            raise TimeoutError(f"MPI request still pending after {timeout} s")
        time.sleep(sleep)
        sleep = min(sleep * 1.5, cap)


def bcast_command(
    comm: MPI.Comm,
    command: dict[str, Any] | None,
    root: int = 0,
    *,
    idle: Callable[[], None] | None = None,
    timeout: float | None = None,
) -> dict[str, Any]:
    """Broadcast a small dict from ``root`` without busy-waiting anywhere.

    Two non-blocking broadcasts: the payload length, then the pickled payload.
    Non-root ranks pass ``None`` and get the dict. ``timeout`` (seconds, each
    step) raises TimeoutError; the broadcast is then broken, so only use it on
    the way to exit.
    """
    rank = comm.Get_rank()
    size = np.zeros(1, np.int64)
    payload = b""
    if rank == root:
        payload = pickle.dumps(command, protocol=pickle.HIGHEST_PROTOCOL)
        size[0] = len(payload)
    wait_request(comm.Ibcast(size, root=root), idle=idle, timeout=timeout)
    buf = bytearray(payload) if rank == root else bytearray(int(size[0]))
    # The payload follows the size at once: a short wait, no idle callback.
    wait_request(comm.Ibcast(buf, root=root), max_sleep=1e-3, timeout=timeout)
    return command if rank == root else pickle.loads(bytes(buf))  # type: ignore[return-value]


def send_object(comm: MPI.Comm, obj: Any, dest: int, tag: int) -> None:
    """Send a picklable object without spinning until it is delivered."""
    wait_request(comm.isend(obj, dest=dest, tag=tag), max_sleep=2e-3)


def poll_object(comm: MPI.Comm, source: int, tag: int) -> tuple[bool, Any, int]:
    """``(True, obj, source)`` if a message with ``tag`` is waiting, else ``(False, None, -1)``."""
    status = MPI.Status()
    message = comm.improbe(source=source, tag=tag, status=status)
    if message is None:
        return False, None, -1
    return True, message.recv(), status.Get_source()


def collect_objects(
    comm: MPI.Comm,
    sources: list[int],
    tag: int,
    *,
    timeout: float | None = None,
    idle: Callable[[], None] | None = None,
) -> dict[int, Any]:
    """One object with ``tag`` from each rank in ``sources`` (Test + sleep loop)."""
    got: dict[int, Any] = {}
    sleep = MIN_SLEEP_S
    deadline = None if timeout is None else time.monotonic() + timeout
    while len(got) < len(sources):
        progressed = False
        for src in sources:
            if src in got:
                continue
            ok, obj, _ = poll_object(comm, src, tag)
            if ok:
                got[src] = obj
                progressed = True
        if len(got) == len(sources):
            break
        if idle is not None:
            idle()
        if deadline is not None and time.monotonic() > deadline:
            missing = [s for s in sources if s not in got]
            raise TimeoutError(f"no message (tag {tag}) from rank(s) {missing} after {timeout} s")
        if progressed:
            sleep = MIN_SLEEP_S
        time.sleep(sleep)
        sleep = min(sleep * 1.5, MAX_SLEEP_S)
    return got

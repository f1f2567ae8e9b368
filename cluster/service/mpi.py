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
from mpi4py.util import pkl5

from cluster.compositing.waiting import MIN_SLEEP_S, Backoff
from cluster.host.workers import CMD_FRAME, CMD_HOLD, CMD_SHUTDOWN  # noqa: F401 - the worker loop's

# Point-to-point tags (host <-> workers).
TAG_READY = 11  # worker -> host once its brick is loaded (or failed to load)
TAG_REPORT = 12  # worker -> host after each frame: stage times, error or None
TAG_ERROR = 13  # worker -> host: an unexpected failure outside a frame's render
TAG_STAGE = 14  # worker -> host while starting: {"rank", "stage": loading | compiling}
TAG_HELD = 15  # worker -> host after a hold command: {"rank", "held": [steps]}

#: Back-off cap of the host <-> worker waits (seconds; the first sleep is
#: compositing's MIN_SLEEP_S). After IDLE_RELAX_S of waiting for a command the
#: cap rises to IDLE_MAX_SLEEP_S: a long-idle service costs almost nothing, and
#: the first frame after a pause is at most that much later.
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
    backoff = Backoff(MIN_SLEEP_S, max_sleep)
    start = time.monotonic()
    deadline = None if timeout is None else start + timeout
    while not request.Test():
        if idle is not None:
            idle()
            if backoff.cap < IDLE_MAX_SLEEP_S and time.monotonic() - start > IDLE_RELAX_S:
                backoff.cap = IDLE_MAX_SLEEP_S
        if deadline is not None and time.monotonic() > deadline:
            raise TimeoutError(f"MPI request still pending after {timeout} s")
        backoff.sleep()


#: Bytes of the one fixed-size broadcast per command: an 8-byte length, then
#: the pickled command inline when it fits (a frame command without a changed
#: style is a few hundred bytes). A larger command sends the rest in a second
#: broadcast.
INLINE_BYTES = 4096


def bcast_command(
    comm: MPI.Comm,
    command: dict[str, Any] | None,
    root: int = 0,
    *,
    idle: Callable[[], None] | None = None,
    timeout: float | None = None,
) -> dict[str, Any]:
    """Broadcast a small dict from ``root`` without busy-waiting anywhere.

    One non-blocking broadcast of ``INLINE_BYTES`` (length + pickled payload);
    only a payload that does not fit follows in a second broadcast. Non-root
    ranks pass ``None`` and get the dict. ``timeout`` (seconds, each step)
    raises TimeoutError; the broadcast is then broken, so only use it on the
    way to exit.
    """
    rank = comm.Get_rank()
    head = np.zeros(INLINE_BYTES, np.uint8)
    room = INLINE_BYTES - 8
    payload = b""
    if rank == root:
        payload = pickle.dumps(command, protocol=pickle.HIGHEST_PROTOCOL)
        head[:8] = np.frombuffer(np.int64(len(payload)).tobytes(), np.uint8)
        inline = payload[:room]
        head[8 : 8 + len(inline)] = np.frombuffer(inline, np.uint8)
    wait_request(comm.Ibcast(head, root=root), idle=idle, timeout=timeout)
    if rank == root:
        if len(payload) > room:
            rest = bytearray(payload[room:])
            wait_request(comm.Ibcast(rest, root=root), max_sleep=1e-3, timeout=timeout)
        return command  # type: ignore[return-value]
    size = int(head[:8].view(np.int64)[0])
    data = head[8 : 8 + min(size, room)].tobytes()
    if size > room:
        rest = bytearray(size - room)
        # The rest follows at once: a short wait, no idle callback.
        wait_request(comm.Ibcast(rest, root=root), max_sleep=1e-3, timeout=timeout)
        data += bytes(rest)
    return pickle.loads(data)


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


def send_large(comm: MPI.Comm, obj: Any, dest: int, tag: int) -> None:
    """:func:`send_object` for objects of big arrays: pickle 5 with the arrays out of
    band (mpi4py.util.pkl5), so neither side copies their bytes. Receive with
    :func:`receive_large` (a pkl5 message is several MPI messages)."""
    request = pkl5.Intracomm(comm).isend(obj, dest=dest, tag=tag)
    backoff = Backoff(MIN_SLEEP_S, 2e-3)
    while not request.test()[0]:
        backoff.sleep()


def receive_large(comm: MPI.Comm, source: int, tag: int) -> Any:
    """The object ``source`` sends with :func:`send_large` (test + sleep)."""
    wrapped = pkl5.Intracomm(comm)
    backoff = Backoff(MIN_SLEEP_S, MAX_SLEEP_S)
    while True:
        message = wrapped.improbe(source=source, tag=tag)
        if message is not None:
            return message.recv()
        backoff.sleep()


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
    backoff = Backoff(MIN_SLEEP_S, MAX_SLEEP_S)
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
            backoff.reset()
        backoff.sleep()
    return got

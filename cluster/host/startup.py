"""Rank 0 before it serves: a status anyone can ask for, from the first second.

::

    main thread (MPI, files)              responder thread (the front, until ready)
      bind the front, start the responder   hello / stats -> ready: false + status
      prepare the volume ---- status ---->  other requests -> error not_ready
      workers load, compile - status ---->  bad requests   -> the usual errors
      every worker ready: stop the responder, hand the front to HostService

The front's socket is used by one thread at a time: the responder's until
:meth:`StartupResponder.stop` has joined it, the host loop's afterwards
(ZeroMQ allows moving a socket between threads across such a barrier).
:class:`StartupStatus` is the one shared object, behind a lock; it prints
each new state (and every tenth of the way) for the terminal.
"""

from __future__ import annotations

import sys
import threading
import time
from collections.abc import Callable
from typing import Any

from cluster.host.front import Front
from cluster.protocol import messages as P
from cluster.protocol import startup as S
from cluster.version import __version__

#: Poll timeout of the responder thread (seconds): how soon it notices stop().
POLL_S = 0.05
#: At most this many peers hear a start-up failure.
MAX_PEERS = 1024


class StartupStatus:
    """The state of a starting service (thread-safe); prints what changes.

    ``say`` gets each line for the terminal (default: stdout, prefixed
    ``npr-cluster serve:``); a state prints when it begins and then every
    tenth of its fraction, or with each new message while the fraction is
    unknown (``failed`` does not: its error is printed where met).
    """

    def __init__(self, say: Callable[[str], None] | None = None) -> None:
        self._lock = threading.Lock()
        self._t0 = time.monotonic()
        self._state, self._fraction, self._message = S.STARTING, None, ""
        self._printed: tuple[str, int, str] | None = None
        self._say = say or _print

    def set(self, state: str, fraction: float | None = None, message: str = "") -> None:
        status = S.make_status(state, fraction, message)
        with self._lock:
            self._state, self._fraction, self._message = state, status["fraction"], message
        tenth = -1 if status["fraction"] is None else int(status["fraction"] * 10)
        if state == S.FAILED:
            return  # the failure is printed once, by whoever met it
        last = self._printed
        moved = last is None or last[0] != state or tenth > last[1]
        if moved or (tenth < 0 and last is not None and message != last[2]):  # a new step
            self._printed = (state, tenth, message)
            self._say(S.describe(status))

    def preparing(self, fraction: float | None, message: str) -> None:
        """The volume's preparation (``report`` of ``cluster.volume.resolve``)."""
        self.set(S.PREPARING, fraction, message)

    def workers(self, stages: dict[int, str], count: int) -> None:
        """The workers' start (``progress`` of ``Workers.ready``): rank -> stage."""
        loaded = sum(1 for s in stages.values() if s in (S.COMPILING, S.READY))
        ready = sum(1 for s in stages.values() if s == S.READY)
        if loaded < count:
            self.set(S.LOADING, loaded / count, f"loading bricks ({loaded} of {count} workers)")
        elif ready < count:
            message = f"compiling kernels ({ready} of {count} workers ready)"
            self.set(S.COMPILING, ready / count, message)

    def snapshot(self) -> dict[str, Any]:
        with self._lock:
            state, fraction, message = self._state, self._fraction, self._message
        return S.make_status(state, fraction, message, time.monotonic() - self._t0)

    @property
    def state(self) -> str:
        with self._lock:
            return self._state


def _print(line: str) -> None:
    print(f"npr-cluster serve: {line}", flush=True)


class StartupResponder:
    """Answers the front from a thread of its own until :meth:`stop`."""

    def __init__(self, front: Front, status: StartupStatus, workers: int) -> None:
        self.front = front
        self.status = status
        self.workers = workers
        self.peers: dict[bytes, None] = {}  # insertion-ordered set of identities seen
        self.answered = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="startup", daemon=True)

    def start(self) -> StartupResponder:
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop answering and join the thread (idempotent); the front is the caller's again."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join()

    def fail(self, message: str) -> None:
        """The start failed: the status says so, and every peer seen hears it (``id`` nil)."""
        self.status.set(S.FAILED, None, message)
        self.stop()
        goodbye = P.make_error(None, P.E_SHUTDOWN, f"the service failed to start: {message}")
        for identity in list(self.peers):
            self.front.send(identity, goodbye)

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                if not self.front.poll(POLL_S):
                    continue
                for identity, frames in self.front.receive_all():
                    self._answer(identity, frames)
            except Exception as exc:  # noqa: BLE001 - the start-up goes on without answers
                print(f"npr-cluster serve: start-up answers stopped: {exc}", file=sys.stderr)
                return

    def _answer(self, identity: bytes, frames: list[bytes]) -> None:
        if identity not in self.peers and len(self.peers) < MAX_PEERS:
            self.peers[identity] = None
        self.answered += 1
        try:
            req = P.parse_request(frames)
        except P.ProtocolError as exc:
            reply = P.make_error(P.request_id_of(frames), exc.code, exc.message, exc.field)
            self.front.send(identity, reply)
            return
        status = self.status.snapshot()
        if req.type == P.HELLO:
            reply = P.make_reply(
                P.HELLO,
                req.id,
                protocol=P.PROTOCOL_VERSION,
                server=f"npr-cluster {__version__}",
                workers=self.workers,
                ready=False,
                status=status,
            )
        elif req.type == P.STATS:
            reply = P.make_reply(P.STATS, req.id, ready=False, status=status, **_idle_stats())
        else:
            message = (
                f"the service is starting ({S.describe(status)}); "
                "ask 'hello' until its 'ready' is true"
            )
            reply = P.make_error(req.id, P.E_NOT_READY, message)
        self.front.send(identity, reply)


def _idle_stats() -> dict[str, Any]:
    """The counters of a ``stats`` reply before the first frame."""
    return {"frames": 0, "fps": 0.0, "version": None, "subscribers": 0}

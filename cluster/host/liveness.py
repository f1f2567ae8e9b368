"""A watchdog for the host: the job must never hang on a dead or stuck worker.

MPICH's hydra normally tears the whole job down when one rank dies, but the
host must not rely on it: its MPI waits (the gather of a frame, the shutdown
broadcast) would block forever if a peer vanished and nobody noticed. This
thread checks, twice a second,

- that every worker running on this machine still exists (``/proc/PID``, not
  a zombie); workers on other machines are covered by the next check only,
- that no frame has been in progress for longer than ``frame_timeout`` s,

and calls ``on_failure(message)`` once (the service prints it and aborts the
MPI job). Pure Python, no MPI: the caller decides how to abort.
"""

from __future__ import annotations

import os
import socket
import threading
import time
from collections.abc import Callable
from pathlib import Path

#: Default longest time one frame may take before the job is declared stuck.
FRAME_TIMEOUT_S = 120.0
#: Seconds between checks.
INTERVAL_S = 0.5


def hostname() -> str:
    return socket.gethostname()


def process_alive(pid: int) -> bool:
    """True while ``pid`` exists on this machine and is not a zombie."""
    stat = Path(f"/proc/{pid}/stat")
    try:
        text = stat.read_text()
    except FileNotFoundError:
        return False
    except OSError:
        text = ""
    if text:
        state = text.rsplit(")", 1)[-1].split()[0]
        return state not in ("Z", "X", "x")
    try:  # no procfs: ask the kernel
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


class Watchdog:
    """Background checks of local worker processes and of frame duration.

    ``workers`` maps world rank to ``(host name, pid)`` as the workers reported
    them when ready. Use :meth:`frame_started` / :meth:`frame_done` around each
    frame. ``stop()`` (or the context manager) ends the thread; idempotent.
    """

    def __init__(
        self,
        workers: dict[int, tuple[str, int]],
        on_failure: Callable[[str], None],
        frame_timeout: float = FRAME_TIMEOUT_S,
        interval: float = INTERVAL_S,
    ) -> None:
        me = hostname()
        self.local = {rank: pid for rank, (host, pid) in workers.items() if host == me}
        self.on_failure = on_failure
        self.frame_timeout = float(frame_timeout)
        self.interval = float(interval)
        self.failed: str | None = None
        self._frame_since: float | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="npr-watchdog", daemon=True)
        self._thread.start()

    def frame_started(self) -> None:
        self._frame_since = time.monotonic()

    def frame_done(self) -> None:
        self._frame_since = None

    def check(self) -> str | None:
        """The reason the job must stop, or None."""
        for rank, pid in sorted(self.local.items()):
            if not process_alive(pid):
                return f"worker rank {rank} (pid {pid}) is gone; stopping the job"
        since = self._frame_since
        if since is not None and time.monotonic() - since > self.frame_timeout:
            return (
                f"a frame has been in progress for more than {self.frame_timeout:g} s "
                "(a worker is stuck or unreachable); stopping the job"
            )
        return None

    def _run(self) -> None:
        while not self._stop.wait(self.interval):
            reason = self.check()
            if reason is not None:
                self.failed = reason
                self.on_failure(reason)
                return

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout=2 * self.interval + 1)

    release = stop

    def __enter__(self) -> Watchdog:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

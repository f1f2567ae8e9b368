"""A command that ends with its owner: ``python -m cluster.service.owner [--group] FD -- CMD...``.

::

    owner process (cluster.launch, npr-cluster launch)
      holds the write end of a pipe ----------------------+
    owner.py (this module, the child)                     | EOF when the owner
      watches the read end FD  <--------------------------+ exits in any way
      runs CMD (mpiexec ...), forwards SIGTERM/SIGINT/SIGHUP to it (not with
      --group: under ``timeout`` every signal reaches the whole process group
      already, and mpiexec must not hear a stop twice: it tears the job down)
      at EOF: SIGTERM to CMD, then after OWNER_GRACE_S SIGKILL to every
      process still below this one; exits

The kernel closes a dead process's descriptors, so EOF comes whether the owner
returned, raised, or was killed with SIGKILL. This process is a child
subreaper (Linux ``PR_SET_CHILD_SUBREAPER``), so processes orphaned below it
(hydra's proxy once mpiexec is gone) stay below it, where the final SIGKILL
finds them: mpiexec starts its proxy and ranks in sessions of their own, out
of reach of a process-group kill.

Why a pipe and not ``PR_SET_PDEATHSIG``: the parent-death signal fires when
the *thread* that forked the child exits, so a service started from a worker
thread (a notebook's) would die with that thread; and it would reach only the
direct child, not mpiexec's ranks. A pipe is held by the owner process as a
whole. (A process the owner forks without exec inherits the write end too:
the service then lives until that child exits as well.)

Standard library and :mod:`cluster.service.job`'s process-tree helper only.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import select
import signal
import subprocess
import sys
import time

from cluster.service.job import descendants

#: Seconds the command gets to stop after SIGTERM once the owner is gone.
OWNER_GRACE_S = 3.0
#: How often the watcher wakes to reap children and look at its command (seconds).
TICK_S = 0.2
PR_SET_CHILD_SUBREAPER = 36
FORWARDED = (signal.SIGTERM, signal.SIGINT, signal.SIGHUP)


def _subreaper() -> None:
    """Become a child subreaper, where Linux offers it (elsewhere: do without)."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(PR_SET_CHILD_SUBREAPER, 1, 0, 0, 0)
    except (OSError, AttributeError):
        pass


def _say(message: str) -> None:
    try:
        print(f"npr-cluster: {message}", file=sys.stderr, flush=True)
    except (OSError, ValueError):  # the owner held our output pipe, too
        pass


class Watch:
    """``cmd`` as a child; its exit status once it ended (or the owner went)."""

    def __init__(self, fd: int, cmd: list[str], forward: bool = True) -> None:
        self.fd = fd
        self.forward_signals = forward
        self.signals: list[int] = []
        for sig in FORWARDED:  # before the child starts: a stop never kills the watcher
            signal.signal(sig, lambda signum, frame: self.signals.append(signum))
        self.child = subprocess.Popen(cmd)  # close_fds: the child does not get ``fd``
        try:  # readable once the child exits: the watcher wakes at once, not at its tick
            self.pidfd: int | None = os.pidfd_open(self.child.pid)
        except (AttributeError, OSError):
            self.pidfd = None
        self.status: int | None = None  # waitpid status of the child

    def reap(self) -> None:
        """Collect every exited child (ours and orphans handed to this subreaper)."""
        while True:
            try:
                pid, status = os.waitpid(-1, os.WNOHANG)
            except ChildProcessError:
                return
            if pid == 0:
                return
            if pid == self.child.pid:
                self.status = status
                self.child.returncode = os.waitstatus_to_exitcode(status)

    def owner_gone(self) -> bool:
        watched = [self.fd] if self.pidfd is None else [self.fd, self.pidfd]
        ready, _, _ = select.select(watched, [], [], TICK_S)
        if self.fd not in ready:
            return False
        try:
            return os.read(self.fd, 4096) == b""
        except OSError:
            return True

    def forward(self) -> None:
        while self.signals:
            sig = self.signals.pop(0)
            if self.status is None and self.forward_signals:
                try:
                    self.child.send_signal(sig)
                except ProcessLookupError:
                    pass

    def run(self) -> int:
        while True:
            self.reap()
            self.forward()
            if self.status is not None:
                self.finish(grace_s=1.0)
                return self.status
            if self.owner_gone():
                _say("the process that started this service is gone; stopping the service")
                if self.status is None:
                    try:
                        self.child.terminate()
                    except ProcessLookupError:
                        pass
                self.finish(OWNER_GRACE_S)
                return self.status if self.status is not None else 1 << 8

    def finish(self, grace_s: float) -> None:
        """Wait up to ``grace_s`` for everything below this process to end; kill the rest."""
        deadline = time.monotonic() + grace_s
        while time.monotonic() < deadline:
            self.reap()
            if self.status is not None and not self._below():
                return
            time.sleep(0.05)
        for pid in self._below():
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        deadline = time.monotonic() + 5.0
        while self._below() and time.monotonic() < deadline:
            self.reap()
            time.sleep(0.05)
        self.reap()

    def _below(self) -> list[int]:
        me = os.getpid()
        return [p for p in descendants(me) if p != me and not _zombie(p)]


def _zombie(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] == "Z"
    except OSError:
        return True


def _exit_like(status: int) -> int:
    """Leave as the child left: the same exit code, or the same signal."""
    if os.WIFSIGNALED(status):
        sig = os.WTERMSIG(status)
        signal.signal(sig, signal.SIG_DFL)
        os.kill(os.getpid(), sig)
        return 128 + sig
    return os.waitstatus_to_exitcode(status)


def main(argv: list[str]) -> int:
    group = argv[:1] == ["--group"]
    if group:
        argv = argv[1:]
    if len(argv) < 3 or argv[1] != "--" or not argv[0].isdigit():
        print("usage: python -m cluster.service.owner [--group] FD -- CMD...", file=sys.stderr)
        return 2
    _subreaper()
    watch = Watch(int(argv[0]), argv[2:], forward=not group)
    return _exit_like(watch.run())


if __name__ == "__main__":
    code = main(sys.argv[1:])
    # Straight out: a stop signal arriving during the interpreter's shutdown
    # (its handlers are gone by then) would kill us and hide the child's status.
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(OSError, ValueError):
            stream.flush()
    os._exit(code)

"""A child process that can never outlive its caller: the one way we run the service.

::

    Job(cmd, deadline_s)          timeout -s KILL DEADLINE CMD...   (own session)
        reader thread  --->  .lines / .output      (a full pipe never blocks it)
    .wait_for(regex, timeout_s)  ->  re.Match, or RuntimeError with the output tail
    .wait(timeout_s)             exit status once it ends by itself (output all read)
    .stop(grace_s)               SIGTERM, then SIGKILL of the whole group -> returncode

The child runs in its own session under ``timeout -s KILL`` and, unless
``detach=True``, under :mod:`cluster.service.owner`, which stops it within
seconds once the caller has gone, however it went (even SIGKILL): the caller
holds one end of a pipe (:class:`OwnerPipe`), the watcher the other. The
deadline is the last resort (a caller that dies while the watcher is killed
too). mpiexec starts hydra's proxy and the ranks in sessions of their own;
they go when mpiexec goes. ``stop()`` sends SIGTERM (``timeout``
passes it to the command; mpiexec forwards it to the ranks) and kills the
group if it has not exited after the grace period. ``stop()`` is idempotent;
``release()`` and leaving a ``with`` block call it.

Used by the service benchmarks (``cluster.bench``), the launcher's stop
path (``stop_group``) and the tests' service harnesses. Standard library
and :mod:`cluster.errors` only; reads ``/proc`` for the process tree (Linux).
"""

from __future__ import annotations

import math
import os
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from cluster.errors import UserError


def find_mpiexec(explicit: str | None) -> str:
    """``--mpiexec``, else the mpich wheel's mpiexec beside ``sys.executable``, else PATH."""
    if explicit:
        path = shutil.which(explicit) or (explicit if Path(explicit).is_file() else None)
        if path is None:
            raise UserError(f"--mpiexec {explicit!r} not found or not executable")
        return path
    beside = Path(sys.executable).parent / "mpiexec"
    if beside.is_file():
        return str(beside)
    found = shutil.which("mpiexec")
    if found is None:
        raise UserError("no mpiexec found beside this Python or on PATH; pass --mpiexec PATH")
    return found


#: The repository root: the default working directory (``python -m cluster.cli`` works there).
ROOT = Path(__file__).resolve().parents[2]
#: The line the service's host prints once it accepts clients.
LISTEN = re.compile(r"listening on (tcp://\S+)")
#: The line it prints once its front is bound (it answers with its start-up status).
STARTING = re.compile(r"starting at (tcp://\S+)")
#: Seconds a job gets to exit after SIGTERM before its group is killed.
GRACE_S = 20.0
#: Seconds to wait for the exit status once the group has been killed.
KILL_WAIT_S = 10.0
#: Lines of output quoted when a wait fails.
TAIL_LINES = 40
CLK_TCK = os.sysconf("SC_CLK_TCK")


def stop_group(
    proc: subprocess.Popen[Any],
    grace_s: float,
    sig: int = signal.SIGTERM,
    kill_wait_s: float | None = KILL_WAIT_S,
) -> int:
    """Send ``sig`` to ``proc``; after ``grace_s`` seconds SIGKILL its process group.

    ``proc`` must lead its own process group (``start_new_session=True``).
    Returns the exit status; does nothing but return it when ``proc`` has
    already exited. ``kill_wait_s=None`` waits for the killed group without a
    limit.
    """
    if proc.poll() is None:
        proc.send_signal(sig)
        try:
            proc.wait(timeout=grace_s)
        except subprocess.TimeoutExpired:
            try:
                os.killpg(proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            proc.wait(timeout=kill_wait_s)
    assert proc.returncode is not None
    return proc.returncode


def descendants(pid: int) -> list[int]:
    """``pid`` and every live process below it (from the parent ids in ``/proc/*/stat``)."""
    children: dict[int, list[int]] = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            stat = Path(f"/proc/{entry}/stat").read_text()
        except OSError:
            continue
        ppid = int(stat.rsplit(")", 1)[1].split()[1])
        children.setdefault(ppid, []).append(int(entry))
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        out.append(p)
        todo.extend(children.get(p, []))
    return out


def cpu_seconds(pids: Sequence[int]) -> float:
    """User + system CPU seconds used so far by the live processes ``pids``."""
    total = 0
    for pid in pids:
        try:
            fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        total += int(fields[11]) + int(fields[12])  # utime + stime
    return total / CLK_TCK


def serve_command(
    volume: str | Path,
    workers: int,
    *options: str,
    bind: str = "tcp://127.0.0.1:0",
    mpiexec: str | None = None,
    mpi_options: Sequence[str] = (),
) -> list[str]:
    """``mpiexec MPI_OPTIONS -n P+1 python -m cluster.cli serve VOLUME --bind BIND OPTIONS...``.

    ``mpiexec`` as in ``npr-cluster launch --mpiexec`` (default: the one
    beside this Python, else PATH; UserError when there is none);
    ``mpi_options`` go to mpiexec (a hostfile, a launcher).
    """
    if workers < 1:
        raise ValueError(f"workers must be at least 1, got {workers}")
    cmd = [find_mpiexec(mpiexec), *mpi_options, "-n", str(workers + 1)]
    cmd += [sys.executable, "-m", "cluster.cli"]
    return [*cmd, "serve", str(volume), "--bind", bind, *options]


class OwnerPipe:
    """This process as the owner of a child: the child ends when this process does.

    ``wrap(cmd)`` runs ``cmd`` under :mod:`cluster.service.owner`, which watches
    the read end of a pipe whose write end only this process holds; start the
    child with ``pass_fds=pipe.pass_fds``, then call ``started()``. ``close()``
    (idempotent) lets go of the write end: the child then stops, as it does
    when this process dies in any way.
    """

    def __init__(self) -> None:
        self._read, self._write = os.pipe()  # neither is inherited unless passed

    @property
    def pass_fds(self) -> tuple[int, ...]:
        return (self._read,) if self._read >= 0 else ()

    def wrap(self, cmd: Sequence[str], group: bool = False) -> list[str]:
        """``cmd`` under the watcher; ``group``: signals reach the whole group (``timeout``)."""
        flag = ["--group"] if group else []
        return [sys.executable, "-m", "cluster.service.owner", *flag, str(self._read), "--", *cmd]

    def started(self) -> None:
        """The child has its copy of the read end; close ours."""
        if self._read >= 0:
            os.close(self._read)
            self._read = -1

    def close(self) -> None:
        self.started()
        if self._write >= 0:
            os.close(self._write)
            self._write = -1


class Job:
    """``cmd`` in its own session under ``timeout -s KILL deadline_s``; output collected.

    ``env`` is added to this process's environment; stdout and stderr are
    merged into ``lines`` (without newlines) by a reader thread. Unless
    ``detach``, the job also ends within seconds of this process's end, however
    it ends (:class:`OwnerPipe`); ``deadline_s`` is the last resort.
    """

    def __init__(
        self,
        cmd: Sequence[str | Path],
        deadline_s: float = 300.0,
        env: Mapping[str, str] | None = None,
        cwd: str | Path = ROOT,
        name: str | None = None,
        detach: bool = False,
    ) -> None:
        if not cmd:
            raise ValueError("cmd must name a program, got an empty command")
        if not deadline_s > 0:
            raise ValueError(f"deadline_s must be positive, got {deadline_s}")
        self.cmd = [str(c) for c in cmd]
        self.name = name or Path(self.cmd[0]).name
        self.deadline_s = deadline_s
        self.lines: list[str] = []
        self.started = time.monotonic()
        self.owner = None if detach else OwnerPipe()
        run = self.cmd if self.owner is None else self.owner.wrap(self.cmd, group=True)
        try:
            self.proc = subprocess.Popen(
                ["timeout", "-s", "KILL", str(math.ceil(deadline_s)), *run],
                cwd=cwd,
                env={**os.environ, **(env or {})},
                stdout=subprocess.PIPE,
                stderr=subprocess.STDOUT,
                text=True,
                start_new_session=True,
                pass_fds=() if self.owner is None else self.owner.pass_fds,
            )
        finally:
            if self.owner is not None:
                self.owner.started()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.append(line.rstrip("\n"))

    @property
    def pid(self) -> int:
        """The pid of the job's leader (the ``timeout`` wrapper; its group is the job)."""
        return self.proc.pid

    @property
    def output(self) -> str:
        """Everything the job printed so far, one string."""
        return "\n".join(self.lines)

    def tail(self, n: int = TAIL_LINES) -> str:
        """The last ``n`` lines of output."""
        return "\n".join(self.lines[-n:])

    def pids(self) -> list[int]:
        """Every live process of the job (the wrapper, the command, what it started)."""
        return descendants(self.proc.pid)

    def wait_for(
        self,
        pattern: str | re.Pattern[str],
        timeout_s: float,
        grace_s: float = GRACE_S,
        on_line: Callable[[str], None] | None = None,
    ) -> re.Match[str]:
        """The first output line's match of ``pattern``, waiting up to ``timeout_s``.

        RuntimeError, with the last lines of output, when the job exits without
        printing such a line or time runs out; the job is stopped first
        (``stop(grace_s)``). ``on_line`` sees each line meanwhile.
        """
        rx = re.compile(pattern)
        deadline = time.monotonic() + timeout_s
        seen = 0
        while True:
            exited = self.proc.poll() is not None
            if exited:
                self._reader.join(timeout=5)  # so the last lines are in
            new = self.lines[seen:]
            seen += len(new)
            for line in new:
                if on_line is not None:
                    on_line(line)
                m = rx.search(line)
                if m:
                    return m
            if exited:
                raise RuntimeError(
                    f"{self.name} exited ({self.proc.returncode}) without a line matching "
                    f"{rx.pattern!r}; last output:\n{self.tail()}"
                )
            if time.monotonic() >= deadline:
                self.stop(grace_s)
                raise RuntimeError(
                    f"{self.name} printed no line matching {rx.pattern!r} within "
                    f"{timeout_s} s; last output:\n{self.tail()}"
                )
            time.sleep(0.05)

    def wait(self, timeout_s: float) -> int:
        """Wait for the job to exit by itself and its output to be read; the exit status.

        ``subprocess.TimeoutExpired`` when it is still running after ``timeout_s``.
        """
        rc = self.proc.wait(timeout=timeout_s)
        self._release_owner()
        self._reader.join(timeout=5)
        return rc

    def stop(self, grace_s: float = GRACE_S) -> int:
        """SIGTERM, then SIGKILL of the group after ``grace_s``; the exit status."""
        rc = stop_group(self.proc, grace_s)
        self._release_owner()
        self._reader.join(timeout=5)
        return rc

    def _release_owner(self) -> None:
        if self.owner is not None:
            self.owner.close()

    def kill(self) -> int:
        """SIGKILL to the whole group now; the exit status."""
        try:
            os.killpg(self.proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        rc = self.proc.wait(timeout=KILL_WAIT_S)
        self._release_owner()
        self._reader.join(timeout=5)
        return rc

    def release(self) -> None:
        """Stop the job (idempotent)."""
        self.stop()

    def __enter__(self) -> Job:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


class ServiceJob(Job):
    """``mpiexec -n P+1 python -m cluster.cli serve VOLUME ...`` as a Job.

    ``threads`` sets ``LP_NUM_THREADS`` (llvmpipe threads per rank); left
    out, the caller's value is kept, else 1. ``env`` is applied last.
    ``wait_ready()`` waits for the host's "listening on" line and gives the
    address.
    """

    def __init__(
        self,
        volume: str | Path,
        workers: int,
        *options: str,
        bind: str = "tcp://127.0.0.1:0",
        mpiexec: str | None = None,
        threads: int | None = None,
        deadline_s: float = 300.0,
        env: Mapping[str, str] | None = None,
        cwd: str | Path = ROOT,
    ) -> None:
        lp = str(threads) if threads is not None else os.environ.get("LP_NUM_THREADS", "1")
        cmd = serve_command(volume, workers, *options, bind=bind, mpiexec=mpiexec)
        super().__init__(cmd, deadline_s, {"LP_NUM_THREADS": lp, **(env or {})}, cwd, "service")
        self.workers = workers
        self.address: str | None = None

    def wait_ready(self, timeout_s: float = 120.0, grace_s: float = GRACE_S) -> str:
        """The service's address once the host prints it (see ``Job.wait_for``)."""
        self.address = self.wait_for(LISTEN, timeout_s, grace_s).group(1)
        return self.address

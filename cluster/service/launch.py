"""Starting the service from outside: which mpiexec, threads per rank, addresses.

Shared by ``npr-cluster launch``, :func:`cluster.launch` and the benchmarks;
:mod:`cluster.service.job` runs what it builds.
"""

from __future__ import annotations

import os
import shutil
import socket
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from cluster.errors import UserError
from cluster.service.job import find_mpiexec, serve_command
from cluster.service.options import DEFAULT_PREFETCH, check_options
from cluster.volume.bricksize import DEFAULT_MEMORY


def fair_threads(workers: int, cores: int | None = None) -> int:
    """llvmpipe threads per rank: the cores shared out among the P renderers."""
    if cores is None:
        try:
            cores = len(os.sched_getaffinity(0))
        except AttributeError:  # not Linux
            cores = os.cpu_count() or 1
    return max(1, cores // max(1, workers))


def concrete_bind(bind: str) -> str:
    """Replace port 0 by a free port, so the address can be printed and shared."""
    if not (bind.startswith("tcp://") and bind.rsplit(":", 1)[-1] in ("0", "*")):
        return bind
    host = bind[len("tcp://") :].rsplit(":", 1)[0]
    probe_host = "127.0.0.1" if host in ("*", "0.0.0.0") else host.strip("[]")
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((probe_host, 0))
        port = s.getsockname()[1]
    return f"tcp://{host}:{port}"


def connect_address(bind: str) -> str:
    """Where a local client connects for a given bind address."""
    head, port = bind.rsplit(":", 1)
    host = head[len("tcp://") :] if head.startswith("tcp://") else None
    if host in ("*", "0.0.0.0"):
        return f"tcp://127.0.0.1:{port}"
    return bind


#: Seconds the ranks get to exit after the stop signal before the group is killed.
GRACE_S = 15.0


def serve_flags(opts: Any) -> list[str]:
    """The ``serve`` options after VOLUME and ``--bind`` for a ``ServeOptions``."""
    cmd = ["--strategy", opts.strategy, "--brick", str(opts.brick)]
    for flag in ("log", "style", "view", "keys", "state", "frame_timeout", "backend"):
        value = getattr(opts, flag, None)
        if value:
            cmd += [f"--{flag.replace('_', '-')}", str(value)]
    cmd += ["--interactive-fps", f"{opts.interactive_fps:g}"]  # 0 is a mode, not "unset"
    memory = str(getattr(opts, "memory_per_worker", DEFAULT_MEMORY))
    if memory != DEFAULT_MEMORY:
        cmd += ["--memory-per-worker", memory]
    bricks = getattr(opts, "bricks", None)
    if bricks is not None:
        cmd += ["--bricks", str(bricks)]
    prefetch = getattr(opts, "prefetch", DEFAULT_PREFETCH)
    if prefetch != DEFAULT_PREFETCH:
        cmd += ["--prefetch", str(prefetch)]
    if getattr(opts, "draft_levels", False):
        cmd.append("--draft-levels")
    if opts.insecure:
        cmd.append("--insecure")
    return cmd


def service_command(
    opts: Any, workers: int, mpiexec: str | None = None, mpi_options: Sequence[str] = ()
) -> tuple[list[str], dict[str, str], str]:
    """``npr-cluster launch``'s service: its command line, environment and client address.

    ``opts`` is a :class:`cluster.service.options.ServeOptions`; everything that
    can be rejected is, before anything starts. Shared by the command and
    ``cluster.launch``. ``mpi_options`` go to mpiexec (:func:`hostfile_options`).
    """
    if workers < 1:
        raise UserError(f"--workers must be at least 1, got {workers}")
    check_options(opts)
    opts.brick_count(workers)
    found = find_mpiexec(mpiexec)
    bind = concrete_bind(opts.bind)
    env = dict(os.environ)
    env["LP_NUM_THREADS"] = str(fair_threads(workers))
    cmd = serve_command(
        opts.volume, workers, *serve_flags(opts), bind=bind, mpiexec=found, mpi_options=mpi_options
    )
    return cmd, env, connect_address(bind)


def hostfile_options(hostfile: str | None, launcher_exec: str | None) -> list[str]:
    """mpiexec options for ``launch --hostfile FILE [--launcher-exec CMD]``.

    The hostfile must be readable with one ``host[:slots]`` per line (``#``
    comments allowed). ``CMD`` replaces ssh in Hydra's ssh launcher: Hydra
    runs ``CMD [-x] HOST COMMAND...`` for every other host (e.g.
    ``deploy/netns-ssh.sh`` on a namespace cluster).
    """
    if hostfile is None:
        if launcher_exec is not None:
            raise UserError("--launcher-exec needs --hostfile (the hosts to launch on)")
        return []
    path = Path(hostfile)
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except OSError as exc:
        raise UserError(f"--hostfile {hostfile!r}: cannot read it ({exc.strerror})") from None
    hosts = [line.split("#", 1)[0].strip() for line in lines]
    hosts = [h for h in hosts if h]
    if not hosts:
        raise UserError(f"--hostfile {hostfile!r} lists no hosts")
    for entry in hosts:
        host, _, slots = entry.partition(":")
        if not host or " " in entry or (slots and not (slots.isdigit() and int(slots) >= 1)):
            raise UserError(f"--hostfile {hostfile!r}: {entry!r} is not host[:slots]")
    options = ["-f", str(path)]
    if launcher_exec is not None:
        exe = shutil.which(launcher_exec) or (
            launcher_exec if os.access(launcher_exec, os.X_OK) else None
        )
        if exe is None:
            raise UserError(f"--launcher-exec {launcher_exec!r} not found or not executable")
        options += ["-launcher", "ssh", "-launcher-exec", str(Path(exe).resolve())]
    return options

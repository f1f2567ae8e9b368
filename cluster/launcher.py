"""``cluster.launch(volume, workers=P, ...)``: ``npr-cluster launch`` from Python.

::

    with cluster.launch("builtin:phantom@64", workers=2) as service:
        viewer = Viewer(service.address)
    # leaving the block stops every rank (SIGTERM, then the process group is killed)

The arguments become the same ``ServeOptions`` as ``npr-cluster launch``'s and go
through the same ``cluster.service.launch.service_command`` (the same checks,
thread share and ``serve`` command line);
the service runs as a :class:`cluster.service.job.Job` (its own session,
output collected) and **ends with this process**: when the Python process
that called ``launch`` exits in any way (a kernel restart, a crash, SIGKILL),
the service stops within seconds (:mod:`cluster.service.owner`).
``detach=True`` is the one exception: the service then runs until
``stop()`` or ``deadline_s``, whichever comes first (``deadline_s`` is the
last resort either way). ``style`` and ``view`` may be documents (dicts):
they are set through a client once the service listens.
"""

from __future__ import annotations

from dataclasses import fields
from pathlib import Path
from typing import Any

from cluster.client import Client
from cluster.errors import UserError
from cluster.service.job import LISTEN, STARTING, Job
from cluster.service.launch import GRACE_S, service_command
from cluster.service.options import ServeOptions

#: The last resort: a service started from Python is killed after this long.
DEFAULT_DEADLINE_S = 24 * 3600.0


class Service:
    """A running service; ``address`` is where clients connect."""

    def __init__(self, job: Any, address: str, workers: int) -> None:
        self.job = job
        self.address = address
        self.workers = workers

    @property
    def running(self) -> bool:
        return self.job.proc.poll() is None

    @property
    def output(self) -> str:
        """What the ranks printed so far (for a failing start or a post-mortem)."""
        return self.job.output

    def wait_ready(self, timeout_s: float = 300.0, progress: bool = True) -> Service:
        """Block until every worker is ready (``launch(wait=False)``); ``progress``
        prints the start-up's states meanwhile. RuntimeError if it fails to start."""
        self.job.wait_for(LISTEN, timeout_s, on_line=_echo if progress else None)
        return self

    def stop(self, grace_s: float | None = None) -> int:
        """Stop every rank (idempotent); the service's exit status."""
        return self.job.stop(GRACE_S if grace_s is None else grace_s)

    close = stop

    def __enter__(self) -> Service:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def __repr__(self) -> str:
        state = "running" if self.running else f"stopped ({self.job.proc.returncode})"
        return f"<npr-cluster service {self.address}, {self.workers} workers, {state}>"


def launch(
    volume: str | Path = "builtin:phantom",
    workers: int = 2,
    *,
    style: str | dict[str, Any] | None = None,
    view: str | dict[str, Any] | None = None,
    bind: str = "tcp://127.0.0.1:0",
    mpiexec: str | None = None,
    ready_timeout_s: float = 300.0,
    deadline_s: float = DEFAULT_DEADLINE_S,
    detach: bool = False,
    wait: bool = True,
    progress: bool = True,
    **options: Any,
) -> Service:
    """Start ``mpiexec`` with the host and ``workers`` renderers; return once it listens.

    ``options`` are the other ``npr-cluster launch`` flags by name
    (``brick=64`` or ``"native"`` / ``"auto"`` with ``memory_per_worker="512M"``,
    ``bricks=8`` for several bricks per worker,
    ``strategy="direct-send"``, ``interactive_fps=0``,
    ``keys="DIR"``, ``state="FILE"``, ``log="FILE"``, ``frame_timeout=S``,
    ``insecure=True``, ``backend="cpu"``); the web gateway is not offered (run ``npr-cluster
    web`` beside it). Bad values raise :class:`~cluster.errors.UserError`; a
    service that fails to start raises RuntimeError with its last output.
    ``detach``: the service outlives this process (until ``deadline_s``).
    ``wait``: return once every worker is ready (else as soon as the host
    answers: clients, the notebook ``Viewer`` among them, see its start-up
    status; ``Service.wait_ready()`` waits for the rest). ``progress``: print
    the start-up's states (preparing, loading, compiling, ready) meanwhile.
    """
    known = {f.name for f in fields(ServeOptions)} - {"volume", "bind", "style", "view"}
    unknown = sorted(set(options) - known)
    if unknown:
        hint = (
            " (it starts no web gateway: run `npr-cluster web` beside it)"
            if "web" in unknown
            else ""
        )
        names = ", ".join(sorted(known))
        raise UserError(f"cluster.launch: unknown option {unknown[0]!r}{hint}; known: {names}")
    opts = ServeOptions(
        volume=str(volume),
        bind=bind,
        style=style if isinstance(style, str) else None,
        view=view if isinstance(view, str) else None,
        **options,
    )
    documents = isinstance(style, dict) or isinstance(view, dict)
    if documents and not wait:
        raise UserError(
            "cluster.launch: style or view documents need wait=True (or set them later)"
        )
    cmd, env, address = service_command(opts, workers, mpiexec)
    threads = {"LP_NUM_THREADS": env["LP_NUM_THREADS"]}
    job = Job(cmd, deadline_s, threads, name="service", detach=detach)
    try:
        echo = _echo if progress else None
        job.wait_for(LISTEN if wait else STARTING, ready_timeout_s, on_line=echo)
        service = Service(job, address, workers)
        if documents:
            with Client(address, timeout=60.0) as client:
                if isinstance(style, dict):
                    client.set_style(style)
                if isinstance(view, dict):
                    client.set_view(view)
    except BaseException:
        job.stop(GRACE_S)
        raise
    return service


def _echo(line: str) -> None:
    """The service's own lines (its start-up states, warnings, errors), as it prints them."""
    if line.startswith("npr-cluster"):
        print(line, flush=True)

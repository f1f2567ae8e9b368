"""What the host needs from its workers, with no MPI in sight.

The host (``cluster.host.service``) talks to its workers only through a
:class:`Workers`: wait until they are ready, render one frame command, poll
for a failure outside a frame, shut them down. Two implementations:

- :class:`cluster.service.mpi_workers.MPIWorkers`: ranks 1..P of the MPI job
  (``cluster.service.worker_rank``), one broadcast per frame, the composited image gathered to
  rank 0, one report per worker;
- :class:`cluster.service.synthetic.SyntheticWorkers`: the same commands and
  reports in-process (no MPI, no GL), for tests and page development.

A frame command is an open dict: ``cmd``, ``seq``, ``version``,
``style_version``, ``view`` and (only when it changed) ``style``; a host may
add entries (workers ignore the ones they do not know). Serving a time
series, the view's ``time`` is the step every worker renders, ``window`` the
steps to prefetch next (cluster/host/playback.py), and each report's
``held`` the steps that worker holds after the frame (``failed``: those it
could not read; ``step_error``: it could not read this frame's step, and
rendered nothing).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

#: ``progress({rank: stage})`` while the workers start (see Workers.ready).
Progress = Callable[[dict[int, str]], None]

# Commands (the "cmd" field of a broadcast).
CMD_FRAME = "frame"
CMD_SHUTDOWN = "shutdown"
CMD_HOLD = "hold"


class WorkerFailure(Exception):
    """A worker reported an error; the service must go down."""


class WorkerStartError(WorkerFailure):
    """Workers could not load their bricks because of bad input (exit status 2)."""


class UnreadableStep(Exception):
    """A step of the time series could not be read by some worker; the frame is void."""

    def __init__(self, step: int, message: str) -> None:
        super().__init__(message)
        self.step, self.message = step, message


@dataclass
class Rendered:
    """One frame from the workers, before any conversion to 8 bits.

    ``image`` is the composited frame, ``(H, W, 4)`` float32 premultiplied RGBA,
    row 0 at the top. ``reports`` maps worker rank to its report: ``times``
    (stage -> seconds or counts) and ``error`` (None or the message), plus
    whatever a worker adds.
    """

    image: np.ndarray
    reports: dict[int, dict[str, Any]] = field(default_factory=dict)
    #: ``(H, W)`` float32 depth of a frame whose style has a halo (``inf``: no hit).
    depth: np.ndarray | None = None

    @property
    def errors(self) -> list[str]:
        return [str(r["error"]) for _, r in sorted(self.reports.items()) if r.get("error")]

    @property
    def held(self) -> set[int]:
        """The steps every worker reported holding (empty unless serving a series)."""
        return held_by_all(self.reports.values())

    @property
    def failed(self) -> dict[int, str]:
        """Steps some worker could not read, and why (reports' ``failed``)."""
        return failed_by_any(self.reports.values())

    @property
    def step_error(self) -> tuple[int, str] | None:
        """``(step, message)`` when a worker could not read this frame's step."""
        for _, r in sorted(self.reports.items()):
            if r.get("step_error"):
                return int(r.get("step", -1)), str(r["step_error"])
        return None


def failed_by_any(reports: Any) -> dict[int, str]:
    """Every report's ``failed`` steps (step -> why), merged."""
    out: dict[int, str] = {}
    for r in reports:
        for step, why in (r.get("failed") or {}).items():
            out.setdefault(int(step), str(why))
    return out


def held_by_all(reports: Any) -> set[int]:
    """The steps named in every report's ``held`` (empty when any report lacks it)."""
    sets = [set(r.get("held") or ()) for r in reports]
    return set.intersection(*sets) if sets else set()


class Workers(Protocol):
    """The host's side of the workers."""

    @property
    def count(self) -> int:
        """Number of workers (bricks)."""
        ...

    def ready(
        self, timeout: float | None = None, progress: Progress | None = None
    ) -> dict[int, tuple[str, int]]:
        """Wait until every worker has loaded its brick: rank -> (host name, pid).

        ``progress`` hears each worker's stage meanwhile: ``{rank: stage}``,
        stage ``loading`` (reading its brick), ``compiling`` (building its
        renderer) or ``ready`` (cluster/protocol/startup.py's names). Raises
        WorkerStartError when every failure was bad input, WorkerFailure for
        any other failure, TimeoutError after ``timeout`` seconds.
        """
        ...

    def render(self, command: dict[str, Any]) -> Rendered:
        """Send one frame command; the composited image and every worker's report.

        A worker that fails while rendering reports its error (``Rendered.errors``)
        rather than raising, so the caller decides what a failure means.
        """
        ...

    def hold(self, window: list[int]) -> tuple[set[int], dict[int, str]]:
        """Ask every worker to prefetch ``window`` (steps, in order).

        The steps all of them hold now, and those some could not read (step ->
        why). Only while serving a time series; cheap (no frame is rendered).
        """
        ...

    def poll_error(self) -> str | None:
        """A failure a worker reported outside a frame, if one is waiting (never blocks)."""
        ...

    def shutdown(self, status: int, timeout: float) -> None:
        """Tell every worker to exit with ``status``; TimeoutError if they do not listen."""
        ...

    def abort(self, status: int) -> None:
        """Tear the whole job down now (the workers are stuck or gone)."""
        ...

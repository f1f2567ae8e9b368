"""The host's side of the MPI job: ranks 1..P running ``worker_rank.py``."""

from __future__ import annotations

import os
import threading
from typing import Any

from mpi4py import MPI

from cluster.compositing import gather
from cluster.host.workers import (
    CMD_HOLD,
    CMD_SHUTDOWN,
    Progress,
    Rendered,
    WorkerFailure,
    WorkerStartError,
    failed_by_any,
    held_by_all,
)
from cluster.service import mpi
from cluster.style.halo import halo_of

#: Longest wait for the workers' per-frame reports after the gather.
REPORT_TIMEOUT_S = 30.0


class MPIWorkers:
    """:class:`~cluster.host.workers.Workers` over ``world`` (the host is rank 0)."""

    def __init__(self, world: MPI.Comm) -> None:
        self.world = world
        self.ranks = list(range(1, world.Get_size()))
        self._depth = False  # the last style's halo is on: its frames carry a depth

    @property
    def count(self) -> int:
        return len(self.ranks)

    def ready(
        self, timeout: float | None = None, progress: Progress | None = None
    ) -> dict[int, tuple[str, int]]:
        stages: dict[int, str] = {}

        def heard() -> None:  # each worker's stage, until all are ready
            changed = False
            while True:
                ok, obj, source = mpi.poll_object(self.world, MPI.ANY_SOURCE, mpi.TAG_STAGE)
                if not ok:
                    break
                if stages.get(source) != "ready":
                    stages[source] = str(obj.get("stage"))
                    changed = True
            if changed and progress is not None:
                progress(dict(stages))

        got = mpi.collect_objects(
            self.world, self.ranks, mpi.TAG_READY, timeout=timeout, idle=heard
        )
        heard()  # every stage message is taken; none is left behind
        if progress is not None:
            progress({rank: "ready" for rank in got})
        processes = {rank: (str(r["host"]), int(r["pid"])) for rank, r in got.items() if "pid" in r}
        failed = [r for _, r in sorted(got.items()) if r.get("error")]
        if failed and all(r.get("user") for r in failed):
            # Bad input (a damaged prepared file): one line, exit status 2.
            raise WorkerStartError("; ".join(dict.fromkeys(r["error"] for r in failed)))
        if failed:
            raise WorkerFailure("; ".join(f"worker failed to start: {r['error']}" for r in failed))
        return processes

    def render(self, command: dict[str, Any]) -> Rendered:
        mpi.bcast_command(self.world, command)
        if "style" in command:  # sent only when it changed: a halo's frames have depth
            self._depth = halo_of(command["style"]).enabled
        image = gather(self.world, None, 0, depth=self._depth)
        reports = mpi.collect_objects(
            self.world, self.ranks, mpi.TAG_REPORT, timeout=REPORT_TIMEOUT_S
        )
        assert image is not None  # the root of the gather always gets the frame
        full = image.data if image.rect[:2] == (0, 0) and not image.is_empty else image.to_full()
        if full.shape[:2] != image.full_shape:
            full = image.to_full()
        return Rendered(full, reports, image.depth_full())

    def hold(self, window: list[int]) -> tuple[set[int], dict[int, str]]:
        mpi.bcast_command(self.world, {"cmd": CMD_HOLD, "window": list(window)})
        got = mpi.collect_objects(self.world, self.ranks, mpi.TAG_HELD, timeout=REPORT_TIMEOUT_S)
        return held_by_all(got.values()), failed_by_any(got.values())

    def poll_error(self) -> str | None:
        ok, obj, source = mpi.poll_object(self.world, MPI.ANY_SOURCE, mpi.TAG_ERROR)
        if not ok:
            return None
        return str(obj.get("error") or f"worker rank {source} failed")

    def shutdown(self, status: int, timeout: float) -> None:
        mpi.bcast_command(self.world, {"cmd": CMD_SHUTDOWN, "status": status}, timeout=timeout)

    def abort(self, status: int) -> None:
        """``MPI_Abort`` from the main thread, or from any thread at MPI_THREAD_MULTIPLE.

        Below that level MPI may not be called from a second thread (the
        watchdog's): the process exits instead, and mpiexec, seeing a rank end
        without finalising, takes the job down.
        """
        if threading.current_thread() is threading.main_thread() or (
            MPI.Query_thread() >= MPI.THREAD_MULTIPLE
        ):
            self.world.Abort(status)
        os._exit(status)

"""What the ranks of an MPI-parallel preparation agree on: a merged result or the first error.

Used by cluster/service/mpi_prep.py (one volume) and
cluster/service/mpi_series_prep.py (a time series): a failing rank describes
its failure in one line (:func:`describe_failure`), rank 0 merges every rank's
part or picks the first error and broadcasts the outcome (:func:`decide`), and
a rank waiting for rank 0's next request polls and sleeps (:func:`wait_ask`),
and rank 0's write ends with every rank told to stop or that it is done
(:func:`root_writes`).
"""

from __future__ import annotations

import traceback
from collections.abc import Callable
from typing import Any

from mpi4py import MPI

from cluster.compositing.waiting import Backoff
from cluster.errors import UserError
from cluster.service.mpi import bcast_command, collect_objects, poll_object, send_object

TAG_ASK = 42  # 0 -> rank: the item wanted next, or -(exit status): stop


class RankFailed(UserError):
    """This rank stops because another one failed (rank 0 prints the cause).

    ``exit_code`` is rank 0's (1: the output could not be stored, 2: bad input).
    """

    def __init__(self, message: str, exit_code: int = 2) -> None:
        super().__init__(message)
        self.exit_code = exit_code


def describe_failure(exc: BaseException) -> str:
    """One line for a rank's failure: a user error's own text, else what failed."""
    if isinstance(exc, UserError):
        return str(exc)
    if isinstance(exc, MemoryError):
        return "out of memory"
    last = traceback.format_exception_only(type(exc), exc)[-1].strip()
    return f"internal failure: {last}"


def decide(comm: MPI.Comm, parts: list[tuple[Any, str | None]], merge: Callable) -> Any:
    """Rank 0 merges ``parts`` (every rank's ``(value, error)``, rank order) or finds the
    first error; every rank gets the merged value, or raises (rank 0 ``UserError``, the
    others :class:`RankFailed`). Only rank 0's ``parts`` are read."""
    message: dict[str, Any] = {}
    if comm.Get_rank() == 0:
        errors = [e for _, e in parts if e]
        if errors:
            message = {"error": errors[0]}
        else:
            try:
                message = {"value": merge([p for p, _ in parts])}
            except Exception as exc:
                message = {"error": f"rank 0: {describe_failure(exc)}"}
    message = bcast_command(comm, message)
    if "error" in message:
        if comm.Get_rank() == 0:
            raise UserError(message["error"])
        raise RankFailed(message["error"])
    return message["value"]


def agree(
    comm: MPI.Comm, compute: Callable[[], Any], merge: Callable, tag: int, name_root: bool = True
) -> Any:
    """Each rank's ``compute()`` sent to rank 0 on ``tag`` and :func:`decide`-d there; every
    rank gets the merged value or stops. A failure reads ``rank R: ...``; rank 0's own
    without the prefix where ``name_root`` is false."""
    rank, size = comm.Get_rank(), comm.Get_size()
    try:
        local, error = compute(), None
    except Exception as exc:  # reported by rank 0, then every rank stops
        why = describe_failure(exc)
        local, error = None, f"rank {rank}: {why}" if rank or name_root else why
    if rank != 0:
        send_object(comm, (local, error), 0, tag)
        return decide(comm, [], merge)
    got = collect_objects(comm, list(range(1, size)), tag)
    return decide(comm, [(local, error)] + [got[r] for r in range(1, size)], merge)


def wait_ask(comm: MPI.Comm) -> int:
    """Rank 0's next request (:data:`TAG_ASK`), polled with a sleeping back-off."""
    backoff = Backoff(cap=20e-3)
    while True:
        ok, obj, _ = poll_object(comm, 0, TAG_ASK)
        if ok:
            return int(obj)
        backoff.sleep()


def root_writes(comm: MPI.Comm, write: Callable[[], Any]) -> Any:
    """Rank 0: ``write()``, then every other rank told on :data:`TAG_ASK` that it is
    done (0) or, if ``write`` raised, to stop with rank 0's exit status (negated;
    the exception propagates)."""
    size = comm.Get_size()
    try:
        result = write()
    except BaseException as exc:
        code = int(getattr(exc, "exit_code", 2))  # the others exit as rank 0 does
        for r in range(1, size):  # eager small sends: nobody waits on them
            comm.isend(-code, dest=r, tag=TAG_ASK)
        raise
    for r in range(1, size):
        send_object(comm, 0, r, TAG_ASK)
    return result

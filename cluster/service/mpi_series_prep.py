"""MPI-parallel preparation of a time series: ``mpiexec -n R npr-cluster prep SERIES ...``.

The ranks share the steps (cluster/volume/series_prep.py does the work):

1. **Statistics.** Sampled step ``sample[i]`` is counted by rank ``i % R``;
   rank 0 merges the parts (counts add, the magnitude percentile ignores
   order), so the shared tables equal one process's, and broadcasts the meta.
2. **Steps.** Step ``t`` is read and its bricks computed by rank ``t % R``, one
   brick at a time. Rank 0 is the one writer: it writes the steps in order,
   asking each step's rank for its bricks in turn (a rank holds one step and
   at most one finished brick), and renames the file into place when every
   step is written. The file is byte for byte the one a single process writes.
3. **Failure.** As for one volume (cluster/service/mpi_prep.py): a rank that
   fails sends its error instead of a brick, rank 0 tells every rank to stop,
   removes the temporary file and prints one line naming the rank and cause.
"""

from __future__ import annotations

import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
from mpi4py import MPI

from cluster.errors import UserError, check_writable
from cluster.service.mpi import (
    receive_large,
    send_large,
    send_object,
)
from cluster.service.mpi_outcome import (
    TAG_ASK,
    RankFailed,
    agree,
    describe_failure,
    root_writes,
    wait_ask,
)
from cluster.service.mpi_prep import main_prep
from cluster.volume.bricksize import describe_bricks, resample_line
from cluster.volume.prepare import check_params, meta_from_stats
from cluster.volume.series import VolumeSeries
from cluster.volume.series_file import SeriesStep, open_prepared_series, write_series
from cluster.volume.series_prep import (
    finish_series,
    grid_volume,
    pooled_range,
    sample_steps,
    step_bricks,
    step_counts,
    step_range,
)
from cluster.volume.seriesreaders import open_series
from cluster.volume.stream import SlabStats, one_pass
from cluster.volume.types import Brick

TAG_PARTS = 51  # rank -> 0: (list of (i, SlabStats) | None, error | None)
TAG_BRICK = 53  # rank -> 0: (Brick | None, step value range | None, error | None)


def _agree(comm: MPI.Comm, compute: Any, merge: Any) -> Any:
    """Each rank's ``compute()`` merged on rank 0; every rank gets the outcome (or stops)."""
    return agree(comm, compute, merge, TAG_PARTS, name_root=False)


def _merged(parts: list[list[tuple[int, SlabStats]]]) -> SlabStats:
    total = SlabStats()
    for _, part in sorted((p for rank_parts in parts for p in rank_parts), key=lambda x: x[0]):
        total.merge(part)
    return total


def _meta(comm: MPI.Comm, series: VolumeSeries, workers: int, brick: Any) -> Any:
    rank, size = comm.Get_rank(), comm.Get_size()
    sample = sample_steps(series.steps)
    mine = [i for i in range(len(sample)) if i % size == rank]
    vrange = None
    if not one_pass(series.dtype):
        vrange = _agree(
            comm,
            lambda: [(i, step_range(series, sample[i])) for i in mine],
            lambda parts: pooled_range(series, _merged(parts)),
        )

    def finish(parts: list[list[tuple[int, SlabStats]]]) -> Any:
        vr, q, scale = finish_series(series, _merged(parts), vrange)
        return meta_from_stats(grid_volume(series), workers, brick, vr, q, scale)

    return _agree(comm, lambda: [(i, step_counts(series, sample, i, vrange)) for i in mine], finish)


def _serve_steps(comm: MPI.Comm, series: VolumeSeries, meta: Any) -> None:
    """A rank other than 0: each of its steps, brick by brick, handed over when asked."""
    rank, size = comm.Get_rank(), comm.Get_size()
    for t in range(rank, series.steps, size):
        try:
            step: SeriesStep | None = step_bricks(series, meta, t)
            error = None
        except Exception as exc:
            step, error = None, f"rank {rank}: {describe_failure(exc)}"
        bricks = iter(step.bricks) if step is not None else iter(())
        for k in range(len(meta.bricks)):
            result: tuple[Any, Any, str | None]
            if error is not None:
                result = (None, None, error)
            else:
                try:
                    assert step is not None
                    result = (next(bricks), step.value_range, None)
                except Exception as exc:
                    result = (
                        None,
                        None,
                        f"rank {rank}: step {t} brick {k}: {describe_failure(exc)}",
                    )
            want = wait_ask(comm)
            if want < 0:
                raise RankFailed("stopped by rank 0", -want)
            send_large(comm, result, 0, TAG_BRICK)
            if result[2] is not None:
                raise RankFailed(result[2])
            del result  # before the next brick is computed
        del step, bricks  # before the next step is read
    final = wait_ask(comm)
    if final < 0:
        raise RankFailed("stopped by rank 0", -final)


def _remote_step(comm: MPI.Comm, owner: int, count: int) -> SeriesStep:
    """Step from rank ``owner``: its first brick (and value range) now, the rest when iterated."""
    send_object(comm, 0, owner, TAG_ASK)
    first, vrange, error = receive_large(comm, owner, TAG_BRICK)
    if error is not None:
        raise UserError(error)

    def bricks() -> Iterator[Brick]:
        brick = first
        for k in range(count):
            if k:
                send_object(comm, k, owner, TAG_ASK)
                brick, _, err = receive_large(comm, owner, TAG_BRICK)
                if err is not None:
                    raise UserError(err)
            yield brick
            del brick

    return SeriesStep(tuple(vrange), bricks())


def prepare_series_parallel(
    series: VolumeSeries,
    output: str | Path,
    workers: int,
    brick: Any,
    *,
    progress: bool = True,
    comm: MPI.Comm | None = None,
) -> Path | None:
    """Prepare ``series`` into ``output`` with every rank of ``comm``; rank 0 returns the path.

    Raises :class:`UserError` on rank 0 (the one line to print) and
    :class:`RankFailed` on the others when any rank fails.
    """
    from tqdm import tqdm

    comm = comm or MPI.COMM_WORLD
    rank, size = comm.Get_rank(), comm.Get_size()
    check_params(workers, brick)

    def writable() -> None:
        if rank == 0:
            check_writable(output)

    _agree(comm, writable, lambda parts: True)
    meta = _meta(comm, series, workers, brick)
    if rank == 0 and progress:
        line = resample_line(meta)
        if line is not None:
            print(line, file=sys.stderr)
    if rank != 0:
        _serve_steps(comm, series, meta)
        return None
    n = len(meta.bricks)
    bar = tqdm(total=series.steps, desc=f"steps ({size} ranks)", disable=not progress)

    def steps() -> Iterator[SeriesStep]:
        for t in range(series.steps):
            yield step_bricks(series, meta, t) if t % size == 0 else _remote_step(comm, t % size, n)
            bar.update()

    times = np.asarray(series.times)
    try:
        return root_writes(
            comm, lambda: write_series(output, meta, times, steps(), sample_steps(series.steps))
        )
    finally:
        bar.close()


def main_prep_any(args: Any) -> int:
    """The ``prep`` command under mpiexec: a series here, one volume in mpi_prep."""
    comm = MPI.COMM_WORLD
    rank = comm.Get_rank()
    found: dict[str, VolumeSeries | None] = {}

    def opened() -> bool:
        found["series"] = open_series(args.input, args.dataset, args.level)
        return found["series"] is not None

    try:
        is_series = _agree(comm, opened, lambda parts: all(parts))
        if not is_series:
            return main_prep(args)
        series = found["series"]
        assert series is not None
        path = prepare_series_parallel(
            series, args.output, args.workers, args.brick, progress=not args.quiet and rank == 0
        )
    except RankFailed as exc:
        return exc.exit_code  # rank 0 prints the cause
    if rank == 0 and not args.quiet:
        with open_prepared_series(str(path)) as ps:
            what = f"{ps.steps} steps, {describe_bricks(ps.meta)}, {comm.Get_size()} ranks"
        print(f"wrote {path} ({what})", file=sys.stderr)
    return 0

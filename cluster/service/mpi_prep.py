"""MPI-parallel preparation: ``mpiexec -n R npr-cluster prep INPUT -o OUT --workers P``.

Every rank opens the input lazily (cluster/volume/stream.py) and reads only
its share:

1. **Statistics.** The z slabs are cut into R contiguous runs, one per rank;
   each rank counts its run (histogram counts, value range, the magnitude
   lattice's |grad| values) and sends it to rank 0, which merges them in rank
   (= z) order, so levels, histogram and magnitude scale equal one process's.
   Rank 0 broadcasts the result (or the first rank's error).
2. **Bricks.** Brick ``i`` is computed by rank ``i % R`` from its own ghosted
   region. Rank 0 is the one writer (the PyPI h5py has no parallel HDF5): it
   writes bricks in index order into a temporary name, asking the owning rank
   for each brick in turn (a rank holds at most one finished brick), and
   renames the file into place only when every brick is written. The file is
   the same as one process writes (docs/format.md, "Parallel preparation").
3. **Failure.** A rank that fails sends its error instead of a result; rank 0
   tells every rank to stop, removes the temporary file and prints one line
   naming the rank and the cause. Every rank exits non-zero.

All waits test and sleep (cluster.service.mpi); the ranks may oversubscribe
the cores. Rank 0's one progress bar counts every rank's bricks.
"""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from mpi4py import MPI

from cluster.errors import UserError, check_writable
from cluster.service.mpi import (
    bcast_command,
    collect_objects,
    receive_large,
    send_large,
    send_object,
)
from cluster.service.mpi_outcome import (
    TAG_ASK,
    RankFailed,
    describe_failure,
    root_writes,
    wait_ask,
)
from cluster.service.mpi_outcome import agree as agree_parts
from cluster.volume.bricksize import BrickSpec, brick_count, report_prepared
from cluster.volume.cache import cache_path, lock, used
from cluster.volume.cachefiles import evict, max_bytes
from cluster.volume.fileformat import is_prepared, write_bricks
from cluster.volume.kdtree import World
from cluster.volume.prepare import check_params, iter_bricks, meta_from_stats
from cluster.volume.readers import partial_kind
from cluster.volume.seriesreaders import load_volume, open_series
from cluster.volume.stream import (
    STREAM_SLAB_TEXELS,
    Report,
    SlabStats,
    check_range,
    chunk_depth,
    count_pass,
    finish_stats,
    guarded,
    one_pass,
    phase_ticks,
    range_pass,
    slab_ranges,
)

TAG_STATS = 41  # rank -> 0: (SlabStats | None, error | None)
TAG_BRICK = 43  # rank -> 0: (Brick | None, error | None)


class PreparationFailed(UserError):
    """Rank 0: the ranks' preparation failed, and every rank knows (the cause is the message)."""


def _share(items: list[Any], rank: int, size: int) -> list[Any]:
    """Contiguous run ``rank`` of ``size`` nearly equal runs of ``items``."""
    n = len(items)
    return items[rank * n // size : (rank + 1) * n // size]


def _statistics(
    comm: MPI.Comm,
    volume: Any,
    workers: int,
    brick: BrickSpec,
    progress: bool,
    report: Report | None,
    split_for: int | None = None,
) -> Any:
    """Every rank's share of the statistics, merged on rank 0; the meta on every rank."""
    from tqdm import tqdm

    rank, size = comm.Get_rank(), comm.Get_size()
    tick = phase_ticks(report)[0] if rank == 0 else None
    sp = volume.spacing_zyx
    world = World(volume.shape_zyx, (float(sp[0]), float(sp[1]), float(sp[2])))
    slabs = slab_ranges(volume.shape_zyx, chunk_depth(volume.data))
    mine = _share(slabs, rank, size)
    single = one_pass(np.dtype(volume.data.dtype))
    total = len(mine) * (1 if single else 2)
    bar = tqdm(
        total=total,
        desc=f"statistics (rank 0's share of {size})",
        disable=not (progress and rank == 0),
        leave=False,
        unit="slab",
    )
    counted = [0]

    def step() -> None:  # rank 0's own share stands for everyone's
        bar.update()
        counted[0] += 1
        if tick is not None:
            tick(counted[0], total)

    def agree(compute: Any, merge: Any) -> Any:
        return agree_parts(comm, compute, merge, TAG_STATS)

    def merged(parts: list[SlabStats]) -> SlabStats:
        total = SlabStats()
        for p in parts:
            total.merge(p)
        return total

    vrange = None
    if not single:

        def ranges(parts: list[SlabStats]) -> tuple[float, float]:
            m = merged(parts)
            check_range(volume, m.lo, m.hi)
            return (m.lo, m.hi)

        vrange = agree(lambda: range_pass(volume, mine, step), ranges)

    def finish(parts: list[SlabStats]) -> Any:
        vr, q, scale = finish_stats(volume, world, merged(parts), vrange)
        return meta_from_stats(volume, workers, brick, vr, q, scale, split_for)

    meta = agree(lambda: count_pass(volume, mine, world, vrange, step), finish)
    bar.close()
    return meta


def owner(i: int, size: int, skip_root: bool) -> int:
    """The rank that computes brick ``i``: ``i % size``, or worker rank ``i + 1``'s share."""
    return 1 + i % (size - 1) if skip_root and size > 1 else i % size


def _serve_bricks(comm: MPI.Comm, volume: Any, meta: Any, skip_root: bool) -> None:
    """A rank other than 0: compute each of its bricks, hand it over when asked."""

    rank, size = comm.Get_rank(), comm.Get_size()
    mine = [i for i in range(len(meta.bricks)) if owner(i, size, skip_root) == rank]
    bricks = iter_bricks(volume, meta, False, mine, STREAM_SLAB_TEXELS)
    for i in mine:
        try:
            result: tuple[Any, str | None] = (next(bricks), None)
        except Exception as exc:
            result = (None, f"rank {rank}: brick {i}: {describe_failure(exc)}")
        want = wait_ask(comm)
        if want < 0:
            raise RankFailed("stopped by rank 0", -want)
        send_large(comm, result, 0, TAG_BRICK)  # no copy of the brick: one in memory
        if result[1] is not None:
            raise RankFailed(result[1])
        del result  # before the next brick is computed: one brick in memory
    final = wait_ask(comm)  # the final word: -(exit status) failed, else done
    if final < 0:
        raise RankFailed("stopped by rank 0", -final)


def _write_bricks(
    comm: MPI.Comm,
    volume: Any,
    meta: Any,
    out: Path,
    progress: bool,
    skip_root: bool,
    report: Report | None = None,
) -> Path:
    """Rank 0: compute its own bricks, fetch the others' in index order, write them all."""
    from tqdm import tqdm

    size = comm.Get_size()
    n = len(meta.bricks)
    own = iter_bricks(
        volume,
        meta,
        False,
        [i for i in range(n) if owner(i, size, skip_root) == 0],
        STREAM_SLAB_TEXELS,
    )
    # Left on screen: the one record that every rank's bricks arrived.
    bar = tqdm(total=n, desc=f"bricks ({size} ranks)", disable=not progress, leave=True)
    tick = phase_ticks(report)[1]

    def every_brick() -> Any:
        for i in range(n):
            rank = owner(i, size, skip_root)
            if rank == 0:
                brick = next(own)
            else:
                send_object(comm, i, rank, TAG_ASK)
                brick, error = receive_large(comm, rank, TAG_BRICK)
                if error is not None:
                    raise UserError(error)
            bar.update()
            if tick is not None:
                tick(i + 1, n)
            yield brick
            del brick  # before the next one arrives: one brick in memory

    try:
        return root_writes(comm, lambda: write_bricks(out, meta, every_brick()))
    finally:
        bar.close()


def prepare_parallel(
    input_arg: str,
    output: str | Path,
    workers: int,
    brick: BrickSpec,
    *,
    dataset: str | None = None,
    level: int | None = None,
    progress: bool = True,
    comm: MPI.Comm | None = None,
    skip_root: bool = False,
    opener: Callable[[], Any] | None = None,
    report: Report | None = None,
    split_for: int | None = None,
) -> Path | None:
    """Prepare ``input_arg`` into ``output`` with every rank of ``comm``; rank 0 returns the path.

    ``workers`` bricks, the k-d tree cut for ``split_for`` workers (default: one each).

    Raises :class:`UserError` on rank 0 (the one line to print) and
    :class:`RankFailed` on the others when any rank fails. ``skip_root``: rank 0
    only writes, brick ``i`` is computed by rank ``1 + i % (R - 1)`` (the service:
    each worker prepares the brick it will render).
    """

    comm = comm or MPI.COMM_WORLD
    rank = comm.Get_rank()
    check_params(workers, brick)
    opened: dict[str, Any] = {}
    try:
        if rank == 0:
            check_writable(output)
        if opener is not None:  # a Volume from elsewhere (tests: storage that fails)
            opened["volume"] = opener()
        else:
            # a time series is refused in one line (prep routes one to mpi_series_prep)
            opened["volume"] = load_volume(input_arg, dataset=dataset, level=level, lazy=True)
        error = None
    except Exception as exc:
        error = f"rank {rank}: {describe_failure(exc)}" if rank else describe_failure(exc)
    # Everyone agrees the input opens (and the output is writable) before any work.
    if rank != 0:
        send_object(comm, (None, error), 0, TAG_STATS)
        verdict = bcast_command(comm, {})
    else:
        got = collect_objects(comm, list(range(1, comm.Get_size())), TAG_STATS)
        errors = [e for e in [error] + [got[r][1] for r in sorted(got)] if e]
        verdict = bcast_command(comm, {"error": errors[0]} if errors else {"ok": True})
    if "error" in verdict:
        if rank == 0:
            raise UserError(verdict["error"])
        raise RankFailed(verdict["error"])

    volume = guarded(opened["volume"])
    meta = _statistics(comm, volume, workers, brick, progress, report, split_for)
    if rank == 0:
        return _write_bricks(comm, volume, meta, Path(output), progress, skip_root, report)
    _serve_bricks(comm, volume, meta, skip_root)
    return None


def prepare_for_service(
    comm: MPI.Comm,
    volume_arg: str,
    workers: int,
    brick: BrickSpec | None,
    dataset: str | None = None,
    report: Report | None = None,
    bricks: int | None = None,
) -> None:
    """Collective, before the service starts: prepare an unprepared input into the cache.

    ``bricks`` (rank 0's; ``serve --bricks``): the k-d leaves, the tree cut for
    ``workers``.

    Rank 0 looks up the cache file (same key as :func:`cluster.volume.resolve`);
    when it is missing, every rank prepares (:func:`prepare_parallel`, workers
    computing their own bricks, rank 0 writing) under the cache's lock, then
    trims the cache to its cap. ``report(fraction, message)`` (rank 0) hears how
    it goes. Built-in volumes and prepared files are left to ``resolve`` (one
    process). ``brick`` is rank 0's (the others take rank 0's and may pass
    None). Raises like :func:`prepare_parallel`, but on rank 0 a failure of
    the ranks' preparation (every rank knows of it and stops) is a
    :class:`PreparationFailed`; any other error on rank 0 came before the
    others were given work, and they wait for the host's next word.
    """

    def prepare(target: str | Path, brick: BrickSpec, leaves: int) -> None:
        # every rank makes the same call; rank 0 writes, the others compute bricks
        prepare_parallel(
            volume_arg,
            target,
            leaves,
            brick,
            dataset=dataset,
            progress=False,
            comm=comm,
            skip_root=True,
            report=report,
            split_for=workers,
        )

    rank = comm.Get_rank()
    if rank != 0:
        plan = bcast_command(comm, {})
        if plan.get("target"):
            prepare(plan["target"], plan["brick"], plan["bricks"])
        return
    target = None
    if brick is None:
        raise ValueError("rank 0 needs the brick request")
    leaves = workers
    try:
        check_params(workers, brick)
        leaves = brick_count(workers, bricks)
        # Inputs read whole stay with resolve (one process), not one copy per rank;
        # so do time series (resolve refuses them with one line).
        if (
            partial_kind(volume_arg)
            and not is_prepared(volume_arg)
            and open_series(volume_arg, dataset) is None
        ):
            if report is not None:
                report(None, f"checking the cache for {volume_arg}")
            target = cache_path(volume_arg, workers, brick, dataset, bricks)
    except UserError:
        target = None  # resolve reports it
    if target is None or used(target, leaves):
        bcast_command(comm, {})
        return
    with contextlib.ExitStack() as held:
        try:
            held.enter_context(lock(target))  # an unwritable cache folder: UserError
            fresh = used(target, leaves)
        except BaseException:
            bcast_command(comm, {})
            raise
        plan = {"target": str(target), "brick": brick, "bricks": leaves}
        bcast_command(comm, {} if fresh else plan)
        if fresh:
            return
        try:
            prepare(target, brick, leaves)
        except Exception as exc:
            raise PreparationFailed(describe_failure(exc)) from exc
    evict(max_bytes(), keep=[target])
    size = comm.Get_size()
    print(f"npr-cluster serve: prepared {target} on {size} ranks", file=sys.stderr, flush=True)


def skip_preparation(comm: MPI.Comm) -> None:
    """Rank 0, failing before :func:`prepare_for_service`: tell the others there is
    nothing to prepare (they go on to wait for the host's set-up, or its error)."""
    bcast_command(comm, {})


def main_prep(args: Any) -> int:
    """The ``prep`` command under mpiexec (any rank count)."""

    rank = MPI.COMM_WORLD.Get_rank()
    progress = not args.quiet and rank == 0
    if progress and not partial_kind(args.input):
        print(f"{args.input}: this format is read whole, by every rank", file=sys.stderr)
    try:
        path = prepare_parallel(
            args.input,
            args.output,
            args.workers,
            args.brick,
            dataset=args.dataset,
            level=args.level,
            progress=progress,
            split_for=args.split_for,
        )
    except RankFailed as exc:
        return exc.exit_code  # rank 0 prints the cause
    if rank == 0 and progress:
        report_prepared(str(path), f", {MPI.COMM_WORLD.Get_size()} ranks")
    return 0

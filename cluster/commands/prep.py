"""``npr-cluster prep INPUT -o OUT.h5 --workers P [--bricks L] [--brick 256|native|auto]
[--dataset NAME]``."""

from __future__ import annotations

import argparse
import os
import sys

from cluster.errors import UserError, check_writable
from cluster.volume.bricksize import (
    DEFAULT_MEMORY,
    BrickSpec,
    brick_count,
    brick_size,
    describe_bricks,
    report_prepared,
    report_written,
    requested,
    split_texels,
)
from cluster.volume.prepare import check_params
from cluster.volume.pyramid import check_levels
from cluster.volume.readers import reads_partially
from cluster.volume.series_file import open_prepared_series
from cluster.volume.series_prep import prepare_series
from cluster.volume.seriesreaders import load_volume, open_series
from cluster.volume.stream import prepare_file

NAME = "prep"
HELP = "prepare a volume (HDF5, NRRD, raw+JSON, NIfTI, TIFF, zarr, DICOM, builtin) into bricks"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("input", metavar="INPUT", help="volume file or builtin:phantom[@N]")
    parser.add_argument("-o", "--output", required=True, metavar="OUT.h5", help="prepared file")
    parser.add_argument(
        "--workers", type=int, required=True, metavar="P", help="workers to serve it (>= 1)"
    )
    parser.add_argument(
        "--bricks",
        type=int,
        default=None,
        metavar="L",
        help="k-d leaves (default: P; L >= P): serve then gives each worker the bricks of "
        "one subtree (docs/compositing.md#bricks-per-worker)",
    )
    add_brick_arguments(parser)
    add_source_arguments(parser)
    parser.add_argument(
        "--curvature",
        action="store_true",
        help="also store per-texel curvatures (3 bytes a texel), which silhouette.thickness "
        "needs (docs/contract.md#curvature-contours); one process, not under mpiexec",
    )
    parser.add_argument(
        "--levels",
        type=int,
        default=0,
        metavar="N",
        help="also store N coarser levels of every brick (1/2, 1/4, ... per axis, about +1/7 "
        "of the bytes; the shortest side stays >= 8 voxels) for serve --draft-levels "
        "(docs/format.md#level-of-detail-pyramid; default 0: none); one process, not under "
        "mpiexec",
    )
    parser.add_argument("--quiet", action="store_true", help="no progress bars")


def add_brick_arguments(parser: argparse.ArgumentParser, note: str = "") -> None:
    """``--brick`` and ``--memory-per-worker`` (prep, serve, launch, render); ``note``
    ends ``--brick``'s help."""
    parser.add_argument(
        "--brick",
        default="256",
        metavar="B|native|auto",
        help="texels per axis of every brick (default 256, ghosts included); native: each "
        "brick at the input's own resolution; auto: native where it fits --memory-per-worker, "
        "else the finest resampling that does" + note,
    )
    parser.add_argument(
        "--memory-per-worker",
        default=DEFAULT_MEMORY,
        metavar="SIZE",
        help=f"a worker's memory for its brick, 7 bytes a texel (e.g. 512M; default "
        f"{DEFAULT_MEMORY}): sizes --brick auto, refuses a larger --brick N or native",
    )


def brick_request(args: argparse.Namespace) -> BrickSpec:
    """``--brick`` with ``--memory-per-worker``, checked: ``N`` as a plain int; UserError."""
    return requested(brick_size(args.brick, args.memory_per_worker))


def add_source_arguments(parser: argparse.ArgumentParser) -> None:
    """``--dataset`` and ``--level``: which array of an input file to read (prep and info)."""
    parser.add_argument(
        "--dataset", default=None, metavar="NAME", help="HDF5 dataset or zarr array name"
    )
    parser.add_argument(
        "--level",
        type=int,
        default=None,
        metavar="L",
        help="OME-Zarr multiscale level (0 = finest; default: the finest that fits in memory)",
    )


def refuse_series(args: argparse.Namespace) -> None:
    """``--bricks`` above ``--workers`` is for a 3-D volume (UserError for a time series)."""
    if open_series(args.input, args.dataset, args.level) is not None:
        raise UserError(
            f"--bricks {args.workers} with --workers {args.split_for}: a time series is "
            "served with one brick per worker (leave --bricks out)"
        )


def under_mpiexec() -> bool:
    """True when started by mpiexec with more than one rank (MPICH / Open MPI variables)."""
    for name in ("PMI_SIZE", "OMPI_COMM_WORLD_SIZE", "PMIX_SIZE"):
        value = os.environ.get(name, "")
        if value.isdigit() and int(value) > 1:
            return True
    return False


def run(args: argparse.Namespace) -> int:
    args.brick = brick_size(args.brick, args.memory_per_worker)
    check_params(args.workers, args.brick)
    # Several bricks per worker: B leaves, the tree cut for P workers (kdtree.kd_split).
    args.split_for, args.workers = args.workers, brick_count(args.workers, args.bricks)
    if args.workers > args.split_for:
        refuse_series(args)
    one_process = [
        opt for opt, on in (("--curvature", args.curvature), ("--levels", args.levels)) if on
    ]
    if one_process and (under_mpiexec() or open_series(args.input, args.dataset, args.level)):
        raise UserError(
            f"{one_process[0]} prepares a 3-D volume in one process (no mpiexec, no series)"
        )
    if under_mpiexec():
        # deferred: cluster.service.mpi_prep imports mpi4py, which initialises
        # MPI; only a prep started under mpiexec may do that.
        from cluster.service.mpi_series_prep import main_prep_any

        return main_prep_any(args)
    check_writable(args.output)
    progress = not args.quiet
    series = open_series(args.input, args.dataset, args.level)
    if series is not None:
        split_texels(args.brick, series.shape_zyx, series.spacing_zyx, args.workers)  # fits?
        path = prepare_series(series, args.output, args.workers, args.brick, progress)
        if progress:
            report_series(str(path))
        return 0
    volume = load_volume(
        args.input, dataset=args.dataset, progress=progress, level=args.level, lazy=True
    )
    if progress and not reads_partially(volume):
        print(f"{args.input}: this format is read whole (no partial reads)", file=sys.stderr)
    split_texels(  # fits?
        args.brick, volume.shape_zyx, volume.spacing_zyx, args.workers, args.split_for
    )
    check_levels(args.levels, volume.shape_zyx)  # above the floor? (before anything is written)
    path = prepare_file(
        volume,
        args.output,
        args.workers,
        args.brick,
        progress,
        split_for=args.split_for,
        curvature=args.curvature,
        levels=args.levels,
    )
    if progress:
        report_prepared(str(path))
    return 0


def report_series(path: str) -> None:
    """Prep's last lines for a series (stderr): the resampling, then what was written."""
    with open_prepared_series(path) as ps:
        meta, steps = ps.meta, ps.steps
    report_written(path, meta, f"{steps} steps, {describe_bricks(meta)}")

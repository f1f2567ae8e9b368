"""``npr-cluster prep INPUT -o OUT.h5 --workers P [--brick 256] [--dataset NAME]``."""

from __future__ import annotations

import argparse
import os
import sys

from cluster.errors import check_writable
from cluster.volume.prepare import check_params
from cluster.volume.readers import reads_partially
from cluster.volume.seriesreaders import load_volume
from cluster.volume.stream import prepare_file

NAME = "prep"
HELP = "prepare a volume (HDF5, NRRD, raw+JSON, NIfTI, TIFF, zarr, DICOM, builtin) into bricks"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("input", metavar="INPUT", help="volume file or builtin:phantom[@N]")
    parser.add_argument("-o", "--output", required=True, metavar="OUT.h5", help="prepared file")
    parser.add_argument("--workers", type=int, required=True, metavar="P", help="bricks (>= 1)")
    parser.add_argument("--brick", type=int, default=256, metavar="B", help="texels per axis")
    add_source_arguments(parser)
    parser.add_argument("--quiet", action="store_true", help="no progress bars")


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


def under_mpiexec() -> bool:
    """True when started by mpiexec with more than one rank (MPICH / Open MPI variables)."""
    for name in ("PMI_SIZE", "OMPI_COMM_WORLD_SIZE", "PMIX_SIZE"):
        value = os.environ.get(name, "")
        if value.isdigit() and int(value) > 1:
            return True
    return False


def run(args: argparse.Namespace) -> int:
    check_params(args.workers, args.brick)
    if under_mpiexec():
        # deferred: cluster.service.mpi_prep imports mpi4py, which initialises
        # MPI; only a prep started under mpiexec may do that.
        from cluster.service.mpi_prep import main_prep

        return main_prep(args)
    check_writable(args.output)
    progress = not args.quiet
    volume = load_volume(
        args.input, dataset=args.dataset, progress=progress, level=args.level, lazy=True
    )
    if progress and not reads_partially(volume):
        print(f"{args.input}: this format is read whole (no partial reads)", file=sys.stderr)
    path = prepare_file(volume, args.output, args.workers, args.brick, progress)
    if progress:
        print(f"wrote {path} ({args.workers} bricks of {args.brick}^3)", file=sys.stderr)
    return 0

"""Out-of-core preparation: whole-volume statistics by slabs, bricks by their own regions.

The volume's ``data`` may be anything sliceable (an h5py dataset, a zarr
array, a memory map): it is read one z-slab at a time for the statistics and
one brick's ghosted region (one slab of texel rows) at a time for the bricks,
so the peak memory is set by a slab and a brick, not by the volume.

The output equals :func:`cluster.volume.prepare.prepare` bit for bit: the
fine histogram is a sum of per-slab counts (integers, exact in any order);
the value range a min / max; the magnitude scale a percentile of exactly the
same lattice of float32 |grad| values. The statistics split into
:class:`SlabStats` per z-range, so ranks of an MPI job (cluster/service/
mpi_prep.py) compute their share and merge them.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from cluster.errors import UserError, check_writable

from .bricksize import BrickSpec
from .fileformat import write_bricks
from .kdtree import World
from .prepare import (
    check_params,
    iter_bricks,
    magnitude_lattice,
    meta_from_stats,
    quantiser_counts,
    scale_from_magnitudes,
)
from .pyramid import check_levels
from .quantize import FINE_BINS
from .types import Volume, VolumeMeta

#: ``tick(done, total)``: one more unit of a phase's work is done.
Tick = Callable[[int, int], None]
#: ``report(fraction, message)``: how far a whole preparation has come, in [0, 1]
#: (None: a step whose share is not known, such as reading the input).
Report = Callable[[float | None, str], None]

#: Voxels per statistics slab (whole z planes; at least one plane).
SLAB_VOXELS = 1 << 24
#: A volume is cut into at least this many slabs (where it has the planes), so
#: that every rank of a parallel prep has a share of the statistics.
MIN_SLABS = 16
#: Voxels per bincount call (np.bincount copies its input to int64).
COUNT_VOXELS = 1 << 22
#: Texels per brick slab out of core: half the in-memory slab, since a slab's
#: float32 temporaries (its voxel region, the direction lookup) set the peak.
STREAM_SLAB_TEXELS = 1 << 19


def one_pass(dtype: np.dtype) -> bool:
    """Integers of at most 2 bytes: count every value once, the range follows from the counts."""
    return dtype.kind in "iu" and dtype.itemsize <= 2


def slab_ranges(shape: Sequence[int], chunk_z: int | None = None) -> list[tuple[int, int]]:
    """z ranges of the statistics slabs (multiples of the storage chunk's depth when given)."""
    nz, plane = int(shape[0]), int(shape[1]) * int(shape[2])
    planes = max(1, min(SLAB_VOXELS // max(1, plane), -(-nz // MIN_SLABS)))
    if chunk_z and chunk_z <= planes:
        planes -= planes % chunk_z
    return [(z0, min(nz, z0 + planes)) for z0 in range(0, nz, planes)]


def chunk_depth(data: Any) -> int | None:
    """The z depth of the input's storage chunks (HDF5, zarr), None when contiguous."""
    chunks = getattr(data, "chunks", None)
    if isinstance(chunks, tuple) and chunks and isinstance(chunks[0], int):
        return int(chunks[0])
    return None


def _read(data: Any, z0: int, z1: int, where: str) -> np.ndarray:
    return np.asarray(Guarded(data, where)[z0:z1])


class Guarded:
    """Slices of an on-disk array; a failed read is a UserError naming the region and file."""

    def __init__(self, data: Any, where: str) -> None:
        self.data, self.where = data, where
        self.shape, self.dtype, self.ndim = tuple(data.shape), np.dtype(data.dtype), data.ndim
        self.chunks = getattr(data, "chunks", None)

    def __getitem__(self, key: Any) -> np.ndarray:
        try:
            return np.asarray(self.data[key])
        except (OSError, ValueError, RuntimeError, KeyError) as exc:
            region = ", ".join(
                f"{k.start or 0}..{(k.stop or n) - 1}" if isinstance(k, slice) else str(k)
                for k, n in zip(key if isinstance(key, tuple) else (key,), self.shape, strict=False)
            )
            raise UserError(
                f"cannot read region (z, y, x) [{region}] of '{self.where}': {exc}"
            ) from None


def guarded(volume: Volume) -> Volume:
    """``volume`` whose reads fail as one-line UserErrors (in-memory data is left as is)."""
    if isinstance(volume.data, np.ndarray) and not isinstance(volume.data, np.memmap):
        return volume
    data: Any = Guarded(volume.data, volume.source)  # sliced like an array
    return Volume(data, volume.spacing_zyx, volume.name, volume.source, volume.dataset)


@dataclass
class SlabStats:
    """Statistics of one z range: mergeable (counts add, ranges min/max, magnitudes concatenate)."""

    lo: float = np.inf
    hi: float = -np.inf
    counts: np.ndarray | None = None  # one-pass: every dtype value; else the fine histogram
    mags: list[np.ndarray] = field(default_factory=list)

    def merge(self, other: SlabStats) -> None:
        """Add ``other``, which covers the z range right after this one."""
        self.lo, self.hi = min(self.lo, other.lo), max(self.hi, other.hi)
        if other.counts is not None:
            self.counts = other.counts if self.counts is None else self.counts + other.counts
        self.mags.extend(other.mags)


def _dtype_counts(part: np.ndarray) -> np.ndarray:
    info = np.iinfo(part.dtype)
    n = int(info.max) - int(info.min) + 1
    counts = np.zeros(n, dtype=np.int64)
    flat = part.reshape(-1)
    for i in range(0, flat.size, COUNT_VOXELS):
        piece = flat[i : i + COUNT_VOXELS]
        if info.min != 0:
            piece = piece.astype(np.int64) - int(info.min)
        counts += np.bincount(piece, minlength=n)
    return counts


def _fine_counts(part: np.ndarray, vrange: tuple[float, float]) -> np.ndarray:
    """The slab's share of :func:`cluster.volume.quantize.fine_histogram` (same bins)."""
    lo, hi = vrange
    flat = part.reshape(-1)
    if np.issubdtype(part.dtype, np.integer) and hi - lo + 1 <= FINE_BINS:
        n = int(hi - lo) + 1
        counts = np.zeros(n, dtype=np.int64)
        for i in range(0, flat.size, COUNT_VOXELS):
            piece = flat[i : i + COUNT_VOXELS]
            if lo != 0:
                piece = piece.astype(np.int64) - int(lo)
            counts += np.bincount(piece, minlength=n)
        return counts
    top = hi if hi > lo else lo + 1.0
    counts = np.zeros(FINE_BINS, dtype=np.int64)
    for i in range(0, flat.size, COUNT_VOXELS):
        piece = np.asarray(flat[i : i + COUNT_VOXELS], dtype=np.float64)
        counts += np.histogram(piece, bins=FINE_BINS, range=(lo, top))[0]
    return counts


class Lattice:
    """The magnitude-scale lattice of :func:`cluster.volume.prepare.magnitude_scale`."""

    def __init__(self, shape: Sequence[int], spacing_zyx: Sequence[float]) -> None:
        self.shape = tuple(int(n) for n in shape)
        self.sel, self.nbr = magnitude_lattice(self.shape)
        self.spacing = spacing_zyx

    def values(self, slab: np.ndarray, r0: int, c0: int, c1: int) -> np.ndarray | None:
        """|grad| at lattice points with z in ``[c0, c1)``; ``slab`` holds z ``r0..``.

        The same float32 expressions as the in-memory version, so the same values.
        """
        keep = (self.sel[0] >= c0) & (self.sel[0] < c1)
        if not keep.any():
            return None
        zc = self.sel[0][keep] - r0
        zm, zp = self.nbr[0][0][keep] - r0, self.nbr[0][1][keep] - r0
        s1, s2 = self.sel[1], self.sel[2]
        n1, n2 = self.nbr[1], self.nbr[2]
        sp = self.spacing
        rows = np.asarray(slab[zc], dtype=np.float32)
        yx = np.ix_(s1, s2)
        gz = (
            np.asarray(slab[zp], np.float32)[:, yx[0], yx[1]]
            - np.asarray(slab[zm], np.float32)[:, yx[0], yx[1]]
        ) / (2 * sp[0])
        gy = (rows[:, n1[1][:, None], s2[None, :]] - rows[:, n1[0][:, None], s2[None, :]]) / (
            2 * sp[1]
        )
        gx = (rows[:, s1[:, None], n2[1][None, :]] - rows[:, s1[:, None], n2[0][None, :]]) / (
            2 * sp[2]
        )
        return np.asarray(np.sqrt(gx * gx + gy * gy + gz * gz).ravel())


def range_pass(
    volume: Volume, slabs: Sequence[tuple[int, int]], tick: Callable[[], None]
) -> SlabStats:
    """Pass 1 (all but small integers): min and max of the given slabs."""
    out = SlabStats()
    for z0, z1 in slabs:
        part = _read(volume.data, z0, z1, volume.source)
        lo, hi = float(part.min()), float(part.max())
        check_range(volume, lo, hi)  # per slab: NaN does not survive Python's min()
        out.merge(SlabStats(lo, hi))
        tick()
    return out


def count_pass(
    volume: Volume,
    slabs: Sequence[tuple[int, int]],
    world: World,
    vrange: tuple[float, float] | None,
    tick: Callable[[], None],
) -> SlabStats:
    """Histogram counts and lattice magnitudes of the given slabs (one read of each).

    ``vrange`` None: one-pass counting of every dtype value (the range comes later).
    """
    lattice = Lattice(volume.shape_zyx, world.spacing_zyx)
    nz = volume.shape_zyx[0]
    out = SlabStats()
    for z0, z1 in slabs:
        r0, r1 = max(0, z0 - 1), min(nz, z1 + 1)  # neighbours for the z differences
        slab = _read(volume.data, r0, r1, volume.source)
        core = slab[z0 - r0 : z0 - r0 + (z1 - z0)]
        part = SlabStats()
        if vrange is None:
            part.lo, part.hi = float(core.min()), float(core.max())
            part.counts = _dtype_counts(core)
        else:
            part.counts = _fine_counts(core, vrange)
        m = lattice.values(slab, r0, z0, z1)
        if m is not None:
            part.mags.append(m)
        out.merge(part)
        tick()
    return out


def finish_stats(
    volume: Volume, world: World, merged: SlabStats, vrange: tuple[float, float] | None = None
) -> tuple[tuple[float, float], dict[str, Any], float]:
    """Value range, quantiser and magnitude scale from the merged statistics of every slab."""
    dtype = np.dtype(volume.data.dtype)
    assert merged.counts is not None
    if vrange is None:  # one-pass counts over the whole dtype
        offset = int(np.iinfo(dtype).min)
        nz = np.flatnonzero(merged.counts)
        lo, hi = int(nz[0]) + offset, int(nz[-1]) + offset
        vrange = (float(lo), float(hi))
        counts = merged.counts[lo - offset : hi - offset + 1]
        edges = np.arange(len(counts) + 1, dtype=np.float64) + (lo - 0.5)
    else:
        counts = merged.counts
        if np.issubdtype(dtype, np.integer) and vrange[1] - vrange[0] + 1 <= FINE_BINS:
            edges = np.arange(len(counts) + 1, dtype=np.float64) + (vrange[0] - 0.5)
        else:
            top = vrange[1] if vrange[1] > vrange[0] else vrange[0] + 1.0
            edges = np.linspace(vrange[0], top, FINE_BINS + 1)
    q = quantiser_counts(counts, edges, dtype, vrange)
    scale = scale_from_magnitudes(np.concatenate(merged.mags))
    return vrange, q, scale


def check_range(volume: Volume, lo: float, hi: float) -> None:
    if not (np.isfinite(lo) and np.isfinite(hi)):
        raise UserError(f"'{volume.source}': float data contains NaN or Inf")


def stream_meta(
    volume: Volume,
    workers: int,
    brick: BrickSpec,
    progress: bool = False,
    tick: Tick | None = None,
    split_for: int | None = None,
) -> VolumeMeta:
    """:func:`cluster.volume.prepare.build_meta`, reading one slab at a time.

    ``tick(done, total)`` after each slab read; ``split_for``: meta_from_stats'.
    """
    from tqdm import tqdm

    check_params(workers, brick)
    world = World(volume.shape_zyx, tuple(float(s) for s in volume.spacing_zyx))  # type: ignore[arg-type]
    slabs = slab_ranges(volume.shape_zyx, chunk_depth(volume.data))
    single = one_pass(np.dtype(volume.data.dtype))
    bar = tqdm(
        total=len(slabs) * (1 if single else 2),
        desc="statistics",
        disable=not progress,
        leave=False,
        unit="slab",
    )
    total = len(slabs) * (1 if single else 2)
    done = [0]

    def step() -> None:
        bar.update()
        done[0] += 1
        if tick is not None:
            tick(done[0], total)

    vrange = None
    if not single:
        r = range_pass(volume, slabs, step)
        check_range(volume, r.lo, r.hi)
        vrange = (r.lo, r.hi)
    merged = count_pass(volume, slabs, world, vrange, step)
    bar.close()
    vrange, q, scale = finish_stats(volume, world, merged, vrange)
    return meta_from_stats(volume, workers, brick, vrange, q, scale, split_for)


#: Share of a preparation's progress given to the statistics (the bricks get the rest).
STATS_SHARE = 0.3


def phase_ticks(report: Report | None) -> tuple[Tick | None, Tick | None]:
    """``report(fraction, message)`` as the statistics' and the bricks' ``tick(done, total)``."""
    if report is None:
        return None, None

    def stats(done: int, total: int) -> None:
        report(STATS_SHARE * done / max(1, total), "preparing the volume: statistics")

    def bricks(done: int, total: int) -> None:
        frac = STATS_SHARE + (1 - STATS_SHARE) * done / max(1, total)
        report(frac, "preparing the volume: bricks")

    return stats, bricks


def prepare_stream(
    volume: Volume,
    path: str | Path,
    workers: int,
    brick: BrickSpec = 256,
    progress: bool = True,
    report: Report | None = None,
    split_for: int | None = None,
    curvature: bool = False,
    levels: int = 0,
) -> Path:
    """Prepare ``volume`` into ``path`` out of core (same bytes as the in-memory prep).

    ``report(fraction, message)`` hears the progress (statistics, then bricks);
    ``workers`` bricks, the k-d tree cut for ``split_for`` workers (default:
    one brick each); ``levels`` coarser levels per brick (cluster.volume.pyramid).
    """
    check_writable(path)
    pyramid = check_levels(levels, volume.shape_zyx)
    volume = guarded(volume)
    stats_tick, bricks_tick = phase_ticks(report)
    meta = stream_meta(volume, workers, brick, progress, stats_tick, split_for)
    meta.curvature = bool(curvature)  # (cluster.volume.curvature)
    meta.pyramid = pyramid
    bricks = iter_bricks(volume, meta, progress, slab_texels=STREAM_SLAB_TEXELS, tick=bricks_tick)
    return write_bricks(path, meta, bricks)


def prepare_file(
    volume: Volume,
    path: str | Path,
    workers: int,
    brick: BrickSpec = 256,
    progress: bool = True,
    report: Report | None = None,
    split_for: int | None = None,
    curvature: bool = False,
    levels: int = 0,
) -> Path:
    """Prepare ``volume`` straight into ``path``, holding one brick in memory at a time.

    Out of core when ``volume.data`` is on disk (``load(..., lazy=True)``): see
    :func:`prepare_stream` (the same bytes either way).
    """
    return prepare_stream(
        volume, path, workers, brick, progress, report, split_for, curvature, levels
    )

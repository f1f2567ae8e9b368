"""The prepared time-series file (layout in docs/format.md): atomic writing, lazy reading.

One HDF5 file for T steps of one grid: the root attributes and ``meta/``
arrays of a 3-D prepared file (one k-d split, one brick geometry, one
quantiser, magnitude scale and codebook for every step), ``kind = "series"``
and ``format_version = 2``, the steps' times, and per brick 4-D datasets
``(T, B, B, B)`` chunked one step at a time, so step ``t`` of brick ``k`` is
read alone. A reader of the 3-D layout refuses the file (its version), and
:func:`cluster.volume.open_prepared` names it a series.
"""

from __future__ import annotations

import zlib
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import h5py
import hdf5plugin  # registers the Blosc filter with HDF5 (reading and writing)
import numpy as np

from cluster.errors import UserError

from .fileformat import (
    _BRICK_VOLUMES,
    SERIES_FORMAT_VERSION,
    SERIES_KIND,
    PreparedFile,
    _write_meta,
    held_hdf5,
)
from .joint import DATASET as JOINT_DATASET
from .joint import counted, zero_counts
from .series import step_index
from .types import Brick, VolumeMeta

#: Per-step brick texels: the filter and the texel rows per chunk (one step per
#: chunk); chosen by measurement (docs/format.md, "Prepared time series").
BLOSC_LZ4 = "blosc-lz4"
SERIES_COMPRESSION: str | None = BLOSC_LZ4
SERIES_COMPRESSION_LEVEL: int | None = 5
SERIES_CHUNK_ROWS = 32
_BLOCKS = ("block_min", "block_max")
_GEOMETRY = ("origin_xyz", "step_xyz", "lo_xyz", "hi_xyz")


@dataclass
class SeriesStep:
    """One step as the writer takes it: its value range and its bricks (consumed in turn)."""

    value_range: tuple[float, float]
    bricks: Iterable[Brick]


@dataclass
class Layout:
    """How per-step texels are stored: an h5py filter name (or None) and texel rows per chunk."""

    compression: str | None = SERIES_COMPRESSION
    chunk_rows: int = SERIES_CHUNK_ROWS
    level: int | None = SERIES_COMPRESSION_LEVEL  # gzip's and Blosc's level

    def filter_options(self) -> dict[str, Any]:
        """The ``create_dataset`` keywords of this compression."""
        if self.compression == BLOSC_LZ4:  # Blosc's LZ4, no shuffle (bytes: nothing to shuffle)
            level = 5 if self.level is None else self.level
            blosc = hdf5plugin.Blosc(cname="lz4", clevel=level, shuffle=hdf5plugin.Blosc.NOSHUFFLE)
            return dict(blosc)
        opts: dict[str, Any] = {"compression": self.compression}
        if self.compression == "gzip" and self.level is not None:
            opts["compression_opts"] = self.level
        return opts


def _create(fh: Any, brick: Brick, steps: int, layout: Layout) -> None:
    group = fh.create_group(f"bricks/{brick.index}")
    for key in _BRICK_VOLUMES:
        shape = getattr(brick, key).shape
        chunks = (1, min(shape[0], layout.chunk_rows), *shape[1:])
        opts = layout.filter_options()
        group.create_dataset(key, (steps, *shape), np.uint8, chunks=chunks, **opts)
    for key in _BLOCKS:
        shape = getattr(brick, key).shape
        group.create_dataset(key, (steps, *shape), np.uint8, chunks=(1, *shape))
    for key in _GEOMETRY:
        group.attrs[key] = np.asarray(getattr(brick, key), dtype=np.float64)


def _put(fh: Any, t: int, brick: Brick) -> None:
    group = fh[f"bricks/{brick.index}"]
    for key in _GEOMETRY:
        if not np.array_equal(group.attrs[key], np.asarray(getattr(brick, key), np.float64)):
            raise RuntimeError(f"brick {brick.index} of step {t}: {key} differs from step 0")
    for key in (*_BRICK_VOLUMES, *_BLOCKS):
        group[key][t] = getattr(brick, key)


def write_series(
    path: str | Path,
    meta: VolumeMeta,
    times: np.ndarray | Sequence[float],
    steps: Iterable[SeriesStep],
    sample: Sequence[int],
    layout: Layout | None = None,
) -> Path:
    """Write a prepared series atomically to ``path``, one step (one brick) at a time.

    ``steps`` yields each step in order; ``sample`` names the steps the shared
    tables were estimated from. As :func:`cluster.volume.fileformat.write_bricks`:
    a temporary name renamed into place when complete, a refused write is
    :class:`WriteFailed`, any other failure leaves nothing behind ``path``.
    """
    layout = layout or Layout()
    path = Path(path)
    count = len(times)
    with held_hdf5(path) as (fh, target):
        _write_meta(fh, meta)
        fh.attrs["format_version"] = SERIES_FORMAT_VERSION
        fh.attrs["kind"] = SERIES_KIND
        fh.attrs["steps"] = count
        fh.attrs["compression"] = layout.compression or "none"
        series = fh.create_group("series")
        series.create_dataset("times", data=np.asarray(times, np.float64))
        series.create_dataset("sample_steps", data=np.asarray(sample, np.int64))
        ranges = series.create_dataset("value_range", (count, 2), np.float64)
        target.check()
        done = 0
        joint = zero_counts()  # over every step
        for t, step in enumerate(steps):
            if t >= count:
                raise RuntimeError(f"more steps than the {count} times given")
            ranges[t] = step.value_range
            written = 0
            for brick in counted(step.bricks, joint):
                if t == 0:
                    _create(fh, brick, count, layout)
                _put(fh, t, brick)
                del brick  # before the next one is computed
                target.check()
                written += 1
            if written != len(meta.bricks):
                raise RuntimeError(
                    f"step {t}: wrote {written} bricks, meta lists {len(meta.bricks)}"
                )
            done += 1
        if done != count:
            raise RuntimeError(f"wrote {done} steps, {count} times given")
        fh["meta"].create_dataset(JOINT_DATASET, data=joint, compression="lzf")
        target.check()
    return path


def read_step(dset: Any, t: int) -> np.ndarray:
    """Step ``t`` of a ``(steps, ...)`` uint8 dataset, as ``dset[t]`` gives.

    Chunks of one step that are stored plain or with gzip alone are read raw
    and inflated with zlib, which lets other threads run meanwhile (HDF5's own
    filter pipeline holds Python's lock throughout): a worker prefetching
    the next step in a thread keeps rendering the current one. Any other
    layout reads through HDF5.
    """
    chunks = dset.chunks
    plist = dset.id.get_create_plist()
    filters = [plist.get_filter(i)[0] for i in range(plist.get_nfilters())]
    gzip = filters == [h5py.h5z.FILTER_DEFLATE]
    shape = dset.shape[1:]
    whole_rows = chunks is not None and chunks[0] == 1 and tuple(chunks[2:]) == shape[1:]
    if not whole_rows or not (gzip or not filters):
        return np.asarray(dset[t])
    out = np.empty(shape, dset.dtype)
    rows = chunks[1]
    per_chunk = int(np.prod(chunks[1:])) * dset.dtype.itemsize
    for r0 in range(0, shape[0], rows):
        offset = (t, r0) + (0,) * (len(shape) - 1)
        mask, raw = dset.id.read_direct_chunk(offset)
        if mask != 0:  # a filter was skipped for this chunk: let HDF5 read it
            return np.asarray(dset[t])
        data = zlib.decompress(raw) if gzip else raw
        if len(data) != per_chunk:
            raise OSError(f"chunk at {offset} holds {len(data)} bytes, expected {per_chunk}")
        block = np.frombuffer(data, dset.dtype).reshape(chunks[1:])
        r1 = min(r0 + rows, shape[0])
        out[r0:r1] = block[: r1 - r0]
    return out


class _SeriesHead(PreparedFile):
    """The shared meta of a series file (the 3-D reader's checks, for the series layout)."""

    KIND = SERIES_KIND
    VERSION = SERIES_FORMAT_VERSION


class PreparedSeries:
    """A prepared series opened lazily: ``.meta`` (shared by every step), ``.times``,
    ``.steps`` on open; voxels only via ``.brick(k, t)``."""

    def __init__(self, path: str | Path) -> None:
        self._head = _SeriesHead(path)
        self.path, self.meta = self._head.path, self._head.meta
        fh = self._head._fh
        try:
            self.times: np.ndarray = fh["series/times"][()]
            self.sample_steps: np.ndarray = fh["series/sample_steps"][()]
            self.step_value_range: np.ndarray = fh["series/value_range"][()]
        except (OSError, KeyError, ValueError, TypeError) as exc:
            self.close()
            raise UserError(f"prepared series '{self.path}' is damaged: {exc}") from None
        self.steps = len(self.times)

    def __len__(self) -> int:
        return self.steps

    def check_step(self, t: int) -> int:
        """``t`` as a step index; UserError when it is not one of the series'."""
        return step_index(t, self.steps, self.path)

    def brick(self, k: int, t: int) -> Brick:
        """Read brick ``k`` of step ``t`` only (a :class:`Brick` as a 3-D file gives)."""
        t = self.check_step(t)
        if not 0 <= k < self.meta.workers:
            raise UserError(f"brick index must be in [0, {self.meta.workers - 1}], got {k}")
        try:
            g = self._head._fh[f"bricks/{k}"]
            return Brick(
                index=int(k),
                scalar=read_step(g["scalar"], t),
                direction=read_step(g["direction"], t),
                magnitude=read_step(g["magnitude"], t),
                origin_xyz=np.asarray(g.attrs["origin_xyz"]),
                step_xyz=np.asarray(g.attrs["step_xyz"]),
                lo_xyz=np.asarray(g.attrs["lo_xyz"]),
                hi_xyz=np.asarray(g.attrs["hi_xyz"]),
                block_min=read_step(g["block_min"], t),
                block_max=read_step(g["block_max"], t),
            )
        except (OSError, KeyError, ValueError, TypeError, zlib.error) as exc:
            raise UserError(
                f"prepared series '{self.path}' is damaged: cannot read brick {k} "
                f"of step {t}: {exc}"
            ) from None

    def bricks(self, t: int) -> Iterator[Brick]:
        """Every brick of step ``t``, in index order."""
        for k in range(self.meta.workers):
            yield self.brick(k, t)

    def close(self) -> None:
        """Close the file (idempotent)."""
        self._head.close()

    def __enter__(self) -> PreparedSeries:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def open_prepared_series(path: str | Path) -> PreparedSeries:
    """Open a prepared series: meta and times now, voxels only through ``.brick(k, t)``."""
    return PreparedSeries(path)


def is_prepared_series(path: str | Path) -> bool:
    """True when ``path`` is a prepared file of the series layout (root ``kind = "series"``)."""
    import h5py

    try:
        with h5py.File(path, "r") as fh:
            return bool(fh.attrs.get("kind") == SERIES_KIND)
    except OSError:
        return False

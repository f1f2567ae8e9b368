"""Small generated volumes and checks on prepared files, for the prep tests."""

from __future__ import annotations

import json

import h5py
import numpy as np

from cluster.volume.fileformat import open_prepared
from cluster.volume.kdtree import kd_split

META_ARRAYS = (
    "levels",
    "thresholds",
    "histogram",
    "histogram_edges",
    "index_histogram",
    "histogram2d",
)
META_VALUES = ("value_range", "magnitude_scale", "mse_lloyd_max", "mse_uniform", "tree", "bricks")
BRICK_FIELDS = ("scalar", "direction", "magnitude", "block_min", "block_max")
BRICK_GEOMETRY = ("origin_xyz", "step_xyz", "lo_xyz", "hi_xyz")


def volume(shape, dtype, seed=0):
    """Smooth blobs plus noise: a spread histogram and real gradients."""
    rng = np.random.default_rng(seed)
    z, y, x = np.meshgrid(*[np.linspace(-1, 1, n) for n in shape], indexing="ij")
    field = np.exp(-4 * (x * x + 2 * y * y + 3 * (z - 0.2) ** 2)) + 0.05 * rng.normal(size=shape)
    if np.dtype(dtype).kind == "f":
        return (field * 7.5 - 1.0).astype(dtype)
    info = np.iinfo(dtype)
    span = min(int(info.max) - int(info.min), 3000)
    return np.clip(field * span + int(info.min) + span // 8, info.min, info.max).astype(dtype)


def assert_same(path, reference):
    """Every meta array and value, every brick byte of ``path`` equal ``reference``."""
    with open_prepared(path) as pf:
        for key in META_ARRAYS:
            assert np.array_equal(getattr(pf.meta, key), getattr(reference.meta, key)), key
        for key in META_VALUES:
            got, want = getattr(pf.meta, key), getattr(reference.meta, key)
            assert json.dumps(got, default=list) == json.dumps(want, default=list), key
        assert len(pf.meta.bricks) == len(reference.bricks)
        for want in reference.bricks:
            got = pf.brick(want.index)
            for key in BRICK_FIELDS:
                a, b = getattr(got, key), getattr(want, key)
                assert a.dtype == b.dtype and np.array_equal(a, b), (want.index, key)
            for key in BRICK_GEOMETRY:
                assert np.array_equal(getattr(got, key), getattr(want, key)), (want.index, key)


def corrupt_chunk(path, index=-1):
    """Overwrite one compressed chunk's bytes on disk (a region that cannot be read)."""
    with h5py.File(path, "r") as fh:
        info = fh["v"].id.get_chunk_info(
            fh["v"].id.get_num_chunks() + index if index < 0 else index
        )
    with open(path, "r+b") as fh:
        fh.seek(info.byte_offset)
        fh.write(b"\xff" * info.size)
    return info.chunk_offset


#: An odd (z, y, x) grid with anisotropic spacing: no side a power of two, no two alike.
ODD_SHAPE = (23, 29, 19)
ODD_SPACING = (2.0, 0.7, 1.1)


def write_odd(path):
    """A smooth uint16 field on :data:`ODD_SHAPE` with :data:`ODD_SPACING`, as HDF5 at ``path``."""
    z, y, x = np.meshgrid(*(np.arange(n, dtype=np.float32) for n in ODD_SHAPE), indexing="ij")
    data = (500 + 300 * np.sin(x / 3) * np.cos(y / 4) + 40 * z).astype(np.uint16)
    with h5py.File(path, "w") as fh:
        fh["volume"] = data
        fh["volume"].attrs["spacing"] = ODD_SPACING
    return path


def odd_native_texels(workers):
    """Each k-d leaf's voxel extent of the odd grid plus one ghost texel on each side, (z, y, x)."""
    _, boxes = kd_split(ODD_SHAPE, ODD_SPACING, workers)
    return [tuple(h - lo + 2 for lo, h in zip(a, b, strict=True)) for a, b in boxes]


def write_series_h5(path, arr, times=None):
    """A 4-D ``(t, z, y, x)`` series as HDF5 dataset ``series`` at ``path`` (with ``times``)."""
    with h5py.File(path, "w") as fh:
        fh["series"] = arr
        if times is not None:
            fh["series"].attrs["times"] = times
    return path

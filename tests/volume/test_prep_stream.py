"""Streaming (out-of-core) prep equals the in-memory prep bit for bit, for every reader."""

from __future__ import annotations

import json
import re

import h5py
import nibabel as nib
import numpy as np
import pytest
import zarr

from cluster.cli import main
from cluster.errors import UserError
from cluster.volume import stream
from cluster.volume.prepare import prepare
from cluster.volume.readers import load, partial_kind, reads_partially
from cluster.volume.stream import prepare_stream, slab_ranges
from testkit.volumes import assert_same, corrupt_chunk, volume


def write_h5(path, data, chunks=None, spacing=(1.0, 1.0, 1.0)):
    with h5py.File(path, "w") as fh:
        ds = fh.create_dataset("v", data=data, chunks=chunks)
        ds.attrs["spacing"] = spacing


@pytest.mark.parametrize("workers", range(1, 9))
def test_streaming_equals_in_memory_for_every_worker_count(tmp_path, workers):
    shape = (23, 19, 30)  # odd, and cut into many slabs (MIN_SLABS)
    data = volume(shape, np.uint16, seed=workers)
    src = tmp_path / "in.h5"
    write_h5(src, data, chunks=(4, 8, 8), spacing=(1.3, 1.0, 0.8))
    lazy = load(src, lazy=True)
    assert reads_partially(lazy) and isinstance(lazy.data, h5py.Dataset)
    out = prepare_stream(lazy, tmp_path / "out.h5", workers, 16, progress=False)
    assert len(slab_ranges(shape, 4)) > 1
    assert_same(out, prepare(load(src), workers, 16, progress=False))


@pytest.mark.parametrize(
    ("dtype", "shape"),
    [
        (np.float32, (17, 26, 11)),
        (np.int16, (12, 9, 31)),
        (np.uint8, (9, 14, 21)),
        (np.int32, (11, 13, 10)),
        (np.float64, (10, 10, 12)),
    ],
)
def test_streaming_equals_in_memory_for_dtypes(tmp_path, dtype, shape):
    data = volume(shape, dtype)
    src = tmp_path / "in.h5"
    write_h5(src, data)  # contiguous layout
    out = prepare_stream(load(src, lazy=True), tmp_path / "out.h5", 3, 16, progress=False)
    assert_same(out, prepare(load(src), 3, 16, progress=False))


def test_slab_size_does_not_change_the_output(tmp_path, monkeypatch):
    data = volume((20, 24, 18), np.float32, seed=3)
    src = tmp_path / "in.h5"
    write_h5(src, data, chunks=(3, 24, 18))
    reference = prepare(load(src), 4, 16, progress=False)
    for voxels in (1, 24 * 18 * 2, 1 << 20):
        monkeypatch.setattr(stream, "SLAB_VOXELS", voxels)
        monkeypatch.setattr(stream, "COUNT_VOXELS", 1000)
        out = prepare_stream(load(src, lazy=True), tmp_path / f"o{voxels}.h5", 4, 16, False)
        assert_same(out, reference)


def test_raw_nrrd_and_zarr_are_read_by_slices(tmp_path):
    data = volume((14, 15, 17), np.int16, seed=5)
    raw = tmp_path / "v.raw"
    data.astype(">i2").tofile(raw)
    meta = {"shape": list(data.shape), "dtype": "int16", "byteorder": "big"}
    (tmp_path / "v.json").write_text(json.dumps(meta))
    nhdr = tmp_path / "v.nrrd"
    import nrrd

    nrrd.write(str(nhdr), data, {"encoding": "raw"}, index_order="C")
    store = tmp_path / "v.zarr"
    z = zarr.open_array(str(store), mode="w", shape=data.shape, dtype=data.dtype, chunks=(4, 8, 8))
    z[...] = data
    reference = prepare(load(raw), 2, 16, progress=False)
    for src in (raw, nhdr, store):
        lazy = load(src, lazy=True)
        assert reads_partially(lazy) and partial_kind(src), src
        out = prepare_stream(lazy, tmp_path / f"{src.suffix[1:]}.h5", 2, 16, progress=False)
        assert_same(out, reference)


def test_whole_read_formats_say_so(tmp_path, capsys):
    data = volume((10, 12, 14), np.uint16)
    path = tmp_path / "v.nii"
    nib.save(nib.Nifti1Image(np.transpose(data, (2, 1, 0)), np.eye(4)), path)
    assert not reads_partially(load(path, lazy=True)) and not partial_kind(path)
    gz = tmp_path / "g.nrrd"
    import nrrd

    nrrd.write(str(gz), data, {"encoding": "gzip"}, index_order="C")
    assert not partial_kind(gz) and not reads_partially(load(gz, lazy=True))
    assert (
        main(["prep", str(path), "-o", str(tmp_path / "o.h5"), "--workers", "2", "--brick", "16"])
        == 0
    )
    assert "read whole" in capsys.readouterr().err


def test_unreadable_region_is_one_error_naming_it_and_leaves_no_output(tmp_path, capsys):
    src = tmp_path / "in.h5"
    with h5py.File(src, "w") as fh:
        fh.create_dataset(
            "v", data=volume((16, 16, 16), np.uint16), chunks=(4, 8, 8), compression="gzip"
        )
    bad_z = corrupt_chunk(src)[0]
    out = tmp_path / "out.h5"
    with pytest.raises(UserError, match=r"cannot read region \(z, y, x\) \[(\d+)\.\.(\d+)") as err:
        prepare_stream(load(src, lazy=True), out, 2, 16, progress=False)
    z0, z1 = (int(v) for v in re.search(r"\[(\d+)\.\.(\d+)", str(err.value)).groups())
    assert z0 <= bad_z + 3 and bad_z <= z1  # the region read overlaps the bad chunk
    assert list(tmp_path.iterdir()) == [src]
    argv = ["prep", str(src), "-o", str(out), "--workers", "2", "--brick", "16", "--quiet"]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "cannot read region" in err[0] and str(src) in err[0]
    assert list(tmp_path.iterdir()) == [src]


def test_lazy_float_with_nan_is_rejected(tmp_path):
    data = volume((8, 9, 10), np.float32)
    data[5, 3, 2] = np.nan
    src = tmp_path / "in.h5"
    write_h5(src, data)
    with pytest.raises(UserError, match="NaN or Inf"):
        prepare_stream(load(src, lazy=True), tmp_path / "o.h5", 2, 16, progress=False)
    assert not (tmp_path / "o.h5").exists()


def test_wide_integer_range_uses_equal_bins_and_still_matches(tmp_path):
    data = (volume((15, 12, 13), np.float32, seed=8) * 250_000).astype(np.int32)
    assert int(data.max()) - int(data.min()) + 1 > 65536  # the fine histogram's equal-bin path
    src = tmp_path / "in.h5"
    write_h5(src, data, chunks=(2, 12, 13))
    out = prepare_stream(load(src, lazy=True), tmp_path / "out.h5", 3, 16, progress=False)
    assert_same(out, prepare(load(src), 3, 16, progress=False))


@pytest.mark.parametrize("rows", [1, 3, 7])
def test_brick_slab_size_does_not_change_the_output(tmp_path, monkeypatch, rows):
    src = tmp_path / "in.h5"
    write_h5(src, volume((21, 18, 25), np.float32, seed=rows), chunks=(5, 6, 7))
    reference = prepare(load(src), 4, 16, progress=False)  # one slab per brick
    monkeypatch.setattr(stream, "STREAM_SLAB_TEXELS", rows * 16 * 16)
    out = prepare_stream(load(src, lazy=True), tmp_path / "out.h5", 4, 16, progress=False)
    assert_same(out, reference)

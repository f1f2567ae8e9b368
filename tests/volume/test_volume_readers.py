"""Readers: HDF5 / NRRD / raw round trips, the built-in phantom, and bad files."""

from __future__ import annotations

import json

import h5py
import nrrd
import numpy as np
import pytest

from cluster.errors import UserError
from cluster.volume import load
from cluster.volume.phantom import phantom


def _data(dtype=np.uint16, shape=(5, 6, 7)) -> np.ndarray:
    return (np.arange(np.prod(shape)).reshape(shape) % 251).astype(dtype)


def test_hdf5_only_3d_dataset_and_spacing(tmp_path):
    path = tmp_path / "v.h5"
    with h5py.File(path, "w") as fh:
        fh["notes"] = np.zeros(4)
        ds = fh.create_dataset("grp/volume", data=_data())
        ds.attrs["spacing"] = [2.0, 1.0, 0.5]
    vol = load(path)
    np.testing.assert_array_equal(vol.data, _data())
    assert vol.spacing_zyx == (2.0, 1.0, 0.5)
    assert vol.shape_zyx == (5, 6, 7)


def test_hdf5_by_name_and_default_spacing(tmp_path):
    path = tmp_path / "v.h5"
    with h5py.File(path, "w") as fh:
        fh["a"] = _data(np.float32)
        fh["b"] = _data(np.int16) - 100
    with pytest.raises(UserError, match="several 3-D datasets"):
        load(path)
    vol = load(path, dataset="b")
    assert vol.data.dtype == np.int16 and vol.spacing_zyx == (1.0, 1.0, 1.0)
    with pytest.raises(UserError, match="no dataset named 'c'"):
        load(path, dataset="c")


def test_hdf5_without_3d_dataset(tmp_path):
    path = tmp_path / "v.h5"
    with h5py.File(path, "w") as fh:
        fh["flat"] = np.zeros((4, 4))
    with pytest.raises(UserError, match="no 3-D dataset"):
        load(path)


def test_nrrd_round_trip_with_spacings(tmp_path):
    path = tmp_path / "v.nrrd"
    data = _data(np.int32)
    # pynrrd with index_order="C" takes (z, y, x) and lists axes fastest first.
    nrrd.write(str(path), data, {"spacings": [0.5, 1.0, 2.0]}, index_order="C")
    vol = load(path)
    np.testing.assert_array_equal(vol.data, data)
    assert vol.spacing_zyx == (2.0, 1.0, 0.5)


def test_nrrd_space_directions(tmp_path):
    path = tmp_path / "v.nrrd"
    header = {"space": "left-posterior-superior", "space directions": np.diag([0.7, 0.8, 3.0])}
    nrrd.write(str(path), _data(), header, index_order="C")
    vol = load(path)
    assert vol.spacing_zyx == pytest.approx((3.0, 0.8, 0.7))


@pytest.mark.parametrize("sidecar", ["v.json", "v.raw.json"])
@pytest.mark.parametrize("order", ["little", "big"])
def test_raw_round_trip(tmp_path, sidecar, order):
    data = _data(np.float32) * 0.5
    raw = tmp_path / "v.raw"
    data.astype(data.dtype.newbyteorder("<" if order == "little" else ">")).tofile(raw)
    meta = {"shape": [5, 6, 7], "dtype": "float32", "byteorder": order, "spacing": [1, 2, 3]}
    (tmp_path / sidecar).write_text(json.dumps(meta))
    vol = load(raw)
    np.testing.assert_array_equal(np.asarray(vol.data), data)
    assert vol.spacing_zyx == (1.0, 2.0, 3.0)


def test_raw_size_mismatch(tmp_path):
    raw = tmp_path / "v.raw"
    _data().tofile(raw)
    (tmp_path / "v.json").write_text(json.dumps({"shape": [5, 6, 8], "dtype": "uint16"}))
    with pytest.raises(UserError, match="bytes"):
        load(raw)


def test_raw_without_sidecar(tmp_path):
    raw = tmp_path / "v.raw"
    _data().tofile(raw)
    with pytest.raises(UserError, match="sidecar"):
        load(raw)


def test_float_nan_rejected(tmp_path):
    path = tmp_path / "v.h5"
    d = _data(np.float64)
    d[2, 3, 4] = np.inf
    with h5py.File(path, "w") as fh:
        fh["v"] = d
    with pytest.raises(UserError, match="NaN or Inf"):
        load(path)


def test_one_voxel_axis_rejected(tmp_path):
    path = tmp_path / "v.h5"
    with h5py.File(path, "w") as fh:
        fh["v"] = np.zeros((1, 5, 5), np.uint8)
    with pytest.raises(UserError, match="at least 2 voxels"):
        load(path)


def test_missing_and_unknown():
    with pytest.raises(UserError, match="not found"):
        load("does-not-exist.h5")
    with pytest.raises(UserError, match="unknown built-in"):
        load("builtin:teapot")
    with pytest.raises(UserError, match="size"):
        load("builtin:phantom@1")


def test_phantom_deterministic_and_featured():
    a = phantom(40)
    b = load("builtin:phantom@40")
    np.testing.assert_array_equal(a, b.data)
    assert a.dtype == np.uint16 and a.shape == (40, 40, 40)
    assert b.name == b.source == "builtin:phantom@40"
    # Background, shell, soft interior, dense parts and vessels are all present.
    values = np.unique(a)
    for level in (0, 300, 1200, 2200, 1800):
        assert np.any(np.abs(values.astype(int) - level) <= 5), level
    assert a.max() >= 3000
    # Smooth falloff: many in-between values, not a handful of plateaus.
    assert len(values) > 100
    assert load("builtin:phantom").shape_zyx == (256, 256, 256)

"""Time series as input: each kind, written by its community's library, reads to
the same steps and times as the same data written as one 4-D HDF5 dataset; steps
are read one at a time on demand; folders go in natural name order; the built-in
series is deterministic and its blobs move, merge and split; each kind prepares
to the same prepared series as the 4-D HDF5."""

from __future__ import annotations

import json

import h5py
import nibabel as nib
import nrrd
import numpy as np
import pytest
import tifffile
import zarr
from scipy import ndimage

from cluster.cli import main
from cluster.errors import UserError
from cluster.volume import open_prepared_series, open_series
from cluster.volume.phantom import series_blobs
from testkit.volumes import write_series_h5

T, SHAPE = 4, (5, 6, 7)
TIMES = [0.0, 0.5, 1.0, 1.5]


def _steps() -> np.ndarray:
    """(t, z, y, x) uint16 data whose every step differs from the others."""
    n = T * int(np.prod(SHAPE))
    return ((np.arange(n).reshape(T, *SHAPE) * 37) % 4093).astype(np.uint16)


def _hdf5(path, arr, times=TIMES):
    return write_series_h5(path, arr, times)


def _folder_hdf5(folder, arr):
    folder.mkdir()
    for k, name in enumerate(["step1", "step2", "step10", "step11"]):  # not sorted as text
        with h5py.File(folder / f"{name}.h5", "w") as fh:
            fh["v"] = arr[k]
    (folder / "times.json").write_text(json.dumps(TIMES))
    return folder


def _folder_nrrd(folder, arr):
    folder.mkdir()
    for k in range(T):
        nrrd.write(str(folder / f"t{k}.nrrd"), arr[k], index_order="C")
    (folder / "times.txt").write_text("\n".join(str(t) for t in TIMES) + "\n")
    return folder


def _folder_of(folder, arr, write):
    """One file per step written by ``write(folder, k, step)``, times in times.json."""
    folder.mkdir()
    for k in range(T):
        write(folder, k, arr[k])
    (folder / "times.json").write_text(json.dumps(TIMES))
    return folder


def _raw_step(folder, k, a):
    a.astype("<u2").tofile(folder / f"s{k}.raw")
    (folder / f"s{k}.json").write_text(json.dumps({"shape": list(a.shape), "dtype": "uint16"}))


def _zarr_step(folder, k, a):
    zarr.open_array(str(folder / f"s{k}.zarr"), mode="w", shape=a.shape, dtype=a.dtype)[...] = a


def _nifti_step(folder, k, a):
    nib.save(nib.Nifti1Image(np.ascontiguousarray(a.transpose(2, 1, 0)), np.eye(4)),
             str(folder / f"s{k}.nii.gz"))  # fmt: skip


def _nifti(path, arr):
    img = nib.Nifti1Image(np.ascontiguousarray(arr.transpose(3, 2, 1, 0)), np.eye(4))
    img.header.set_zooms((1.0, 1.0, 1.0, 0.5))
    nib.save(img, str(path))
    return path


def _ome_zarr(path, arr):
    root = zarr.open_group(str(path), mode="w")
    root.create_array("0", data=arr, chunks=(1, *SHAPE))
    axes = [{"name": "t", "type": "time"}] + [{"name": a, "type": "space"} for a in "zyx"]
    scale = [0.5, 1.0, 1.0, 1.0]
    root.attrs["multiscales"] = [
        {
            "version": "0.4",
            "axes": axes,
            "datasets": [
                {"path": "0", "coordinateTransformations": [{"type": "scale", "scale": scale}]}
            ],
        }
    ]
    return path


def _tiff(path, arr):
    tifffile.imwrite(path, arr, imagej=True, metadata={"axes": "TZYX", "finterval": 0.5})
    return path


def _ome_tiff(path, arr):
    tifffile.imwrite(path, arr, ome=True, metadata={"axes": "TZYX", "TimeIncrement": 0.5})
    return path


WRITERS = {
    "folder-hdf5": lambda tmp, a: _folder_hdf5(tmp / "steps", a),
    "glob-hdf5": lambda tmp, a: str(_folder_hdf5(tmp / "steps", a) / "step*.h5"),
    "folder-nrrd": lambda tmp, a: _folder_nrrd(tmp / "steps", a),
    "nifti": lambda tmp, a: _nifti(tmp / "bold.nii.gz", a),
    "ome-zarr": lambda tmp, a: _ome_zarr(tmp / "lapse.zarr", a),
    "tiff": lambda tmp, a: _tiff(tmp / "lapse.tif", a),
    "ome-tiff": lambda tmp, a: _ome_tiff(tmp / "lapse.ome.tif", a),
    "folder-raw": lambda tmp, a: _folder_of(tmp / "steps", a, _raw_step),
    "folder-zarr": lambda tmp, a: _folder_of(tmp / "steps", a, _zarr_step),
    "folder-nifti": lambda tmp, a: _folder_of(tmp / "steps", a, _nifti_step),
    "folder-tiff": lambda tmp, a: _folder_of(
        tmp / "steps", a, lambda f, k, s: tifffile.imwrite(f / f"s{k}.tif", s)
    ),
}


@pytest.mark.parametrize("kind", sorted(WRITERS))
def test_each_kind_reads_as_the_4d_hdf5(tmp_path, kind):
    arr = _steps()
    ref = open_series(_hdf5(tmp_path / "ref.h5", arr))
    got = open_series(WRITERS[kind](tmp_path, arr))
    assert ref is not None and got is not None
    assert got.steps == ref.steps == T
    np.testing.assert_allclose(got.times, ref.times)
    np.testing.assert_allclose(got.times, TIMES)
    assert got.shape_zyx == ref.shape_zyx == SHAPE
    assert got.dtype == ref.dtype == np.uint16
    assert got.spacing_zyx == ref.spacing_zyx
    for t in range(T):
        np.testing.assert_array_equal(got.step(t).data, ref.step(t).data)
        np.testing.assert_array_equal(got.step(t).data, arr[t])


@pytest.mark.parametrize("kind", sorted(WRITERS))
def test_each_kind_prepares_as_the_4d_hdf5(tmp_path, kind):
    """The prepared series of each kind equals the 4-D HDF5's: tables, times, every brick."""
    arr = _steps()
    files = {}
    for name, src in (
        ("ref", _hdf5(tmp_path / "ref.h5", arr)),
        (kind, WRITERS[kind](tmp_path, arr)),
    ):
        files[name] = tmp_path / f"{name}.prepared.h5"
        args = ["prep", str(src), "-o", str(files[name]), "--workers", "2", "--brick", "8"]
        assert main([*args, "--quiet"]) == 0
    with open_prepared_series(files["ref"]) as ref, open_prepared_series(files[kind]) as got:
        np.testing.assert_allclose(got.times, ref.times)
        for key in ("levels", "thresholds", "histogram", "index_histogram"):
            np.testing.assert_array_equal(getattr(got.meta, key), getattr(ref.meta, key))
        assert got.meta.magnitude_scale == ref.meta.magnitude_scale
        assert got.meta.bricks == ref.meta.bricks and got.meta.tree == ref.meta.tree
        for t in range(T):
            for k in range(2):
                a, b = got.brick(k, t), ref.brick(k, t)
                for key in ("scalar", "direction", "magnitude", "block_min", "block_max"):
                    np.testing.assert_array_equal(getattr(a, key), getattr(b, key), err_msg=key)


def test_times_default_to_step_indices(tmp_path):
    s = open_series(_hdf5(tmp_path / "s.h5", _steps(), times=None))
    assert s is not None
    np.testing.assert_array_equal(s.times, [0.0, 1.0, 2.0, 3.0])


def test_3d_inputs_are_not_series(tmp_path):
    arr = _steps()
    with h5py.File(tmp_path / "one.h5", "w") as fh:
        fh["v"] = arr[0]
    nib.save(nib.Nifti1Image(arr[0], np.eye(4)), str(tmp_path / "one.nii"))
    tifffile.imwrite(tmp_path / "one.tif", arr[0])
    slices = tmp_path / "slices"
    slices.mkdir()
    for z in range(3):  # a folder of 2-D TIFF slices is one volume
        tifffile.imwrite(slices / f"s{z}.tif", arr[0, z])
    for src in ("one.h5", "one.nii", "one.tif", "slices"):
        assert open_series(tmp_path / src) is None, src
    assert open_series("builtin:phantom@8") is None


def test_a_step_is_read_when_asked_for(tmp_path):
    arr = _steps()
    path = _hdf5(tmp_path / "s.h5", arr)
    s = open_series(path)
    assert s is not None and s.reads == 0
    with h5py.File(path, "r+") as fh:  # changed after opening: the series reads it now
        fh["series"][2] = 7
    np.testing.assert_array_equal(s.step(1).data, arr[1])
    assert (s.step(2).data == 7).all()
    assert s.reads == 2


def test_a_folder_step_is_read_when_asked_for(tmp_path):
    folder = _folder_hdf5(tmp_path / "steps", _steps())
    s = open_series(folder)
    assert s is not None
    (folder / "step11.h5").write_bytes(b"not an HDF5 file")  # the last step, spoilt after opening
    for t in range(3):
        s.step(t)
    with pytest.raises(UserError, match=r"step 3 \('.*step11\.h5'\): cannot read"):
        s.step(3)


def test_opening_a_huge_series_reads_no_step():
    s = open_series("builtin:series@2048:100000")  # 16 GiB per step if any were made
    assert s is not None
    assert (s.steps, s.shape_zyx, s.reads) == (100000, (2048, 2048, 2048), 0)
    assert s.times[-1] == 99999.0


def test_natural_order(tmp_path):
    folder = tmp_path / "steps"
    folder.mkdir()
    names = ["run_step10.nrrd", "run_step2.nrrd", "run_step1.nrrd", "Run_step3.nrrd"]
    for k, name in enumerate(names):
        nrrd.write(str(folder / name), np.full((2, 3, 4), k, np.uint8), index_order="C")
    s = open_series(folder)
    assert s is not None
    order = [p.rsplit("/", 1)[-1] for p in s.labels]
    assert order == ["run_step1.nrrd", "run_step2.nrrd", "Run_step3.nrrd", "run_step10.nrrd"]
    assert [int(s.step(t).data[0, 0, 0]) for t in range(4)] == [2, 1, 3, 0]


def test_builtin_series_is_deterministic():
    a, b = open_series("builtin:series@16:5"), open_series("builtin:series@16:5")
    assert a is not None and b is not None
    assert a.source == "builtin:series@16:5"
    for t in range(5):
        np.testing.assert_array_equal(a.step(t).data, b.step(t).data)
    assert not np.array_equal(a.step(0).data, a.step(4).data)


def test_builtin_series_blobs_move_merge_and_split():
    s = open_series("builtin:series@16:5")
    assert s is not None
    vols = [s.step(t).data for t in range(5)]
    counts = [ndimage.label(v > 500)[1] for v in vols]
    assert counts == [4, 4, 5, 4, 4]  # pair apart + one blob + drifter; split; pair merged
    low = [ndimage.label(v[:, :8] > 500)[1] for v in vols]  # the pair (y < 0) with the drifter
    assert low[0] == 3 and low[-1] == 2  # the pair merged
    high = [ndimage.label(v[:, 10:] > 500)[1] for v in vols]  # the splitting blob (y = 0.5)
    assert high[0] == 1 and high[-1] == 2
    drift_z = [ndimage.center_of_mass(v > 2100)[0] for v in vols]  # only the drifter is 3000
    assert all(b > a for a, b in zip(drift_z, drift_z[1:], strict=False))  # moves up in z
    assert series_blobs(0, 5)[4][1][2] < series_blobs(4, 5)[4][1][2]

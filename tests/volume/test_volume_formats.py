"""NIfTI, TIFF / OME-TIFF, zarr / OME-Zarr and DICOM series: each file is written
by its community's library here and read back through ``load``; shape, dtype,
spacing and orientation are checked against the array written."""

from __future__ import annotations

import sys

import nibabel as nib
import numpy as np
import pydicom
import pytest
import tifffile
import zarr
from pydicom.dataset import Dataset, FileMetaDataset
from pydicom.uid import CTImageStorage, ExplicitVRLittleEndian, generate_uid

from cluster.cli import main
from cluster.errors import UserError
from cluster.volume import cache, formats, load


def _data(shape=(4, 5, 6), dtype=np.int16) -> np.ndarray:
    return ((np.arange(np.prod(shape)).reshape(shape) * 7) % 509 - 200).astype(dtype)


# --------------------------------------------------------------------------- NIfTI


@pytest.mark.parametrize(
    "affine, expect, spacing",
    [
        # RAS+ already: voxel axes (i, j, k) are (x, y, z).
        (np.diag([2.0, 3.0, 4.0, 1.0]), lambda a: a.transpose(2, 1, 0), (4.0, 3.0, 2.0)),
        # i runs right to left (LAS): canonical flips it.
        (np.diag([-2.0, 3.0, 4.0, 1.0]), lambda a: a[::-1].transpose(2, 1, 0), (4.0, 3.0, 2.0)),
        # i -> S (2 mm), j -> R (3 mm), k -> A (4 mm): world (z, y, x) = (i, k, j).
        (
            np.array([[0, 3.0, 0, 0], [0, 0, 4.0, 0], [2.0, 0, 0, 0], [0, 0, 0, 1]]),
            lambda a: a.transpose(0, 2, 1),
            (2.0, 4.0, 3.0),
        ),
    ],
)
def test_nifti_orientation_and_spacing(tmp_path, affine, expect, spacing):
    arr = _data((4, 5, 6))
    path = tmp_path / "head.nii.gz"
    nib.save(nib.Nifti1Image(arr, affine), str(path))
    vol = load(path)
    assert vol.data.dtype == np.int16
    np.testing.assert_array_equal(vol.data, expect(arr))
    assert vol.spacing_zyx == spacing
    assert vol.name == "head"


def test_nifti_4d_with_several_volumes_rejected(tmp_path):
    path = tmp_path / "fmri.nii"
    nib.save(nib.Nifti1Image(np.zeros((3, 3, 3, 2), np.float32), np.eye(4)), str(path))
    with pytest.raises(UserError, match="3-D"):
        load(path)


# --------------------------------------------------------------------------- TIFF


def test_tiff_stack_is_memory_mapped(tmp_path):
    arr = _data((5, 6, 7), np.uint16)
    path = tmp_path / "stack.tif"
    tifffile.imwrite(path, arr)
    vol = load(path)
    assert isinstance(vol.data, np.memmap)
    assert vol.data.dtype == np.uint16
    np.testing.assert_array_equal(vol.data, arr)
    assert vol.spacing_zyx == (1.0, 1.0, 1.0)


def test_tiff_compressed_is_read(tmp_path):
    arr = _data((5, 6, 7), np.uint16)
    path = tmp_path / "stack.tiff"
    tifffile.imwrite(path, arr, compression="zlib")
    vol = load(path)
    assert not isinstance(vol.data, np.memmap)
    np.testing.assert_array_equal(vol.data, arr)


def test_imagej_tiff_spacing(tmp_path):
    arr = _data((5, 6, 7), np.uint16)
    path = tmp_path / "ij.tif"
    tifffile.imwrite(
        path, arr, imagej=True, resolution=(1 / 0.5, 1 / 0.25), metadata={"spacing": 2.0}
    )
    vol = load(path)
    np.testing.assert_array_equal(vol.data, arr)
    np.testing.assert_allclose(vol.spacing_zyx, (2.0, 0.25, 0.5))


def test_ome_tiff_axes_and_spacing(tmp_path):
    arr = _data((1, 5, 6, 7), np.float32)  # C, Z, Y, X with one channel
    path = tmp_path / "cells.ome.tif"
    tifffile.imwrite(
        path,
        arr,
        ome=True,
        metadata={"axes": "CZYX", "PhysicalSizeZ": 3.0, "PhysicalSizeY": 0.5, "PhysicalSizeX": 0.2},
    )
    vol = load(path)
    assert vol.data.dtype == np.float32
    np.testing.assert_array_equal(vol.data, arr[0])
    np.testing.assert_allclose(vol.spacing_zyx, (3.0, 0.5, 0.2))
    assert vol.name == "cells"


def test_ome_tiff_two_channels_rejected(tmp_path):
    path = tmp_path / "two.ome.tif"
    tifffile.imwrite(path, _data((2, 3, 4, 5), np.uint8), ome=True, metadata={"axes": "CZYX"})
    with pytest.raises(UserError, match="axis 'C' has 2 entries"):
        load(path)


# --------------------------------------------------------------------------- zarr


def test_zarr_plain_array(tmp_path):
    arr = _data((4, 5, 6), np.uint16)
    path = tmp_path / "plain.zarr"
    z = zarr.open_array(str(path), mode="w", shape=arr.shape, dtype=arr.dtype, chunks=(2, 5, 6))
    z[...] = arr
    vol = load(path)
    assert vol.data.dtype == np.uint16
    np.testing.assert_array_equal(vol.data, arr)
    assert vol.spacing_zyx == (1.0, 1.0, 1.0)


def _ome_zarr(path, arr):
    """Levels 0 (arr) and 1 (every second voxel), axes c, z, y, x with one channel."""
    root = zarr.open_group(str(path), mode="w")
    levels = [arr, arr[::2, ::2, ::2]]
    for i, a in enumerate(levels):
        root.create_array(str(i), data=a[None])
    root.attrs["multiscales"] = [
        {
            "version": "0.4",
            "axes": [
                {"name": "c", "type": "channel"},
                {"name": "z", "type": "space"},
                {"name": "y", "type": "space"},
                {"name": "x", "type": "space"},
            ],
            "datasets": [
                {
                    "path": str(i),
                    "coordinateTransformations": [
                        {"type": "scale", "scale": [1.0, 2.0 * 2**i, 0.5 * 2**i, 0.25 * 2**i]}
                    ],
                }
                for i in range(2)
            ],
        }
    ]
    return levels


def test_ome_zarr_levels(tmp_path, monkeypatch):
    path = tmp_path / "scan.zarr"
    levels = _ome_zarr(path, _data((8, 6, 10), np.int16))
    finest = load(path)
    np.testing.assert_array_equal(finest.data, levels[0])
    assert finest.spacing_zyx == (2.0, 0.5, 0.25)
    assert finest.dataset == "0"
    coarse = load(path, level=1)
    np.testing.assert_array_equal(coarse.data, levels[1])
    assert coarse.spacing_zyx == (4.0, 1.0, 0.5)
    # Only the coarse level fits: it is the default.
    monkeypatch.setattr(formats, "memory_budget", lambda: levels[1].nbytes)
    assert load(path).dataset == "1"
    monkeypatch.setattr(formats, "memory_budget", lambda: 8)
    with pytest.raises(UserError, match="no level fits"):
        load(path)
    with pytest.raises(UserError, match=r"--level must be in \[0, 1\], got 2"):
        load(path, level=2)


def test_level_on_other_input_rejected(tmp_path):
    path = tmp_path / "v.nii"
    nib.save(nib.Nifti1Image(_data(), np.eye(4)), str(path))
    with pytest.raises(UserError, match="--level only applies to OME-Zarr"):
        load(path, level=1)


def test_prep_level_cli(tmp_path):
    path = tmp_path / "scan.zarr"
    _ome_zarr(path, _data((8, 6, 10), np.int16))
    out = tmp_path / "p.h5"
    args = ["prep", str(path), "-o", str(out), "--workers", "1", "--brick", "8", "--quiet"]
    assert main([*args, "--level", "1"]) == 0
    from cluster.volume.fileformat import open_prepared

    with open_prepared(out) as pf:
        assert pf.meta.shape_zyx == (4, 3, 5)
        assert pf.meta.dataset == "1"


# --------------------------------------------------------------------------- DICOM


def _slice(path, pixels, position, orientation, series, slope=1.0, intercept=0.0):
    meta = FileMetaDataset()
    meta.MediaStorageSOPClassUID = CTImageStorage
    meta.MediaStorageSOPInstanceUID = generate_uid()
    meta.TransferSyntaxUID = ExplicitVRLittleEndian
    ds = Dataset()
    ds.file_meta = meta
    ds.SOPClassUID = CTImageStorage
    ds.SOPInstanceUID = meta.MediaStorageSOPInstanceUID
    ds.SeriesInstanceUID = series
    ds.Modality = "CT"
    ds.Rows, ds.Columns = pixels.shape
    ds.SamplesPerPixel = 1
    ds.PhotometricInterpretation = "MONOCHROME2"
    ds.BitsAllocated = ds.BitsStored = 16
    ds.HighBit = 15
    ds.PixelRepresentation = 0
    ds.PixelSpacing = [0.7, 0.4]  # row spacing (dy), column spacing (dx)
    ds.ImagePositionPatient = [float(v) for v in position]
    ds.ImageOrientationPatient = [float(v) for v in orientation]
    ds.RescaleSlope = slope
    ds.RescaleIntercept = intercept
    ds.PixelData = pixels.astype(np.uint16).tobytes()
    pydicom.dcmwrite(str(path), ds, enforce_file_format=True)


# An oblique orientation: rows along r, columns along c; normal n = r x c.
_R = np.array([np.cos(0.3), np.sin(0.3), 0.0])
_C = np.array([0.0, 0.0, -1.0])
_N = np.cross(_R, _C)


def _series(folder, slices, dz=2.5, skip=(), slope=1.0, intercept=-1024.0, series=None):
    folder.mkdir()
    uid = series or generate_uid()
    origin = np.array([10.0, -5.0, 30.0])
    for z, pixels in enumerate(slices):
        if z in skip:
            continue
        # File names run against the position order: the reader must sort.
        name = folder / f"IM{len(slices) - z:04d}"
        _slice(name, pixels, origin + z * dz * _N, [*_R, *_C], uid, slope, intercept)
    return uid


def test_dicom_series_sorted_rescaled_and_spaced(tmp_path):
    raw = np.abs(_data((5, 6, 7), np.int32)).astype(np.uint16) + 1000
    _series(tmp_path / "ct", raw)
    (tmp_path / "ct" / "notes.txt").write_text("not DICOM")
    vol = load(tmp_path / "ct")
    assert vol.data.dtype == np.int16
    np.testing.assert_array_equal(vol.data, raw.astype(np.int32) - 1024)
    # Positions and cosines travel as decimal strings of at most 16 characters.
    np.testing.assert_allclose(vol.spacing_zyx, (2.5, 0.7, 0.4), rtol=1e-6)


def test_dicom_fractional_slope_gives_float(tmp_path):
    raw = np.abs(_data((3, 4, 5), np.int32)).astype(np.uint16)
    _series(tmp_path / "pet", raw, slope=0.5, intercept=1.25)
    vol = load(tmp_path / "pet")
    assert vol.data.dtype == np.float32
    np.testing.assert_allclose(vol.data, raw * 0.5 + 1.25)


def test_dicom_missing_slice(tmp_path):
    raw = np.ones((6, 4, 5), np.uint16)
    _series(tmp_path / "gap", raw, skip=(3,))
    with pytest.raises(UserError, match=r"1 missing slice\(s\) between positions"):
        load(tmp_path / "gap")


def test_dicom_mixed_series(tmp_path):
    folder = tmp_path / "mixed"
    _series(folder, np.ones((3, 4, 5), np.uint16))
    _slice(folder / "other", np.ones((4, 5)), [0, 0, 99.0], [*_R, *_C], generate_uid())
    with pytest.raises(UserError, match="mixes 2 series"):
        load(folder)


def test_dicom_folder_without_slices(tmp_path):
    (tmp_path / "empty").mkdir()
    with pytest.raises(UserError, match="no DICOM image slices"):
        load(tmp_path / "empty")


def test_folder_cache_key_follows_content(tmp_path):
    raw = np.ones((3, 4, 5), np.uint16)
    _series(tmp_path / "ct", raw)
    before = cache.cache_key(tmp_path / "ct", 2, 32)
    assert cache.cache_key(tmp_path / "ct", 2, 32) == before
    first = sorted((tmp_path / "ct").iterdir())[0]
    first.write_bytes(first.read_bytes()[:-2] + b"\x07\x00")
    assert cache.cache_key(tmp_path / "ct", 2, 32) != before


# --------------------------------------------------------------------------- extras


@pytest.mark.parametrize(
    "module, extra, name",
    [("nibabel", "nifti", "v.nii"), ("tifffile", "tiff", "v.tif"), ("zarr", "zarr", "v.zarr")],
)
def test_missing_library_names_the_extra(tmp_path, monkeypatch, capsys, module, extra, name):
    path = tmp_path / name
    if module == "nibabel":
        nib.save(nib.Nifti1Image(_data(), np.eye(4)), str(path))
    elif module == "tifffile":
        tifffile.imwrite(path, _data(), photometric="minisblack")
    else:
        zarr.open_array(str(path), mode="w", shape=(3, 3, 3), dtype="u1")[...] = 1
    monkeypatch.setitem(sys.modules, module, None)  # import now fails
    assert main(["info", str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert f"pip install 'npr-cluster[{extra}]'" in err[0]


def test_missing_pydicom_names_the_extra(tmp_path, monkeypatch, capsys):
    _series(tmp_path / "ct", np.ones((3, 4, 5), np.uint16))
    monkeypatch.setitem(sys.modules, "pydicom", None)
    assert main(["info", str(tmp_path / "ct")]) == 2
    assert "npr-cluster[dicom]" in capsys.readouterr().err


def test_zarr_group_arrays_by_name(tmp_path):
    path = tmp_path / "group.zarr"
    root = zarr.open_group(str(path), mode="w")
    root.create_array("a", data=_data((3, 4, 5), np.uint8))
    root.create_array("b", data=_data((4, 4, 4), np.float32))
    with pytest.raises(UserError, match="2 3-D arrays .*pick one with --dataset"):
        load(path)
    vol = load(path, dataset="b")
    np.testing.assert_array_equal(vol.data, _data((4, 4, 4), np.float32))
    assert vol.dataset == "b"
    with pytest.raises(UserError, match="no array named 'c'"):
        load(path, dataset="c")


def test_dicom_folder_prepared_through_the_cache_and_again(tmp_path, monkeypatch):
    from cluster.volume import open_prepared, resolve

    monkeypatch.setenv("NPR_CLUSTER_CACHE", str(tmp_path / "cache"))
    raw = np.abs(_data((6, 5, 7), np.int32)).astype(np.uint16)
    _series(tmp_path / "ct", raw)
    one = resolve(tmp_path / "ct", 1, 8, progress=False)
    with open_prepared(one) as pf:
        assert pf.meta.shape_zyx == (6, 5, 7)
        assert pf.meta.source == str(tmp_path / "ct")
    # A prepared file of a folder input is prepared again for another worker count.
    two = resolve(one, 2, 8, progress=False)
    with open_prepared(two) as pf:
        assert pf.meta.workers == 2


def test_folder_of_tiff_slices(tmp_path):
    arr = _data((11, 5, 6), np.uint16)
    folder = tmp_path / "slices"
    folder.mkdir()
    for z in range(arr.shape[0]):  # s2 must come before s10: natural order, not text order
        tifffile.imwrite(folder / f"s{z}.tif", arr[z], resolution=(1 / 0.3, 1 / 0.3))
    vol = load(folder)
    assert vol.data.dtype == np.uint16
    np.testing.assert_array_equal(vol.data, arr)
    np.testing.assert_allclose(vol.spacing_zyx, (1.0, 0.3, 0.3))
    tifffile.imwrite(folder / "s99.tif", np.zeros((3, 3), np.uint16))
    with pytest.raises(UserError, match="cannot read the TIFF slices"):
        load(folder)

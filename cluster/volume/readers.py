"""Input readers: HDF5, NRRD, raw + JSON sidecar, the built-in phantom, and
(formats.py, dicom.py, optional extras) NIfTI, TIFF / OME-TIFF, zarr / OME-Zarr
and DICOM series folders.

Every reader returns a :class:`Volume` with ``(z, y, x)`` data and
``(dz, dy, dx)`` spacing, validated by :func:`check_volume`; every problem is a
:class:`~cluster.errors.UserError` naming the file and what is wrong.
"""

from __future__ import annotations

import contextlib
import json
from pathlib import Path
from typing import Any

import numpy as np

from cluster.errors import UserError

from . import formats
from .dicom import read_dicom
from .phantom import DEFAULT_SIZE, phantom
from .types import FORMAT_NAME, Volume

BUILTIN_PREFIX = "builtin:"
BUILTINS = ("phantom",)
MAX_BUILTIN_SIZE = 2048


def parse_builtin(name: str) -> tuple[str, int]:
    """``builtin:phantom[@N]`` -> ("phantom", N); UserError for unknown names."""
    body = name[len(BUILTIN_PREFIX) :]
    base, _, size_text = body.partition("@")
    if base not in BUILTINS:
        raise UserError(f"unknown built-in volume {name!r} (known: builtin:phantom[@N])")
    size = DEFAULT_SIZE
    if size_text:
        try:
            size = int(size_text)
        except ValueError:
            raise UserError(f"built-in volume size must be an integer, got {size_text!r}") from None
        if not 2 <= size <= MAX_BUILTIN_SIZE:
            raise UserError(f"built-in volume size must be in [2, {MAX_BUILTIN_SIZE}], got {size}")
    return base, size


def canonical_builtin(name: str) -> str:
    base, size = parse_builtin(name)
    return f"{BUILTIN_PREFIX}{base}@{size}"


def is_builtin(arg: str | Path) -> bool:
    return isinstance(arg, str) and arg.startswith(BUILTIN_PREFIX)


def load(
    path_or_builtin: str | Path,
    dataset: str | None = None,
    progress: bool = False,
    level: int | None = None,
    lazy: bool = False,
) -> Volume:
    """Read a volume file or folder (see :func:`detect_kind`) or make a built-in one.

    ``lazy``: where the format allows partial reads (HDF5, zarr, raw, NRRD with
    raw encoding) ``data`` is left on disk (an h5py dataset, a zarr array, a
    memory map) and read by slices; other inputs are read whole (see
    :func:`reads_partially`). A lazy float volume is not scanned for NaN here:
    the streaming statistics check its range.

    ``dataset`` picks the HDF5 dataset or zarr array by name; without it the
    file's only 3-D one is used. ``level`` picks an OME-Zarr multiscale level
    (0 = finest); without it the finest level that fits in memory.
    """
    if is_builtin(path_or_builtin):
        name = canonical_builtin(str(path_or_builtin))
        _, size = parse_builtin(name)
        return Volume(phantom(size, progress=progress), (1.0, 1.0, 1.0), name, name)
    path = Path(path_or_builtin)
    if not path.exists():
        raise UserError(f"input file '{path}' not found")
    kind = detect_kind(path)
    if level is not None and kind != "zarr":
        raise UserError(f"--level only applies to OME-Zarr input, not '{path}'")
    if dataset is not None and kind not in ("hdf5", "zarr"):
        raise UserError(f"--dataset {dataset!r} only applies to HDF5 or zarr input, not '{path}'")
    if kind == "zarr":
        vol = formats.read_zarr(path, dataset, level, lazy=lazy)
    elif kind == "dicom":
        vol = read_dicom(path)
    elif kind == "nifti":
        vol = formats.read_nifti(path)
    elif kind == "tiff":
        vol = formats.read_tiff(path)
    elif kind == "tiff-folder":
        vol = formats.read_tiff_folder(path)
    elif kind == "hdf5":
        vol = _read_hdf5(path, dataset, lazy)
    elif kind == "nrrd":
        vol = _read_nrrd(path, lazy)
    elif kind == "raw":
        vol = _read_raw(path)
    elif kind == "dicom-file":
        raise UserError(f"'{path}' is one DICOM slice; pass the folder that holds the series")
    else:
        raise UserError(
            f"input file '{path}': unknown format (expected .h5/.hdf5, .nrrd/.nhdr, "
            ".raw with a JSON sidecar, .nii/.nii.gz, .tif/.tiff, a .zarr store, "
            "a DICOM series folder, or builtin:phantom)"
        )
    check_volume(vol, scan=not (lazy and reads_partially(vol)))
    return vol


def partial_kind(path: str | Path) -> bool:
    """True when ``load(path, lazy=True)`` will read by slices (judged without reading the data).

    zarr stores count as partial here even where their axis order makes them read whole.
    """
    if is_builtin(path) or not Path(path).exists():
        return False
    kind = detect_kind(Path(path))
    if kind == "nrrd":
        try:
            return _nrrd_memmap(Path(path)) is not None
        except Exception:  # pynrrd raises several types for bad headers; load reports them
            return False
    return kind in ("hdf5", "raw", "zarr")


def reads_partially(vol: Volume) -> bool:
    """True when ``vol.data`` is still on disk (read by slices), False when read whole."""
    return not isinstance(vol.data, np.ndarray) or isinstance(vol.data, np.memmap)


ZARR_MARKERS = (".zarray", ".zgroup", "zarr.json")


def detect_kind(path: Path) -> str:
    """hdf5, nrrd, raw, nifti, tiff, tiff-folder, zarr, dicom (a folder), dicom-file or unknown."""
    suffix = path.suffix.lower()
    if path.is_dir():
        if suffix == ".zarr" or any((path / m).is_file() for m in ZARR_MARKERS):
            return "zarr"
        if formats.tiff_slices(path):
            return "tiff-folder"
        return "dicom"
    name = path.name.lower()
    if name.endswith((".nii", ".nii.gz")):
        return "nifti"
    try:
        with open(path, "rb") as fh:
            head = fh.read(8)
    except OSError as exc:
        raise UserError(f"cannot read input file '{path}': {exc.strerror}") from None
    if head[:4] in (b"II*\x00", b"MM\x00*", b"II+\x00", b"MM\x00+") or suffix in (".tif", ".tiff"):
        return "tiff"
    if suffix == ".dcm":
        return "dicom-file"
    if head == b"\x89HDF\r\n\x1a\n" or suffix in (".h5", ".hdf5", ".hdf"):
        return "hdf5"
    if head.startswith(b"NRRD") or suffix in (".nrrd", ".nhdr"):
        return "nrrd"
    if sidecar_path(path) is not None or suffix == ".raw":
        return "raw"
    return "unknown"


def sidecar_path(path: Path) -> Path | None:
    """FILE.json beside FILE.raw, or FILE.raw.json; None when neither exists."""
    for cand in (path.with_suffix(".json"), path.with_name(path.name + ".json")):
        if cand != path and cand.is_file():
            return cand
    return None


def check_volume(vol: Volume, scan: bool = True) -> None:
    """Reject what the pipeline cannot prepare: not 3-D, tiny axes, odd dtypes, NaN/Inf."""
    data = vol.data
    where = vol.source
    if data.ndim != 3:
        raise UserError(f"'{where}': volume must be 3-D, got shape {tuple(data.shape)}")
    if min(data.shape) < 2:
        raise UserError(
            f"'{where}': every axis needs at least 2 voxels, got shape (z, y, x) = "
            f"{tuple(int(n) for n in data.shape)}"
        )
    if data.dtype.kind not in "iuf":
        raise UserError(f"'{where}': dtype must be integer or float, got {data.dtype}")
    sp = vol.spacing_zyx
    if len(sp) != 3 or not all(np.isfinite(s) and s > 0 for s in sp):
        raise UserError(f"'{where}': spacing must be 3 positive numbers, got {list(sp)}")
    if data.dtype.kind == "f" and scan:
        for z in range(0, data.shape[0], 16):
            if not np.isfinite(np.asarray(data[z : z + 16])).all():
                raise UserError(f"'{where}': float data contains NaN or Inf")


def _spacing(value: Any, where: str) -> tuple[float, float, float]:
    try:
        sp = tuple(float(s) for s in np.asarray(value, dtype=np.float64).ravel())
    except (TypeError, ValueError):
        raise UserError(f"'{where}': spacing must be 3 numbers, got {value!r}") from None
    if len(sp) != 3:
        raise UserError(f"'{where}': spacing must be 3 numbers (dz, dy, dx), got {list(sp)}")
    return sp


#: HDF5 chunk cache of a lazily read input: a brick's slab of chunk rows stays cached.
HDF5_CACHE_BYTES = 64 << 20


def _read_hdf5(path: Path, dataset: str | None, lazy: bool = False) -> Volume:
    import h5py

    try:
        fh = h5py.File(path, "r", rdcc_nbytes=HDF5_CACHE_BYTES, rdcc_nslots=10007)
    except OSError as exc:
        raise UserError(f"cannot read HDF5 file '{path}': {exc}") from None
    with contextlib.ExitStack() as stack:
        if not lazy:
            stack.enter_context(fh)
        if fh.attrs.get("format") == FORMAT_NAME:
            raise UserError(f"'{path}' is already a prepared file, not an input volume")
        if dataset is not None:
            node = fh.get(dataset)
            if not isinstance(node, h5py.Dataset):
                raise UserError(f"HDF5 file '{path}' has no dataset named {dataset!r}")
            name = dataset
        else:
            found: list[str] = []
            fh.visititems(
                lambda n, obj: (
                    found.append(n) if isinstance(obj, h5py.Dataset) and obj.ndim == 3 else None
                )
            )
            if not found:
                raise UserError(f"HDF5 file '{path}' has no 3-D dataset")
            if len(found) > 1:
                raise UserError(
                    f"HDF5 file '{path}' has several 3-D datasets ({', '.join(found)}); "
                    "pick one with --dataset"
                )
            name = found[0]
            node = fh[name]
        try:
            data = node if lazy else node[()]
        except (OSError, TypeError) as exc:
            raise UserError(f"cannot read dataset {name!r} of '{path}': {exc}") from None
        sp = node.attrs.get("spacing", fh.attrs.get("spacing", (1.0, 1.0, 1.0)))
        spacing = _spacing(sp, str(path))
    if lazy:
        return Volume(data, spacing, path.stem, str(path), dataset)
    return Volume(np.asarray(data), spacing, path.stem, str(path), dataset)


def _nrrd_memmap(path: Path) -> tuple[np.ndarray, dict[str, Any]] | None:
    """A memory map of an NRRD file's raw-encoded voxels (attached or detached), else None."""
    import nrrd

    with open(path, "rb") as fh:
        header = nrrd.read_header(fh)
        offset = fh.tell()
    if header.get("encoding") != "raw" or int(header.get("dimension", 0)) != 3:
        return None
    if header.get("line skip") or header.get("byte skip"):
        return None
    target = path
    if "data file" in header:
        target = path.parent / str(header["data file"])
        offset = 0
    dtype = np.dtype(nrrd.reader._determine_datatype(header))
    shape = tuple(int(n) for n in header["sizes"])[::-1]
    if target.stat().st_size < offset + int(np.prod(shape)) * dtype.itemsize:
        return None
    return np.memmap(target, dtype=dtype, mode="r", offset=offset, shape=shape), header


def _read_nrrd(path: Path, lazy: bool = False) -> Volume:
    import nrrd

    try:
        mapped = _nrrd_memmap(path) if lazy else None
        if mapped is not None:
            data, header = mapped
        else:
            data, header = nrrd.read(str(path), index_order="C")
    except Exception as exc:  # pynrrd raises several types for bad files
        raise UserError(f"cannot read NRRD file '{path}': {exc}") from None
    if data.ndim != 3:
        raise UserError(f"NRRD file '{path}': volume must be 3-D, got shape {data.shape}")
    # NRRD lists per-axis properties fastest axis first (x, y, z).
    spacing_xyz: list[float] = [1.0, 1.0, 1.0]
    if "spacings" in header:
        spacing_xyz = [float(s) for s in header["spacings"]]
    elif "space directions" in header:
        dirs = np.asarray(header["space directions"], dtype=np.float64)
        spacing_xyz = [float(np.linalg.norm(r)) if np.all(np.isfinite(r)) else 1.0 for r in dirs]
    if not isinstance(data, np.memmap):
        data = np.ascontiguousarray(data)
    return Volume(data, _spacing(spacing_xyz[::-1], str(path)), path.stem, str(path))


def _read_raw(path: Path) -> Volume:
    side = sidecar_path(path)
    if side is None:
        raise UserError(
            f"raw file '{path}' needs a JSON sidecar ({path.stem}.json or {path.name}.json)"
        )
    try:
        meta = json.loads(side.read_text())
    except (OSError, ValueError) as exc:
        raise UserError(f"cannot read sidecar '{side}': {exc}") from None
    if not isinstance(meta, dict):
        raise UserError(f"sidecar '{side}' must hold a JSON object")
    unknown = set(meta) - {"shape", "dtype", "byteorder", "spacing"}
    if unknown:
        raise UserError(f"sidecar '{side}': unknown field {sorted(unknown)[0]!r}")
    shape = meta.get("shape")
    if (
        not isinstance(shape, list)
        or len(shape) != 3
        or not all(isinstance(n, int) and not isinstance(n, bool) for n in shape)
    ):
        raise UserError(f"sidecar '{side}': shape must be 3 integers [z, y, x], got {shape!r}")
    if min(shape) < 2:
        raise UserError(f"sidecar '{side}': every axis needs at least 2 voxels, got shape {shape}")
    order = meta.get("byteorder", "little")
    if order not in ("little", "big"):
        raise UserError(f"sidecar '{side}': byteorder must be 'little' or 'big', got {order!r}")
    try:
        dtype = np.dtype(str(meta.get("dtype", "")))
    except TypeError:
        raise UserError(f"sidecar '{side}': unknown dtype {meta.get('dtype')!r}") from None
    if dtype.kind not in "iuf":
        raise UserError(f"sidecar '{side}': dtype must be integer or float, got {dtype}")
    dtype = dtype.newbyteorder("<" if order == "little" else ">")
    expected = int(np.prod(shape)) * dtype.itemsize
    actual = path.stat().st_size
    if actual != expected:
        raise UserError(
            f"raw file '{path}' has {actual} bytes but its sidecar's shape {shape} and dtype "
            f"{dtype.name} need {expected}"
        )
    spacing = _spacing(meta.get("spacing", [1.0, 1.0, 1.0]), str(side))
    data = np.memmap(path, dtype=dtype, mode="r", shape=tuple(shape))
    return Volume(data, spacing, path.stem, str(path))

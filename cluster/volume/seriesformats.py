"""Time series stored in one file or store: 4-D HDF5, 4-D NIfTI, OME-Zarr with a
``t`` axis, TIFF hyperstacks with a T axis.

Each opener reads the metadata only and returns a :class:`VolumeSeries` whose
reader opens the file again for each step and reads that step alone; it returns
None where the input holds one 3-D volume (the readers of readers.py and
formats.py take those), and raises :class:`UserError` for a series it cannot
take (a 5-D dataset, several channels, bad times). The format libraries are
imported through :func:`formats.need` (optional extras).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import numpy as np

from cluster.errors import UserError

from . import formats
from .readers import HDF5_CACHE_BYTES, _spacing
from .series import VolumeSeries, check_times, default_times
from .types import FORMAT_NAME


def spaced_times(steps: int, dt: float) -> np.ndarray:
    """0, dt, 2 dt, ... where the format's time step ``dt`` is positive, else 0, 1, 2, ..."""
    times = default_times(steps)
    return times * dt if np.isfinite(dt) and dt > 0 else times


# --------------------------------------------------------------------------- HDF5


def _hdf5_pick(fh: Any, path: Path, dataset: str | None) -> Any:
    """The 4-D dataset of a series file, None for a 3-D input; UserError for 5-D and up."""
    import h5py

    if dataset is not None:
        node = fh.get(dataset)
        if not isinstance(node, h5py.Dataset) or node.ndim < 4:
            return None  # missing or 3-D: the 3-D reader says what is wrong
        chosen = [node]
    else:
        found: dict[int, list[Any]] = {}
        fh.visititems(
            lambda n, obj: (
                found.setdefault(obj.ndim, []).append(obj)
                if isinstance(obj, h5py.Dataset)
                else None
            )
        )
        if found.get(3):
            return None
        chosen = found.get(4) or [d for k, v in sorted(found.items()) if k > 4 for d in v]
        if not chosen:
            return None
        if len(chosen) > 1 and chosen[0].ndim == 4:
            names = ", ".join(d.name.lstrip("/") for d in chosen)
            raise UserError(
                f"HDF5 file '{path}' has several 4-D datasets ({names}); pick one with --dataset"
            )
    node = chosen[0]
    if node.ndim > 4:
        raise UserError(
            f"HDF5 file '{path}': dataset {node.name.lstrip('/')!r} is {node.ndim}-D, shape "
            f"{tuple(node.shape)}; a time series is one 4-D dataset (t, z, y, x)"
        )
    return node


def hdf5_series(path: Path, dataset: str | None) -> VolumeSeries | None:
    """A 4-D ``(t, z, y, x)`` dataset; times from its ``times`` attribute, else 0, 1, 2, ..."""
    import h5py

    try:
        fh = h5py.File(path, "r")
    except OSError:
        return None  # the 3-D reader reports an unreadable file
    with fh:
        if fh.attrs.get("format") == FORMAT_NAME:
            return None
        node = _hdf5_pick(fh, path, dataset)
        if node is None:
            return None
        name = node.name.lstrip("/")
        steps = int(node.shape[0])
        if "times" in node.attrs:
            times = check_times(node.attrs["times"], steps, f"'{path}' dataset {name!r} times")
        else:
            times = default_times(steps)
        sp = node.attrs.get("spacing", fh.attrs.get("spacing", (1.0, 1.0, 1.0)))
        spacing = _spacing(sp, str(path))
        shape = tuple(int(n) for n in node.shape[1:])
        dtype = node.dtype

    def read(i: int) -> np.ndarray:
        try:
            with h5py.File(path, "r", rdcc_nbytes=HDF5_CACHE_BYTES) as f:
                return np.asarray(f[name][i])
        except (OSError, KeyError) as exc:
            raise UserError(f"cannot read dataset {name!r}: {exc}") from None

    return VolumeSeries(
        str(path),
        path.stem,
        shape,  # type: ignore[arg-type]
        dtype,
        spacing,
        times,
        [f"{path}:{name}[{i}]" for i in range(steps)],
        read,
        dataset,
    )


# --------------------------------------------------------------------------- NIfTI


def canonical_axes(nib: Any, img: Any) -> list[int]:
    """For each canonical (RAS+) axis x, y, z: the voxel axis of ``img`` that becomes it."""
    ornt = nib.orientations.io_orientation(img.affine)
    out = [0, 0, 0]
    for j in range(3):
        out[int(ornt[j, 0])] = j
    return out


def nifti_series(path: Path) -> VolumeSeries | None:
    """A 4-D NIfTI image, the fourth axis time; times ``i * pixdim[4]`` when set, else 0, 1, 2, ...

    Each step is reoriented to RAS+ like a 3-D NIfTI volume (formats.py).
    """
    nib = formats.need("nibabel")
    try:
        img = nib.load(str(path))
    except Exception:  # the 3-D reader reports a bad file
        return None
    shape = tuple(int(n) for n in img.shape)
    while len(shape) > 4 and shape[-1] == 1:
        shape = shape[:-1]
    if len(shape) > 4:
        raise UserError(
            f"NIfTI file '{path}' is {len(shape)}-D, shape {shape}; a time series is 4-D "
            "(x, y, z, t)"
        )
    if len(shape) < 4 or shape[3] == 1:
        return None
    steps = shape[3]
    axes = canonical_axes(nib, img)
    zooms = img.header.get_zooms()
    spacing = formats._positive([float(zooms[axes[a]]) for a in (2, 1, 0)], str(path))
    dt = float(zooms[3]) if len(zooms) > 3 else 0.0
    times = spaced_times(steps, dt)
    grid = tuple(shape[axes[a]] for a in (2, 1, 0))

    def read(i: int) -> np.ndarray:
        one = nib.load(str(path))
        canon = nib.as_closest_canonical(one.slicer[..., i])
        return np.ascontiguousarray(np.asanyarray(canon.dataobj).transpose(2, 1, 0))

    name = path.name.removesuffix(".gz").removesuffix(".nii")
    labels = [f"{path}[t={i}]" for i in range(steps)]
    dtype = img.get_data_dtype()
    return VolumeSeries(str(path), name, grid, dtype, spacing, times, labels, read)  # type: ignore[arg-type]


# --------------------------------------------------------------------------- zarr


def _axis_names(ms: dict[str, Any]) -> str:
    out = ""
    for a in ms.get("axes") or []:
        name = str(a.get("name", "") if isinstance(a, dict) else a).lower()
        kind = str(a.get("type", "")).lower() if isinstance(a, dict) else ""
        out += "t" if kind == "time" else (name[:1] if name[:1] in "tczyx" else "?")
    return out


def zarr_series(path: Path, dataset: str | None, level: int | None) -> VolumeSeries | None:
    """An OME-Zarr image whose multiscales axes hold a ``t`` axis (times ``i * scale_t``).

    ``level`` picks the multiscale level (default 0, the finest: a series is read
    step by step, so any level fits). A singleton channel axis is dropped.
    """
    zarr = formats.need("zarr")
    where = str(path)
    try:
        group = zarr.open(where, mode="r")
    except Exception:
        return None
    if not isinstance(group, zarr.Group):
        return None
    ms_list = formats._multiscales(dict(group.attrs))
    if ms_list is None or dataset is not None:
        return None
    ms = ms_list[0]
    axes = _axis_names(ms)
    if "t" not in axes:
        return None
    array_path, scale = formats._pick_level(group, ms, 0 if level is None else level, where)
    node = group[array_path]
    if len(axes) != node.ndim:
        raise UserError(
            f"OME-Zarr '{path}': multiscales lists {len(axes)} axes ({axes}) for a "
            f"{node.ndim}-D array"
        )
    steps = int(node.shape[axes.index("t")])
    if steps == 1:
        return None
    index: list[Any] = []
    for a, n in zip(axes, node.shape, strict=True):
        if a in "zyx":
            index.append(slice(None))
        elif a == "t":
            index.append(None)
        elif n == 1:
            index.append(0)
        else:
            raise UserError(
                f"OME-Zarr '{path}': axis {a!r} has {n} entries; a time series holds one "
                f"channel of (t, z, y, x), axes {axes}"
            )
    spatial = [a for a in axes if a in "zyx"]
    if sorted(spatial) != ["x", "y", "z"]:
        raise UserError(f"OME-Zarr '{path}': a time series needs z, y and x axes, got {axes}")
    order = [spatial.index(a) for a in "zyx"]
    shape = tuple(int(node.shape[axes.index(a)]) for a in "zyx")
    spacing: Any = (1.0, 1.0, 1.0)
    dt = 0.0
    if scale is not None:
        spacing = [scale[axes.index(a)] for a in "zyx"]
        dt = float(scale[axes.index("t")])
    times = spaced_times(steps, dt)
    t_at = axes.index("t")

    def read(i: int) -> np.ndarray:
        arr = zarr.open(where, mode="r")[array_path]
        key = tuple(i if k == t_at else s for k, s in enumerate(index))
        data = np.asarray(arr[key])
        return np.ascontiguousarray(np.transpose(data, order)) if order != [0, 1, 2] else data

    name = path.name.removesuffix("/").split(".")[0]
    labels = [f"{path}/{array_path}[t={i}]" for i in range(steps)]
    return VolumeSeries(
        where,
        name,
        shape,  # type: ignore[arg-type]
        node.dtype,
        formats._positive(spacing, where),
        times,
        labels,
        read,
    )


# --------------------------------------------------------------------------- TIFF


def tiff_series(path: Path) -> VolumeSeries | None:
    """A TIFF hyperstack (ImageJ or OME) whose first axis is T with more than one frame.

    Times ``i * finterval`` (ImageJ) or ``i * TimeIncrement`` (OME) when set,
    else 0, 1, 2, ...; spacing as for a 3-D TIFF (formats.py).
    """
    tifffile = formats.need("tifffile")
    try:
        tf = tifffile.TiffFile(str(path))
    except Exception:
        return None
    with tf:
        series = tf.series[0]
        axes = series.axes.upper()
        shape = tuple(int(n) for n in series.shape)
        if "T" not in axes or shape[axes.index("T")] == 1:
            return None
        if axes[0] != "T":
            raise UserError(f"TIFF file '{path}': the T axis must come first, got axes {axes}")
        if "Z" not in axes or not axes.endswith("YX"):
            raise UserError(
                f"TIFF file '{path}': a time series needs z, y and x axes, got axes {axes}"
            )
        for a, n in zip(axes, shape, strict=True):
            if a not in "TZYX" and n != 1:
                raise UserError(
                    f"TIFF file '{path}': axis {a!r} has {n} entries; a time series holds one "
                    f"channel of (t, z, y, x), axes {axes}"
                )
        steps = shape[0]
        dt = 0.0
        spacing: Any = (1.0, 1.0, 1.0)
        if tf.is_ome:
            spacing = formats._ome_spacing(tf.ome_metadata) or spacing
            dt = _ome_time_increment(tf.ome_metadata)
        elif tf.is_imagej:
            meta = tf.imagej_metadata or {}
            dy = formats._resolution(tf.pages[0], "YResolution") or 1.0
            dx = formats._resolution(tf.pages[0], "XResolution") or 1.0
            spacing = (float(meta.get("spacing", 1.0)), dy, dx)
            dt = float(meta.get("finterval", 0.0) or 0.0)
        dtype = series.dtype
    frame = shape[1:]
    per_frame = int(np.prod(frame[:-2]))
    grid = (shape[axes.index("Z")], shape[-2], shape[-1])
    times = spaced_times(steps, dt)

    def read(i: int) -> np.ndarray:
        with tifffile.TiffFile(str(path)) as f:
            pages = f.asarray(key=range(i * per_frame, (i + 1) * per_frame))
        return np.asarray(pages).reshape(grid)

    labels = [f"{path}[t={i}]" for i in range(steps)]
    return VolumeSeries(
        str(path),
        path.name.split(".")[0],
        grid,
        dtype,
        formats._positive(spacing, str(path)),
        times,
        labels,
        read,
    )


def _ome_time_increment(xml: str | None) -> float:
    try:
        root = ET.fromstring(xml or "")
    except ET.ParseError:
        return 0.0
    for el in root.iter():
        if el.tag.endswith("Pixels"):
            try:
                return float(el.get("TimeIncrement", 0.0))
            except ValueError:
                return 0.0
    return 0.0

"""Readers for the formats of imaging communities: NIfTI, TIFF / OME-TIFF, zarr / OME-Zarr.

Each goes through the library its community uses, installed by an optional
extra; without it the reader raises one :class:`UserError` naming the extra.
Every reader returns ``(z, y, x)`` data and ``(dz, dy, dx)`` spacing.

Orientation (also in the README's format table):

- NIfTI: reoriented to the closest canonical RAS+ orientation, so x runs from
  the subject's left to right, y from posterior to anterior, z from inferior to
  superior; the spacing comes from the header's voxel sizes after reorienting.
- TIFF: pages are z, rows y, columns x, as stored. OME-TIFF axes are read
  from its metadata (singleton T and C dropped).
- zarr / OME-Zarr: OME ``axes`` names map to z, y, x; plain arrays are taken as
  ``(z, y, x)``.
"""

from __future__ import annotations

import importlib
import os
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import numpy as np

from cluster.errors import UserError

from .types import Volume

EXTRAS = {
    "nibabel": ("NIfTI", "nifti"),
    "tifffile": ("TIFF", "tiff"),
    "zarr": ("zarr", "zarr"),
    "pydicom": ("DICOM", "dicom"),
}


def need(module: str) -> Any:
    """Import ``module`` or raise the one-line UserError naming the extra to install."""
    try:
        return importlib.import_module(module)
    except ImportError:
        label, extra = EXTRAS[module]
        raise UserError(
            f"reading {label} needs {module}: pip install 'npr-cluster[{extra}]'"
        ) from None


def _positive(values: Any, where: str) -> tuple[float, float, float]:
    sp = [float(v) for v in values]
    if len(sp) != 3 or not all(np.isfinite(s) and s > 0 for s in sp):
        raise UserError(f"'{where}': spacing must be 3 positive numbers, got {sp}")
    return sp[0], sp[1], sp[2]


# --------------------------------------------------------------------------- NIfTI


def read_nifti(path: Path) -> Volume:
    nib = need("nibabel")
    try:
        img = nib.load(str(path))
    except Exception as exc:  # nibabel raises several types for bad files
        raise UserError(f"cannot read NIfTI file '{path}': {exc}") from None
    if len(img.shape) == 4 and img.shape[3] == 1:
        img = img.slicer[..., 0]
    if len(img.shape) != 3:
        raise UserError(f"NIfTI file '{path}': volume must be 3-D, got shape {img.shape}")
    # Closest RAS+ orientation: voxel axes (i, j, k) become (R, A, S) = (x, y, z).
    canon = nib.as_closest_canonical(img)
    data = np.asanyarray(canon.dataobj)
    zooms = canon.header.get_zooms()[:3]
    spacing = _positive(zooms[::-1], str(path))
    name = path.name.removesuffix(".gz").removesuffix(".nii")
    return Volume(np.ascontiguousarray(data.transpose(2, 1, 0)), spacing, name, str(path))


# --------------------------------------------------------------------------- TIFF


def _by_axes(data: Any, axes: str, where: str) -> tuple[Any, list[int]]:
    """Drop singleton non-spatial axes; return data ordered (z, y, x) and the
    positions the z, y, x axes had in ``axes``."""
    axes = axes.upper()
    keep = []
    index: list[Any] = []
    for i, a in enumerate(axes):
        if a in "ZYX":
            keep.append(a)
            index.append(slice(None))
        elif data.shape[i] == 1:
            index.append(0)
        else:
            raise UserError(
                f"'{where}': axis {a!r} has {data.shape[i]} entries; only one volume "
                f"(one channel, one time point) can be read, axes {axes}"
            )
    if sorted(keep) != ["X", "Y", "Z"]:
        raise UserError(f"'{where}': needs z, y and x axes, got axes {axes}")
    sub = data[tuple(index)] if any(not isinstance(i, slice) for i in index) else data
    order = [keep.index(a) for a in "ZYX"]
    return sub, order


def _ome_spacing(xml: str | None) -> tuple[float, float, float] | None:
    if not xml:
        return None
    try:
        root = ET.fromstring(xml)
    except ET.ParseError:
        return None
    for el in root.iter():
        if el.tag.endswith("Pixels"):
            try:
                return tuple(float(el.get(f"PhysicalSize{a}", 1.0)) for a in "ZYX")  # type: ignore[return-value]
            except ValueError:
                return None
    return None


def _resolution(page: Any, tag: str) -> float | None:
    value = page.tags.get(tag)
    if value is None:
        return None
    num, den = value.value
    return den / num if num else None


def read_tiff(path: Path) -> Volume:
    tifffile = need("tifffile")
    try:
        tf = tifffile.TiffFile(str(path))
    except Exception as exc:
        raise UserError(f"cannot read TIFF file '{path}': {exc}") from None
    with tf:
        series = tf.series[0]
        axes = series.axes
        spacing = None
        if tf.is_ome:
            spacing = _ome_spacing(tf.ome_metadata)
        elif tf.is_imagej:
            meta = tf.imagej_metadata or {}
            dy = _resolution(tf.pages[0], "YResolution") or 1.0
            dx = _resolution(tf.pages[0], "XResolution") or 1.0
            spacing = (float(meta.get("spacing", 1.0)), dy, dx)
        if "Z" not in axes.upper() and len(series.shape) == 3:
            axes = "Z" + axes[-2:]  # a plain page stack: pages are z
        if axes.upper().count("I") == 1 and "Z" not in axes.upper():
            axes = axes.upper().replace("I", "Z")
        try:
            data = tifffile.memmap(str(path), mode="r", series=0)
        except ValueError:  # compressed or not contiguous: read it
            data = series.asarray()
    data, order = _by_axes(data, axes, str(path))
    if order != [0, 1, 2]:
        data = np.ascontiguousarray(np.transpose(data, order))
    spacing = _positive(spacing or (1.0, 1.0, 1.0), str(path))
    name = path.name.split(".")[0]
    return Volume(data, spacing, name, str(path))


TIFF_SUFFIXES = (".tif", ".tiff")


def tiff_slices(folder: Path) -> list[Path]:
    """The folder's TIFF files in natural order (``s2`` before ``s10``); [] if it holds others."""
    import re

    files = [p for p in folder.iterdir() if p.is_file() and not p.name.startswith(".")]
    if not files or any(p.suffix.lower() not in TIFF_SUFFIXES for p in files):
        return []

    def natural(p: Path) -> list[Any]:
        return [int(t) if t.isdigit() else t.lower() for t in re.split(r"(\d+)", p.name)]

    return sorted(files, key=natural)


def read_tiff_folder(folder: Path) -> Volume:
    """A folder of 2-D TIFF slices, one per z, in natural file-name order."""
    tifffile = need("tifffile")
    files = tiff_slices(folder)
    if len(files) < 2:
        raise UserError(f"TIFF folder '{folder}' needs at least 2 slices, found {len(files)}")
    try:
        data = tifffile.TiffSequence(files, pattern=None).asarray()
    except Exception as exc:  # tifffile raises several types for mixed or bad slices
        raise UserError(f"cannot read the TIFF slices in '{folder}': {exc}") from None
    if data.ndim != 3:
        raise UserError(
            f"TIFF folder '{folder}': every slice must be one 2-D grey image, "
            f"got stack shape {data.shape}"
        )
    spacing = (1.0, 1.0, 1.0)
    with tifffile.TiffFile(str(files[0])) as tf:
        page = tf.pages[0]
        dy = _resolution(page, "YResolution") or 1.0
        dx = _resolution(page, "XResolution") or 1.0
        dz = float((tf.imagej_metadata or {}).get("spacing", 1.0)) if tf.is_imagej else 1.0
        spacing = (dz, dy, dx)
    return Volume(data, _positive(spacing, str(folder)), folder.name, str(folder))


# --------------------------------------------------------------------------- zarr


def memory_budget() -> int:
    """Bytes a level may take to count as fitting: half the available memory."""
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE") // 2
    except (ValueError, OSError):
        return 8 << 30


def _multiscales(attrs: dict[str, Any]) -> list[dict[str, Any]] | None:
    ms = attrs.get("multiscales")
    if ms is None and isinstance(attrs.get("ome"), dict):
        ms = attrs["ome"].get("multiscales")  # OME-Zarr 0.5 (zarr v3)
    return ms if isinstance(ms, list) and ms else None


def _scale(transforms: Any) -> list[float] | None:
    for t in transforms or []:
        if isinstance(t, dict) and t.get("type") == "scale":
            return [float(s) for s in t["scale"]]
    return None


def _pick_level(
    group: Any, ms: dict[str, Any], level: int | None, where: str
) -> tuple[str, list[float] | None]:
    datasets = ms.get("datasets") or []
    if not datasets:
        raise UserError(f"OME-Zarr '{where}': multiscales lists no datasets")
    if level is not None:
        if not 0 <= level < len(datasets):
            raise UserError(
                f"OME-Zarr '{where}': --level must be in [0, {len(datasets) - 1}], got {level}"
            )
        chosen = datasets[level]
    else:
        budget = memory_budget()
        fitting = [d for d in datasets if group[d["path"]].nbytes <= budget]
        if not fitting:
            raise UserError(
                f"OME-Zarr '{where}': no level fits in memory ({budget >> 20} MiB); "
                "pick one with --level"
            )
        chosen = fitting[0]  # datasets are listed finest first
    scale = _scale(chosen.get("coordinateTransformations"))
    top = _scale(ms.get("coordinateTransformations"))
    if scale is not None and top is not None:
        scale = [a * b for a, b in zip(scale, top, strict=False)]
    return str(chosen["path"]), scale


def read_zarr(
    path: Path, dataset: str | None = None, level: int | None = None, lazy: bool = False
) -> Volume:
    """A zarr / OME-Zarr array; ``lazy`` leaves a (z, y, x) array on disk, read by slices."""
    zarr = need("zarr")
    where = str(path)
    try:
        node = zarr.open(str(path), mode="r")
    except Exception as exc:
        raise UserError(f"cannot read zarr store '{path}': {exc}") from None
    axes = "ZYX"
    scale: list[float] | None = None
    if isinstance(node, zarr.Group):
        ms = _multiscales(dict(node.attrs))
        if dataset is None and ms is not None:
            dataset, scale = _pick_level(node, ms[0], level, where)
            names = [str(a.get("name", "") if isinstance(a, dict) else a) for a in ms[0]["axes"]]
            axes = "".join(n.upper()[:1] if n.lower() in "zyx" else "T" for n in names)
        elif level is not None:
            raise UserError(f"--level applies to OME-Zarr multiscale stores, not '{path}'")
        if dataset is None:
            arrays = [k for k, v in node.arrays() if v.ndim == 3]
            if len(arrays) != 1:
                raise UserError(
                    f"zarr group '{path}' has {len(arrays)} 3-D arrays "
                    f"({', '.join(sorted(arrays)) or 'none'}); pick one with --dataset"
                )
            dataset = arrays[0]
        try:
            node = node[dataset]
        except KeyError:
            raise UserError(f"zarr group '{path}' has no array named {dataset!r}") from None
    elif level is not None:
        raise UserError(f"--level applies to OME-Zarr multiscale stores, not '{path}'")
    if len(axes) != node.ndim:
        axes = "T" * (node.ndim - 3) + "ZYX"
    data, order = _by_axes(node, axes, where)
    if not (lazy and order == [0, 1, 2] and data is node):
        data = np.asarray(data[...])
    if order != [0, 1, 2]:
        data = np.ascontiguousarray(np.transpose(data, order))
    spacing = (1.0, 1.0, 1.0)
    if scale is not None:
        spatial = [s for a, s in zip(axes, scale, strict=False) if a in "ZYX"]
        spacing = tuple(spatial[i] for i in order)  # type: ignore[assignment]
    name = path.name.removesuffix("/").split(".")[0]
    return Volume(data, _positive(spacing, where), name, where, dataset)

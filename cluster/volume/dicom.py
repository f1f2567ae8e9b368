"""A DICOM series (one folder of single-slice files) through pydicom.

Slices are sorted by their position along the slice normal (row cosine x
column cosine of ImageOrientationPatient), so z runs along the normal, y down
the rows (the column direction) and x along the rows. Each slice's
RescaleSlope / RescaleIntercept is applied. Spacing: PixelSpacing gives (dy,
dx); dz is the distance between neighbouring slice positions, which must be
even: a gap (a missing slice), two slices at one position, several series or
mixed orientations are errors naming what is wrong.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from cluster.errors import UserError

from .formats import need
from .types import Volume

GAP_TOLERANCE = 0.01
"""Largest relative deviation of one slice step from the median step."""


def _headers(folder: Path) -> list[tuple[Path, Any]]:
    pydicom = need("pydicom")
    found = []
    for f in sorted(p for p in folder.iterdir() if p.is_file()):
        try:
            ds = pydicom.dcmread(str(f), stop_before_pixels=True)
        except (pydicom.errors.InvalidDicomError, OSError):
            continue  # DICOMDIR-less folders often hold other files
        if "ImagePositionPatient" in ds and "PixelSpacing" in ds:
            found.append((f, ds))
    if not found:
        raise UserError(f"folder '{folder}' holds no DICOM image slices")
    return found


def _one(values: set[Any], what: str, folder: Path) -> Any:
    if len(values) != 1:
        shown = ", ".join(str(v) for v in sorted(values, key=str)[:4])
        raise UserError(f"DICOM folder '{folder}' mixes {len(values)} {what} ({shown})")
    return next(iter(values))


def read_dicom(folder: Path) -> Volume:
    pydicom = need("pydicom")
    found = _headers(folder)
    _one({str(ds.get("SeriesInstanceUID", "")) for _, ds in found}, "series", folder)
    _one(
        {tuple(round(float(v), 4) for v in ds.ImageOrientationPatient) for _, ds in found},
        "slice orientations",
        folder,
    )
    orient = [float(v) for v in found[0][1].ImageOrientationPatient]
    rows, cols = _one({(int(ds.Rows), int(ds.Columns)) for _, ds in found}, "slice sizes", folder)
    dy, dx = _one(
        {tuple(float(v) for v in ds.PixelSpacing) for _, ds in found}, "pixel spacings", folder
    )
    normal = np.cross(np.asarray(orient[:3]), np.asarray(orient[3:]))
    pos = np.array([float(np.dot(normal, ds.ImagePositionPatient)) for _, ds in found])
    order = np.argsort(pos, kind="stable")
    pos = pos[order]
    if len(found) < 2:
        raise UserError(f"DICOM folder '{folder}' has only one slice")
    steps = np.diff(pos)
    if np.any(steps < 1e-6):
        i = int(np.argmin(steps))
        raise UserError(
            f"DICOM folder '{folder}': two slices at position {pos[i]:g} along the normal "
            "(duplicate slices or several series)"
        )
    dz = float(np.median(steps))
    bad = np.flatnonzero(np.abs(steps - dz) > GAP_TOLERANCE * dz)
    if bad.size:
        i = int(bad[0])
        missing = round(steps[i] / dz) - 1
        what = f"{missing} missing slice(s)" if missing >= 1 else "uneven slice spacing"
        raise UserError(
            f"DICOM folder '{folder}': {what} between positions {pos[i]:g} and {pos[i + 1]:g} "
            f"(step {steps[i]:g}, expected {dz:g})"
        )
    slopes, intercepts = [], []
    data = None
    for z, k in enumerate(order):
        path = found[k][0]
        try:
            ds = pydicom.dcmread(str(path))
            pixels = ds.pixel_array
        except Exception as exc:  # pydicom raises several types for bad pixel data
            raise UserError(f"cannot read pixels of DICOM file '{path}': {exc}") from None
        if data is None:
            data = np.empty((len(order), rows, cols), dtype=pixels.dtype)
        data[z] = pixels
        slopes.append(float(ds.get("RescaleSlope", 1.0)))
        intercepts.append(float(ds.get("RescaleIntercept", 0.0)))
    assert data is not None
    data = _rescale(data, np.asarray(slopes), np.asarray(intercepts))
    return Volume(data, (dz, dy, dx), folder.name, str(folder))


def _rescale(data: np.ndarray, slopes: np.ndarray, intercepts: np.ndarray) -> np.ndarray:
    """Modality values: integers stay integers (int16 when they fit) when every
    slope is 1 and every intercept whole; anything else becomes float32."""
    if np.all(slopes == 1) and np.all(intercepts == np.round(intercepts)):
        whole = data.astype(np.int32) + intercepts.astype(np.int32)[:, None, None]
        lo, hi = int(whole.min()), int(whole.max())
        info = np.iinfo(np.int16)
        return whole.astype(np.int16) if info.min <= lo and hi <= info.max else whole
    scaled = data.astype(np.float32) * slopes.astype(np.float32)[:, None, None]
    return scaled + intercepts.astype(np.float32)[:, None, None]

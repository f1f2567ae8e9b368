"""``open_series()``: tell a time series from one 3-D volume, and open it.

::

    SOURCE                                   opener                  times
    file.h5 with one 4-D (t, z, y, x) set    seriesformats.hdf5      its `times` attribute
    file.nii[.gz], 4-D                       seriesformats.nifti     i * pixdim[4]
    store.zarr, OME axes with t              seriesformats.zarr      i * the t scale
    file.tif, hyperstack with T first        seriesformats.tiff      i * finterval
    FOLDER of 3-D files / 'dir/step*.h5'     folder_series           times.json / times.txt
    builtin:series@N:T                       builtin_series          0, 1, 2, ...

    (times default to 0, 1, 2, ... where the source gives none)

Code that takes one 3-D volume goes through :func:`load_volume`, which refuses
a series with one line (:func:`cluster.volume.series.not_supported`).
"""

from __future__ import annotations

import glob
import json
from pathlib import Path
from typing import Any

import numpy as np

from cluster.errors import UserError

from . import formats
from .phantom import SERIES_DEFAULT_SIZE, SERIES_DEFAULT_STEPS, series_step
from .readers import BUILTIN_PREFIX, MAX_BUILTIN_SIZE, detect_kind, is_builtin, load
from .series import VolumeSeries, check_step, check_times, default_times, natural_key, not_supported
from .seriesformats import canonical_axes, hdf5_series, nifti_series, tiff_series, zarr_series
from .types import Volume

SERIES_BUILTIN = "series"
MAX_BUILTIN_STEPS = 100_000
STEP_SUFFIXES = (".h5", ".hdf5", ".hdf", ".nrrd", ".nhdr", ".nii", ".nii.gz", ".tif", ".tiff")
"""File names a series folder's steps may have (besides ``.raw`` with a JSON
sidecar and ``.zarr`` stores)."""
TIMES_FILES = ("times.json", "times.txt")
GLOB_CHARS = "*?["


def open_series(
    source: str | Path, dataset: str | None = None, level: int | None = None
) -> VolumeSeries | None:
    """The time series ``source`` holds, or None where it holds one 3-D volume
    (or is not there: :func:`cluster.volume.load` says what is wrong).

    Reads metadata only (file headers, a folder's listing); no step's voxels.
    """
    if is_builtin(source):
        text = str(source)
        if text[len(BUILTIN_PREFIX) :].partition("@")[0] != SERIES_BUILTIN:
            return None
        return builtin_series(text)
    text = str(source)
    path = Path(text)
    if not path.exists():
        return glob_series(text, dataset, level) if any(c in text for c in GLOB_CHARS) else None
    kind = detect_kind(path)
    if kind == "hdf5":
        return hdf5_series(path, dataset)
    if kind == "nifti":
        return nifti_series(path)
    if kind == "zarr":
        return zarr_series(path, dataset, level)
    if kind == "tiff":
        return tiff_series(path)
    if path.is_dir():
        return folder_series(path, dataset, level)
    return None


def load_volume(
    source: str | Path,
    dataset: str | None = None,
    progress: bool = False,
    level: int | None = None,
    lazy: bool = False,
) -> Volume:
    """:func:`cluster.volume.load` for code that takes one 3-D volume: a time series
    is refused with one line saying so (never one of its steps taken silently)."""
    found = open_series(source, dataset, level)
    if found is not None:
        raise UserError(not_supported(found))
    return load(source, dataset=dataset, progress=progress, level=level, lazy=lazy)


# --------------------------------------------------------------------------- built-in


def parse_series_builtin(name: str) -> tuple[int, int]:
    """``builtin:series[@N[:T]]`` -> (N, T); UserError naming the bad field."""
    body = str(name)[len(BUILTIN_PREFIX) :]
    _, _, spec = body.partition("@")
    size_text, _, steps_text = spec.partition(":")
    size, steps = SERIES_DEFAULT_SIZE, SERIES_DEFAULT_STEPS
    for label, text, low, high in (
        ("size N", size_text, 2, MAX_BUILTIN_SIZE),
        ("step count T", steps_text, 1, MAX_BUILTIN_STEPS),
    ):
        if not text:
            continue
        try:
            value = int(text)
        except ValueError:
            raise UserError(
                f"built-in series {name!r}: the {label} must be an integer, got {text!r} "
                "(builtin:series@N:T)"
            ) from None
        if not low <= value <= high:
            raise UserError(
                f"built-in series {name!r}: the {label} must be in [{low}, {high}], got {value}"
            )
        if label == "size N":
            size = value
        else:
            steps = value
    return size, steps


def builtin_series(name: str) -> VolumeSeries:
    """``builtin:series@N:T``: the moving, merging and splitting blobs of phantom.py."""
    size, steps = parse_series_builtin(name)
    canonical = f"{BUILTIN_PREFIX}{SERIES_BUILTIN}@{size}:{steps}"

    def read(i: int) -> np.ndarray:
        return series_step(size, i, steps)

    return VolumeSeries(
        canonical,
        canonical,
        (size, size, size),
        np.dtype(np.uint16),
        (1.0, 1.0, 1.0),
        default_times(steps),
        [f"{canonical} step {i}" for i in range(steps)],
        read,
    )


# --------------------------------------------------------------------------- folders


def _nhdr_data_files(files: list[Path]) -> set[Path]:
    """The detached data files named by the ``.nhdr`` headers among ``files``."""
    import nrrd

    out: set[Path] = set()
    for p in files:
        if p.name.lower().endswith(".nhdr"):
            try:
                header = nrrd.read_header(str(p))
            except Exception:  # a bad header: its step's read reports it
                continue
            if "data file" in header:
                out.add((p.parent / str(header["data file"])).resolve())
    return out


def _is_step_file(p: Path) -> bool:
    name = p.name.lower()
    if p.is_dir():
        return name.endswith(".zarr")
    return name.endswith(STEP_SUFFIXES) or name.endswith(".raw")


def _split_entries(entries: list[Path]) -> tuple[list[Path], list[Path]]:
    """(step files, other files) of a listing; JSON sidecars and times files are neither."""
    data_files = _nhdr_data_files(entries)
    steps: list[Path] = []
    others: list[Path] = []
    for p in entries:
        name = p.name.lower()
        if p.name.startswith(".") or p.name in TIMES_FILES or p.resolve() in data_files:
            continue
        if name.endswith(".json") and not p.is_dir():
            continue  # the sidecar of a .raw step
        (steps if _is_step_file(p) else others).append(p)
    return steps, others


def _tiff_is_volume(path: Path) -> bool:
    """Whether a TIFF file holds more than one page of its image (a 3-D stack)."""
    tifffile = formats.need("tifffile")
    try:
        with tifffile.TiffFile(str(path)) as tf:
            return sum(1 for n in tf.series[0].shape if n > 1) >= 3
    except Exception:
        return False


def folder_series(folder: Path, dataset: str | None, level: int | None) -> VolumeSeries | None:
    """A folder of 3-D volume files, one step each in natural name order; None for a
    folder that holds one volume (DICOM slices, 2-D TIFF slices)."""
    entries = sorted(folder.iterdir(), key=lambda p: natural_key(p.name))
    steps, others = _split_entries(entries)
    if not steps:
        return None
    tiffs = all(p.name.lower().endswith((".tif", ".tiff")) for p in steps)
    if tiffs and not _tiff_is_volume(steps[0]):
        return None  # a stack of 2-D slices: one volume (formats.read_tiff_folder)
    if others:
        raise UserError(
            f"series folder '{folder}': '{others[0].name}' is not a 3-D volume file "
            "(a series folder holds only volume files, their sidecars and times.json or "
            "times.txt)"
        )
    times = _sidecar_times(folder, len(steps))
    return _files_series(str(folder), folder.name, steps, times, dataset, level)


def glob_series(pattern: str, dataset: str | None, level: int | None) -> VolumeSeries:
    """The volume files that match ``pattern``, one step each in natural path order."""
    matches = [Path(m) for m in glob.glob(pattern)]
    steps, _ = _split_entries(matches)
    steps.sort(key=lambda p: natural_key(str(p)))
    if not steps:
        raise UserError(f"no volume files match '{pattern}'")
    parents = {p.parent for p in steps}
    times = _sidecar_times(parents.pop(), len(steps)) if len(parents) == 1 else None
    name = Path(pattern).parent.name or Path(pattern).stem
    return _files_series(pattern, name, steps, times, dataset, level)


def _sidecar_times(folder: Path, steps: int) -> np.ndarray | None:
    """Times from ``times.json`` (a JSON list of numbers) or ``times.txt`` (numbers
    separated by white space), one per step; None when neither exists."""
    found = [folder / n for n in TIMES_FILES if (folder / n).is_file()]
    if not found:
        return None
    if len(found) > 1:
        raise UserError(f"series folder '{folder}' has both times.json and times.txt; keep one")
    side = found[0]
    try:
        text = side.read_text()
    except OSError as exc:
        raise UserError(f"cannot read '{side}': {exc.strerror}") from None
    values: Any
    if side.suffix == ".json":
        try:
            values = json.loads(text)
        except ValueError as exc:
            raise UserError(f"'{side}' is not valid JSON: {exc}") from None
        if not isinstance(values, list) or not all(
            isinstance(v, int | float) and not isinstance(v, bool) for v in values
        ):
            raise UserError(f"'{side}' must hold a JSON list of numbers, one time per step")
    else:
        values = []
        for k, word in enumerate(text.split()):
            try:
                values.append(float(word))
            except ValueError:
                raise UserError(f"'{side}': time {k} is {word!r}, not a number") from None
    return check_times(values, steps, f"'{side}'")


def _step_args(kind: str, dataset: str | None, level: int | None) -> dict[str, Any]:
    """The ``load`` arguments of a step file of ``kind``: the ones its format takes."""
    return {
        "dataset": dataset if kind in ("hdf5", "zarr") else None,
        "level": level if kind == "zarr" else None,
    }


def _close(vol: Volume) -> None:
    """Close the HDF5 file a lazily read volume holds open."""
    handle = getattr(getattr(vol.data, "file", None), "close", None)
    if callable(handle):
        handle()


def _probe(path: Path, kind: str, args: dict[str, Any]) -> tuple[Any, Any, Any]:
    """(shape, dtype, spacing or None) of one step file of ``kind``, from its header
    where the format allows; spacing None where that would read the voxels."""
    if kind == "nifti":
        nib = formats.need("nibabel")
        img = nib.load(str(path))
        shape = tuple(int(n) for n in img.shape)
        if len(shape) == 4 and shape[3] == 1:
            shape = shape[:3]
        if len(shape) != 3:
            raise UserError(f"volume must be 3-D, got shape {shape}")
        axes = canonical_axes(nib, img)
        return tuple(shape[axes[a]] for a in (2, 1, 0)), img.get_data_dtype(), None
    if kind == "tiff":
        tifffile = formats.need("tifffile")
        with tifffile.TiffFile(str(path)) as tf:
            s = tf.series[0]
            if len(s.shape) == 3 and set(s.axes.upper()) <= set("ZIQYX"):
                return tuple(int(n) for n in s.shape), s.dtype, None
    if kind == "nrrd":
        import nrrd

        header = nrrd.read_header(str(path))
        if header.get("encoding") != "raw" and int(header.get("dimension", 0)) == 3:
            shape = tuple(int(n) for n in header["sizes"])[::-1]
            return shape, np.dtype(nrrd.reader._determine_datatype(header)), None
    vol = load(path, lazy=True, **args)
    try:
        return tuple(int(n) for n in vol.data.shape), vol.data.dtype, vol.spacing_zyx
    finally:
        _close(vol)


def _files_series(
    source: str,
    name: str,
    files: list[Path],
    times: np.ndarray | None,
    dataset: str | None,
    level: int | None,
) -> VolumeSeries:
    """One step per file; every file's header is checked against the first's."""
    grid: tuple[Any, Any, Any] | None = None
    args: list[dict[str, Any]] = []
    for i, p in enumerate(files):
        where = f"step {i} ('{p}')"
        try:
            kind = detect_kind(p)
            args.append(_step_args(kind, dataset, level))
            got = _probe(p, kind, args[i])
        except UserError as exc:
            raise UserError(f"{where}: {exc}") from None
        except Exception as exc:  # the format libraries raise many types for bad files
            raise UserError(f"{where}: cannot read it: {exc}") from None
        if grid is None:
            grid = got
            continue
        check_step(got[0], got[1], grid[0], grid[1], where)
        if got[2] is not None and grid[2] is not None and not np.allclose(got[2], grid[2]):
            raise UserError(
                f"{where}: spacing (z, y, x) {tuple(got[2])} differs from step 0's {tuple(grid[2])}"
            )
    assert grid is not None
    spacing = grid[2]
    if spacing is None:
        first = load(files[0], **args[0])
        spacing = first.spacing_zyx
    labels = [str(p) for p in files]

    def read(i: int) -> Volume:
        if not files[i].exists():
            raise UserError("the file is missing")
        return load(files[i], **args[i])

    steps = len(files)
    return VolumeSeries(
        source,
        name,
        grid[0],
        grid[1],
        spacing,
        default_times(steps) if times is None else times,
        labels,
        read,
        dataset,
    )

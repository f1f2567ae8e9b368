"""The prepared HDF5 file (layout in docs/format.md): atomic writing, lazy reading."""

from __future__ import annotations

import contextlib
import errno
import json
import os
import re
import shlex
import tempfile
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from cluster.errors import UserError, WriteFailed, check_writable

if TYPE_CHECKING:
    import h5py

from .h5files import HeldWrites, Padded
from .joint import DATASET as JOINT_DATASET
from .joint import counted, zero_counts
from .types import FORMAT_NAME, FORMAT_VERSION, Brick, Prepared, VolumeMeta

COMPRESSION = "lzf"
_META_ARRAYS = (
    "levels",
    "thresholds",
    "directions",
    "histogram",
    "histogram_edges",
    "index_histogram",
)
_BRICK_VOLUMES = ("scalar", "direction", "magnitude")
#: Root ``kind`` attribute and ``format_version`` of a prepared time series
#: (cluster/volume/series_file.py); a 3-D prepared file has no ``kind``.
SERIES_KIND = "series"
SERIES_FORMAT_VERSION = 2


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """A temporary name in the same folder, renamed to ``path`` only on success.

    A folder that is gone raises FileNotFoundError (the commands checked it at
    start, so it went away meanwhile); other unwritable outputs: UserError.
    """
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise FileNotFoundError(errno.ENOENT, os.strerror(errno.ENOENT), str(folder))
    check_writable(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        os.replace(tmp_path, path)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp_path.unlink()
        raise


def _write_meta(fh: h5py.File, meta: VolumeMeta) -> None:
    fh.attrs["format"] = FORMAT_NAME
    fh.attrs["format_version"] = meta.format_version
    for key in ("shape_zyx", "spacing_zyx", "value_range", "world_size_xyz"):
        fh.attrs[key] = np.asarray(getattr(meta, key))
    for key in ("dtype", "name", "source"):
        fh.attrs[key] = str(getattr(meta, key))
    fh.attrs["dataset"] = "" if meta.dataset is None else meta.dataset
    for key in ("magnitude_scale", "dref", "radius", "scale", "mse_lloyd_max", "mse_uniform"):
        fh.attrs[key] = float(getattr(meta, key))
    fh.attrs["workers"] = int(meta.workers)
    fh.attrs["brick"] = int(meta.brick)
    if meta.brick_request:
        fh.attrs["brick_request"] = str(meta.brick_request)
    if meta.memory_per_worker:
        fh.attrs["memory_per_worker"] = int(meta.memory_per_worker)
    if meta.curvature:
        fh.attrs["curvature"] = True
    if meta.pyramid:
        fh.attrs["pyramid_levels"] = int(meta.pyramid)
    fh.attrs["tree"] = json.dumps(meta.tree)
    fh.attrs["bricks"] = json.dumps(meta.bricks)
    group = fh.create_group("meta")
    for key in _META_ARRAYS:
        group.create_dataset(key, data=np.asarray(getattr(meta, key)))


def _write_brick(fh: h5py.File, brick: Brick) -> None:
    group = fh.create_group(f"bricks/{brick.index}")
    _write_texels(group, brick)
    for k, level in enumerate(brick.levels, 1):  # the pyramid (cluster.volume.pyramid)
        _write_texels(group.create_group(f"levels/{k}"), level)


def _write_texels(group: Any, brick: Brick) -> None:
    """One level of a brick: its texel volumes, block summaries and geometry."""
    bz, by, bx = brick.scalar.shape
    chunks = (min(bz, 32), by, bx)
    for key in _BRICK_VOLUMES:
        group.create_dataset(key, data=getattr(brick, key), chunks=chunks, compression=COMPRESSION)
    if brick.curvature is not None:
        group.create_dataset(
            "curvature", data=brick.curvature, chunks=chunks + (3,), compression=COMPRESSION
        )
    group.create_dataset("block_min", data=brick.block_min)
    group.create_dataset("block_max", data=brick.block_max)
    for key in ("origin_xyz", "step_xyz", "lo_xyz", "hi_xyz"):
        group.attrs[key] = np.asarray(getattr(brick, key), dtype=np.float64)


def write_bricks(path: str | Path, meta: VolumeMeta, bricks: Iterable[Brick]) -> Path:
    """Write meta and bricks (consumed one at a time) atomically to ``path``.

    The file is written under a temporary name in the same folder, closed,
    synced and renamed to ``path`` only when complete: a failure leaves no
    partial file and an existing ``path`` as it was. A write the machine
    refuses (a full disk, an I/O error, the folder removed meanwhile) raises
    :class:`WriteFailed` (exit 1) naming ``path`` and the cause.
    """
    path = Path(path)
    with held_hdf5(path) as (fh, target):
        _write_meta(fh, meta)
        target.check()
        count = 0
        joint = zero_counts()
        for brick in counted(bricks, joint):
            if len(brick.levels) != meta.pyramid:
                raise RuntimeError(
                    f"brick {brick.index}: {len(brick.levels)} levels, meta asks {meta.pyramid}"
                )
            _write_brick(fh, brick)
            del brick  # before the next one is computed
            target.check()
            count += 1
        if count != len(meta.bricks):
            raise RuntimeError(f"wrote {count} bricks, meta lists {len(meta.bricks)}")
        fh["meta"].create_dataset(JOINT_DATASET, data=joint, compression=COMPRESSION)
        target.check()
    return path


@contextlib.contextmanager
def held_hdf5(path: Path) -> Iterator[tuple[Any, HeldWrites]]:
    """``(h5py.File, HeldWrites)`` of a new HDF5 file written atomically to ``path``
    (:func:`atomic_path`); synced on success. A write the machine refuses raises
    :class:`WriteFailed` naming ``path`` and the cause (:func:`write_failure`)."""
    import h5py

    held: list[HeldWrites] = []
    try:
        with atomic_path(path) as tmp:
            target = HeldWrites(tmp)
            held.append(target)
            try:
                with h5py.File(target, "w") as fh:
                    yield fh, target
                target.sync()
            finally:
                target.close()
    except OSError as exc:
        raise WriteFailed(write_failure(path, exc, held[0] if held else None)) from None


def write_failure(path: Path, exc: OSError, target: HeldWrites | None) -> str:
    """One line: which file could not be written, and why."""
    folder = path.parent if str(path.parent) else Path(".")
    kept = f"'{path}' is left as it was" if path.exists() else "nothing was written"
    if exc.errno == errno.ENOSPC:
        cause = f"no space left on the device of '{folder}'"
    elif exc.errno == errno.EDQUOT:
        cause = f"disk quota exceeded in '{folder}'"
    elif not folder.is_dir():
        cause = f"its folder '{folder}' no longer exists"
    elif target is not None and target.vanished:
        cause = f"its temporary file '{target.path.name}' was removed while it was written"
    else:
        cause = exc.strerror or str(exc)
    return f"cannot write output file '{path}': {cause}; {kept}"


def write_prepared(prepared: Prepared, path: str | Path) -> Path:
    """Write an in-memory :class:`Prepared` to ``path`` (temporary name + rename)."""
    return write_bricks(path, prepared.meta, prepared.bricks)


def is_prepared(path: str | Path) -> bool:
    """True when ``path`` is an HDF5 file marked as a prepared file (a truncated one too:
    :func:`open_prepared` then refuses it, saying how to prepare it again)."""
    import h5py

    try:
        if not h5py.is_hdf5(path):
            return False
        with h5py.File(path, "r") as fh:
            return bool(fh.attrs.get("format") == FORMAT_NAME)
    except OSError as exc:
        cut = truncation(exc)
        return cut is not None and surviving_attrs(path, cut[1]).get("format") == FORMAT_NAME


_TRUNCATED = re.compile(r"truncated file: eof = (\d+),.*stored_eof = (\d+)")


def truncation(exc: OSError) -> tuple[int, int] | None:
    """``(bytes present, bytes written)`` when HDF5 refused a file for being cut short."""
    m = _TRUNCATED.search(str(exc))
    return (int(m.group(1)), int(m.group(2))) if m else None


def surviving_attrs(path: str | Path, size: int) -> dict[str, Any]:
    """The root attributes of a truncated file, read as if it had ``size`` bytes ({} if lost)."""
    import h5py

    try:
        padded = Padded(path, size)
    except OSError:
        return {}
    try:
        with h5py.File(padded, "r") as fh:
            return {k: fh.attrs[k] for k in fh.attrs}
    except (OSError, KeyError, ValueError, TypeError, RuntimeError):
        return {}
    finally:
        padded.close()


def truncated_message(path: Path, present: int, written: int) -> str:
    """One line: the file is cut short, and the command that prepares it again."""
    a = surviving_attrs(path, written)
    if "source" in a and "workers" in a and "brick" in a:
        source, out = shlex.quote(str(a["source"])), shlex.quote(str(path))
        again = f"npr-cluster prep {source} -o {out} --workers {int(a['workers'])}"
        request = str(a.get("brick_request", ""))
        again += f" --brick {request or int(a['brick'])}"
        if request in ("native", "auto") and "memory_per_worker" in a:
            again += f" --memory-per-worker {int(a['memory_per_worker'])}"
        if str(a.get("dataset", "")):
            again += f" --dataset {shlex.quote(str(a['dataset']))}"
    else:
        again = f"npr-cluster prep INPUT -o {shlex.quote(str(path))} --workers P"
    return (
        f"prepared file '{path}' is truncated ({present} of {written} bytes); "
        f"prepare it again: {again}"
    )


class PreparedFile:
    """A prepared file opened lazily: ``.meta`` on open, voxels only via ``.brick(i)``."""

    #: The layout this class reads: a 3-D file (no root ``kind``) of FORMAT_VERSION.
    KIND = ""
    VERSION = FORMAT_VERSION

    def __init__(self, path: str | Path) -> None:
        import h5py

        self.path = Path(path)
        if not self.path.is_file():
            raise UserError(f"prepared file '{self.path}' not found")
        try:
            self._fh: Any = h5py.File(self.path, "r")
        except OSError as exc:
            cut = truncation(exc)
            if cut is not None:
                raise UserError(truncated_message(self.path, *cut)) from None
            raise UserError(f"cannot read prepared file '{self.path}': {exc}") from None
        try:
            self.meta = self._read_meta()
            self._check_pyramid()
        except UserError:
            self.close()
            raise
        except (KeyError, ValueError, TypeError) as exc:
            self.close()
            raise UserError(f"prepared file '{self.path}' is damaged: {exc}") from None

    def _read_meta(self) -> VolumeMeta:
        a = self._fh.attrs
        if a.get("format") != FORMAT_NAME:
            raise UserError(f"'{self.path}' is not a prepared file (no format={FORMAT_NAME!r})")
        kind = str(a.get("kind", ""))
        if kind != self.KIND:
            raise UserError(kind_mismatch(self.path, kind, a))
        version = int(a["format_version"])
        if version != self.VERSION:
            raise UserError(
                f"prepared file '{self.path}' has format_version {version}, "
                f"this program reads {self.VERSION}; prepare it again"
            )
        arrays = {k: self._fh["meta"][k][()] for k in _META_ARRAYS}
        joint = self._fh["meta"].get(JOINT_DATASET)  # absent: prepared without it
        dataset = str(a["dataset"]) or None

        def t(key: str, kind: type = float) -> tuple[Any, ...]:
            return tuple(kind(v) for v in a[key])

        return VolumeMeta(
            format_version=version,
            shape_zyx=t("shape_zyx", int),
            spacing_zyx=t("spacing_zyx"),
            dtype=str(a["dtype"]),
            value_range=t("value_range"),
            levels=arrays["levels"],
            magnitude_scale=float(a["magnitude_scale"]),
            directions=arrays["directions"],
            histogram=arrays["histogram"],
            histogram_edges=arrays["histogram_edges"],
            index_histogram=arrays["index_histogram"],
            world_size_xyz=t("world_size_xyz"),
            dref=float(a["dref"]),
            radius=float(a["radius"]),
            workers=int(a["workers"]),
            brick=int(a["brick"]),
            brick_request=str(a.get("brick_request", "")),
            memory_per_worker=int(a.get("memory_per_worker", 0)),
            curvature=bool(a.get("curvature", False)),
            pyramid=int(a.get("pyramid_levels", 0)),
            tree=json.loads(a["tree"]),
            bricks=json.loads(a["bricks"]),
            thresholds=arrays["thresholds"],
            scale=float(a["scale"]),
            mse_lloyd_max=float(a["mse_lloyd_max"]),
            mse_uniform=float(a["mse_uniform"]),
            name=str(a["name"]),
            source=str(a["source"]),
            dataset=dataset,
            histogram2d=None if joint is None else np.asarray(joint[()], dtype=np.int64),
        )

    def _check_pyramid(self) -> None:
        """Every brick holds every level the root's ``pyramid_levels`` names (else UserError)."""
        for i in range(len(self.meta.bricks)):
            for k in range(1, self.meta.pyramid + 1):
                if f"bricks/{i}/levels/{k}/scalar" not in self._fh:
                    raise UserError(
                        f"prepared file '{self.path}' is damaged: its pyramid has "
                        f"{self.meta.pyramid} levels but brick {i} lacks level {k}; "
                        "prepare it again"
                    )

    def brick(self, i: int, levels: bool = False) -> Brick:
        """Read brick ``i`` only (with its coarser levels when ``levels`` and the file has them)."""
        if not 0 <= i < self.meta.workers:
            raise UserError(f"brick index must be in [0, {self.meta.workers - 1}], got {i}")
        brick = self._texels(i)
        if levels:
            brick.levels = [self._texels(i, k) for k in range(1, self.meta.pyramid + 1)]
        return brick

    def _texels(self, i: int, level: int = 0) -> Brick:
        """Brick ``i`` at one level of its pyramid (0: the brick itself)."""
        try:
            g = self._fh[f"bricks/{i}/levels/{level}" if level else f"bricks/{i}"]
            return Brick(
                index=i,
                scalar=g["scalar"][()],
                direction=g["direction"][()],
                magnitude=g["magnitude"][()],
                origin_xyz=np.asarray(g.attrs["origin_xyz"]),
                step_xyz=np.asarray(g.attrs["step_xyz"]),
                lo_xyz=np.asarray(g.attrs["lo_xyz"]),
                hi_xyz=np.asarray(g.attrs["hi_xyz"]),
                block_min=g["block_min"][()],
                block_max=g["block_max"][()],
                curvature=g["curvature"][()] if "curvature" in g else None,
            )
        except (OSError, KeyError, ValueError, TypeError) as exc:
            # h5py reports bad compressed chunks or missing objects this way.
            at = f" level {level}" if level else ""
            raise UserError(
                f"prepared file '{self.path}' is damaged: cannot read brick {i}{at}: {exc}"
            ) from None

    def close(self) -> None:
        """Close the file (idempotent)."""
        fh, self._fh = getattr(self, "_fh", None), None
        if fh is not None:
            fh.close()

    release = close

    def __enter__(self) -> PreparedFile:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def kind_mismatch(path: Path, kind: str, attrs: Any) -> str:
    """One line: a series opened as a 3-D file, or a 3-D file opened as a series."""
    if kind == SERIES_KIND:
        return (
            f"'{path}' is a prepared time series of {int(attrs.get('steps', 0))} steps, "
            "not one 3-D volume; read it with cluster.volume.open_prepared_series "
            "(render FILE --time T renders a step, serve FILE plays it)"
        )
    if not kind:
        return f"'{path}' is a prepared 3-D volume, not a time series; read it with open_prepared"
    return f"prepared file '{path}' holds {kind!r}, which this program does not read"


def open_prepared(path: str | Path) -> PreparedFile:
    """Open a prepared file: reads the meta now, voxels only through ``.brick(i)``."""
    return PreparedFile(path)

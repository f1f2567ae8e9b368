"""The prepared HDF5 file (layout in docs/format.md): atomic writing, lazy reading."""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from cluster.errors import UserError, check_writable

if TYPE_CHECKING:
    import h5py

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


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """A temporary name in the same folder, renamed to ``path`` only on success."""
    path = check_writable(path)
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
    fh.attrs["tree"] = json.dumps(meta.tree)
    fh.attrs["bricks"] = json.dumps(meta.bricks)
    group = fh.create_group("meta")
    for key in _META_ARRAYS:
        group.create_dataset(key, data=np.asarray(getattr(meta, key)))


def _write_brick(fh: h5py.File, brick: Brick) -> None:
    group = fh.create_group(f"bricks/{brick.index}")
    b = brick.scalar.shape[0]
    chunks = (min(b, 32), b, b)
    for key in _BRICK_VOLUMES:
        group.create_dataset(key, data=getattr(brick, key), chunks=chunks, compression=COMPRESSION)
    group.create_dataset("block_min", data=brick.block_min)
    group.create_dataset("block_max", data=brick.block_max)
    for key in ("origin_xyz", "step_xyz", "lo_xyz", "hi_xyz"):
        group.attrs[key] = np.asarray(getattr(brick, key), dtype=np.float64)


def write_bricks(path: str | Path, meta: VolumeMeta, bricks: Iterable[Brick]) -> Path:
    """Write meta and bricks (consumed one at a time) atomically to ``path``."""
    import h5py

    path = Path(path)
    try:
        with atomic_path(path) as tmp:
            with h5py.File(tmp, "w") as fh:
                _write_meta(fh, meta)
                count = 0
                for brick in bricks:
                    _write_brick(fh, brick)
                    count += 1
                if count != len(meta.bricks):
                    raise RuntimeError(f"wrote {count} bricks, meta lists {len(meta.bricks)}")
    except OSError as exc:
        raise UserError(f"cannot write output file '{path}': {exc}") from None
    return path


def write_prepared(prepared: Prepared, path: str | Path) -> Path:
    """Write an in-memory :class:`Prepared` to ``path`` (temporary name + rename)."""
    return write_bricks(path, prepared.meta, prepared.bricks)


def is_prepared(path: str | Path) -> bool:
    """True when ``path`` is an HDF5 file marked as a prepared file."""
    import h5py

    try:
        if not h5py.is_hdf5(path):
            return False
        with h5py.File(path, "r") as fh:
            return bool(fh.attrs.get("format") == FORMAT_NAME)
    except OSError:
        return False


class PreparedFile:
    """A prepared file opened lazily: ``.meta`` on open, voxels only via ``.brick(i)``."""

    def __init__(self, path: str | Path) -> None:
        import h5py

        self.path = Path(path)
        if not self.path.is_file():
            raise UserError(f"prepared file '{self.path}' not found")
        try:
            self._fh: Any = h5py.File(self.path, "r")
        except OSError as exc:
            raise UserError(f"cannot read prepared file '{self.path}': {exc}") from None
        try:
            self.meta = self._read_meta()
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
        version = int(a["format_version"])
        if version != FORMAT_VERSION:
            raise UserError(
                f"prepared file '{self.path}' has format_version {version}, "
                f"this program reads {FORMAT_VERSION}; prepare it again"
            )
        arrays = {k: self._fh["meta"][k][()] for k in _META_ARRAYS}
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
            tree=json.loads(a["tree"]),
            bricks=json.loads(a["bricks"]),
            thresholds=arrays["thresholds"],
            scale=float(a["scale"]),
            mse_lloyd_max=float(a["mse_lloyd_max"]),
            mse_uniform=float(a["mse_uniform"]),
            name=str(a["name"]),
            source=str(a["source"]),
            dataset=dataset,
        )

    def brick(self, i: int) -> Brick:
        """Read brick ``i`` only."""
        if not 0 <= i < self.meta.workers:
            raise UserError(f"brick index must be in [0, {self.meta.workers - 1}], got {i}")
        try:
            g = self._fh[f"bricks/{i}"]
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
            )
        except (OSError, KeyError, ValueError, TypeError) as exc:
            # h5py reports bad compressed chunks or missing objects this way.
            raise UserError(
                f"prepared file '{self.path}' is damaged: cannot read brick {i}: {exc}"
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


def open_prepared(path: str | Path) -> PreparedFile:
    """Open a prepared file: reads the meta now, voxels only through ``.brick(i)``."""
    return PreparedFile(path)

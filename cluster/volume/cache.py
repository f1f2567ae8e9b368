"""``resolve()``: turn any VOLUME argument into a prepared file, preparing and caching on demand.

Cache folder: ``$NPR_CLUSTER_CACHE``, default ``~/.cache/npr-cluster``. Key:
SHA-256 over the input's bytes (built-ins: their canonical name), the HDF5
dataset name, workers, the brick request (``N``; ``native`` and ``auto`` with
the ``--memory-per-worker`` budget in bytes) and the format version; the file
is named ``NAME-wP-bB-KEY.h5``, ``B`` being ``N``, ``native`` or ``auto``. Concurrent callers (the
ranks of one job) serialise on a lock file, so one prepares and the rest reuse.
Each use marks the file used (its mtime); after a preparation the least
recently used files go until the folder is under its cap. Locks, listing,
clearing and the cap: :mod:`cluster.volume.cachefiles` (``npr-cluster cache``).
"""

from __future__ import annotations

import functools
import hashlib
import re
from collections.abc import Callable
from pathlib import Path

from cluster.errors import UserError

from .bricksize import BrickSize, BrickSpec, brick_count, requested, spec_of
from .cachefiles import cache_dir, evict, lock, max_bytes, touch
from .fileformat import is_prepared, open_prepared
from .prepare import check_params
from .readers import canonical_builtin, is_builtin, load, sidecar_path
from .series import not_supported
from .series_file import is_prepared_series, open_prepared_series
from .series_prep import prepare_series
from .seriesreaders import open_series, parse_series_builtin
from .stream import prepare_file
from .types import FORMAT_VERSION


def _content_hash(path: Path) -> str:
    h = hashlib.sha256()
    files = [path]
    if path.is_dir():  # a zarr store or a DICOM series: every file, named
        files = sorted(f for f in path.rglob("*") if f.is_file())
    else:
        side = sidecar_path(path)
        if side is not None and path.suffix.lower() == ".raw":
            files.append(side)
    for f in files:
        if path.is_dir():
            h.update(str(f.relative_to(path)).encode() + b"\0")
        try:
            with open(f, "rb") as fh:
                for block in iter(functools.partial(fh.read, 1 << 22), b""):
                    h.update(block)
        except OSError as exc:
            raise UserError(f"cannot read input file '{f}': {exc.strerror}") from None
    return h.hexdigest()


def _canonical(name: str) -> str:
    """A built-in's one spelling: ``builtin:phantom@N`` or ``builtin:series@N:T``."""
    if name.startswith("builtin:series"):
        size, steps = parse_series_builtin(name)
        return f"builtin:series@{size}:{steps}"
    return canonical_builtin(name)


def _brick_key(brick: BrickSpec) -> str:
    """``256`` for ``N`` (with or without a budget), ``native;memory=2147483648``."""
    spec = requested(brick)
    if isinstance(spec, BrickSize):
        return f"{spec.request};memory={spec.memory}"
    return str(int(spec))


def _brick_name(brick: BrickSpec) -> str:
    spec = requested(brick)
    return spec.request if isinstance(spec, BrickSize) else str(int(spec))


def _other_leaves(workers: int, bricks: int | None) -> int | None:
    """``bricks`` when it asks for other than one brick per worker (keyed, named), else None."""
    return bricks if bricks is not None and bricks != workers else None


def cache_key(
    volume_arg: str | Path,
    workers: int,
    brick: BrickSpec,
    dataset: str | None = None,
    bricks: int | None = None,
    curvature: bool = False,
) -> str:
    """Hex key of one (input, parameters) pair (``bricks``: leaves, when not one per worker;
    ``curvature``: prepared with per-texel curvatures)."""
    if is_builtin(volume_arg):
        ident = "builtin:" + _canonical(str(volume_arg))
    else:
        path = Path(volume_arg)
        if not path.exists():
            raise UserError(f"input file '{path}' not found")
        ident = "sha256:" + _content_hash(path)
    brick_key = _brick_key(brick)
    text = f"{ident}|dataset={dataset or ''}|workers={workers}|brick={brick_key}|v{FORMAT_VERSION}"
    if (leaves := _other_leaves(workers, bricks)) is not None:
        text += f"|bricks={leaves}"
    if curvature:
        text += "|curvature"
    return hashlib.sha256(text.encode()).hexdigest()[:24]


def cache_path(
    volume_arg: str | Path,
    workers: int,
    brick: BrickSpec,
    dataset: str | None = None,
    bricks: int | None = None,
    curvature: bool = False,
) -> Path:
    if is_builtin(volume_arg):
        stem = _canonical(str(volume_arg)).replace("builtin:", "").replace("@", "-")
    else:
        stem = Path(volume_arg).stem
    stem = re.sub(r"[^A-Za-z0-9_.-]", "_", stem)[:40]
    key = cache_key(volume_arg, workers, brick, dataset, bricks, curvature)
    other = _other_leaves(workers, bricks)
    leaves = (f"x{other}" if other is not None else "") + ("-k" if curvature else "")
    return cache_dir() / f"{stem}-w{workers}{leaves}-b{_brick_name(brick)}-{key}.h5"


__all__ = [
    "cache_dir",
    "cache_key",
    "cache_path",
    "lock",
    "resolve",
    "resolve_series",
    "used",
    "valid",
]


def valid(path: Path, workers: int, series: bool = False) -> bool:
    """Whether ``path`` opens as a prepared file (``series``: a prepared series) of
    ``workers`` bricks."""
    try:
        with (open_prepared_series if series else open_prepared)(path) as pf:
            return bool(pf.meta.workers == workers)
    except UserError:
        return False


def resolve(
    volume_arg: str | Path,
    workers: int,
    brick: BrickSpec = 256,
    progress: bool = True,
    dataset: str | None = None,
    report: Callable[[float | None, str], None] | None = None,
    bricks: int | None = None,
    curvature: bool = False,
) -> Path:
    """A prepared file for ``volume_arg`` with ``workers`` bricks (``bricks``: that many).

    A prepared file is returned as is when it has at least ``workers`` bricks
    (each worker then holds one k-d subtree's bricks); with fewer, its
    original input is prepared again for the brick request the file was
    made for (native stays native; ``brick`` is not used), when that input is
    still known (a built-in or an existing file), else UserError. Any other
    input is prepared into the cache (once; later calls return the cached
    file). ``brick``: ``N`` (an int, or a :class:`BrickSize` of ``N``: the same
    file) or a native / auto :class:`BrickSize` with its budget.
    ``report(fraction, message)`` hears how a preparation goes. A time series
    is refused (UserError). ``bricks`` (``serve --bricks``, at least ``workers``):
    the k-d leaves, the tree cut for ``workers``; a prepared file of another
    count is prepared again from its input. ``curvature``: an input prepared into
    the cache gets per-texel curvatures (a cache file of its own; a prepared file
    is taken as it is).
    """
    check_params(workers, brick)
    leaves = brick_count(workers, bricks)
    series = open_series(volume_arg, dataset)
    if series is not None:
        raise UserError(not_supported(series))
    if not is_builtin(volume_arg):
        path = Path(volume_arg)
        if not path.exists():
            raise UserError(f"volume '{path}' not found")
        if is_prepared(path):
            with open_prepared(path) as pf:
                meta = pf.meta
            if meta.workers == leaves or (bricks is None and meta.workers >= workers):
                return path  # several bricks per worker: as is
            source = meta.source
            if is_builtin(source) or (source and Path(source).exists()):
                spec = spec_of(meta)
                return resolve(source, workers, spec, progress, meta.dataset, report, bricks)
            asked = f"--bricks {bricks}" if bricks is not None else f"{workers} workers"
            raise UserError(
                f"prepared file '{path}' has {meta.workers} bricks but {asked} "
                f"{'was' if bricks is not None else 'were'} asked for, and its input "
                f"'{source}' is not available to prepare it again"
            )
    if report is not None:
        report(None, f"checking the cache for {volume_arg}")
    target = cache_path(volume_arg, workers, brick, dataset, bricks, curvature)
    if used(target, leaves):  # files appear whole (renamed into place): no lock needed
        return target
    with lock(target):
        if used(target, leaves):
            return target
        if report is not None:
            verb = "generating" if is_builtin(volume_arg) else "reading"
            report(None, f"{verb} {volume_arg}")
        volume = load(volume_arg, dataset=dataset, progress=progress, lazy=True)
        spec = requested(brick)
        prepare_file(volume, target, leaves, spec, progress, report, workers, curvature)
    evict(max_bytes(), keep=[target])
    return target


def used(target: Path, workers: int, series: bool = False) -> bool:
    """Whether ``target`` is a valid cache file (``series``: of a prepared series) for
    ``workers``; if so, mark it used now."""
    if target.is_file() and valid(target, workers, series):
        touch(target)
        return True
    return False


def resolve_series(
    volume_arg: str | Path,
    workers: int,
    brick: BrickSpec = 256,
    progress: bool = True,
    dataset: str | None = None,
    report: Callable[[float | None, str], None] | None = None,
    bricks: int | None = None,
) -> Path | None:
    """A prepared series with ``workers`` bricks for a time-series input; None for any other.

    A prepared series is returned as is (its brick count must be ``workers``);
    a series input (built-in, 4-D file, folder) is prepared into the cache
    once, as :func:`resolve` does for a 3-D volume. UserError for a prepared
    series of another brick count, ``bricks`` above ``workers``, or a glob
    (prepare it with ``prep``).
    """

    def one_each() -> None:
        if brick_count(workers, bricks) > workers:
            raise UserError(
                f"--bricks {bricks} with {workers} workers: a time series is served with "
                "one brick per worker (leave --bricks out)"
            )

    if not is_builtin(volume_arg) and Path(volume_arg).is_file() and is_prepared(volume_arg):
        if not is_prepared_series(volume_arg):
            return None
        one_each()
        with open_prepared_series(volume_arg) as ps:
            have = ps.meta.workers
        if have != workers:
            several = ": a series is served with one brick per worker" if have > workers else ""
            raise UserError(
                f"prepared series '{volume_arg}' has {have} bricks but {workers} workers were "
                f"asked for{several} (npr-cluster prep SOURCE -o FILE --workers {workers} "
                "prepares it again)"
            )
        return Path(volume_arg)
    series = open_series(volume_arg, dataset)
    if series is None:
        return None
    one_each()
    if not is_builtin(volume_arg) and not Path(volume_arg).exists():
        raise UserError(
            f"'{volume_arg}' is a pattern of {series.steps} step files: prepare it first "
            f"(npr-cluster prep '{volume_arg}' -o SERIES.h5 --workers {workers})"
        )
    check_params(workers, brick)
    target = cache_path(volume_arg, workers, brick, dataset)
    if used(target, workers, series=True):
        return target
    with lock(target):
        if not used(target, workers, series=True):
            if report is not None:
                report(None, f"preparing the {series.steps} steps of {volume_arg}")
            prepare_series(series, target, workers, brick, progress, report)
    evict(max_bytes(), keep=[target])
    return target

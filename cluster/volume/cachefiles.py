"""The cache folder's files: locks that leave nothing behind, listing, clearing, the cap.

::

    NAME-wP-bB-KEY.h5     a prepared file (cache.py names it; B: N, native or auto);
                          its mtime is "last used"
    NAME-wP-bB-KEY.lock   present only while someone holds it:
                            exclusive  while the file is prepared, checked or removed
                            shared     while a service runs from the file ("in use")
    .NAME-....h5.XXXX.tmp a preparation in progress (renamed into place when done)

**Locks.** ``flock`` on the ``.lock`` file; the last holder removes it (it can
take the lock exclusively only when nobody else holds it), and a taker checks,
once it holds the lock, that the file it locked is still the one at that
path, so a lock file unlinked under a waiter is never trusted. After a clean
exit no lock file is left; one left by a killed process holds no lock, and
``clear`` removes it.

**The cap.** After each preparation the least recently used files are
removed until the folder is under ``NPR_CLUSTER_CACHE_MAX`` (default 10 GiB,
``0`` or ``none``: no cap), never a file in use (its lock is held), the file
just prepared, or one used in the last :data:`FRESH_S` seconds.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import re
import sys
import time
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

from cluster.errors import UserError

#: The size cap's variable, and its default.
MAX_ENV = "NPR_CLUSTER_CACHE_MAX"
DEFAULT_MAX_BYTES = 10 * 1024**3
#: A file used this recently (seconds) is never evicted: the caller that was
#: just handed it has not opened it yet.
FRESH_S = 60.0
#: The name of a prepared file in the cache (cache.cache_path writes it).
PREPARED_NAME = re.compile(r"^.+-w\d+-b(?:\d+|native|auto)-[0-9a-f]{24}\.h5$")
TEMP_NAME = re.compile(r"^\.(?P<target>.+\.h5)\..+\.tmp$")

_UNITS = {"": 1, "b": 1, "k": 1024, "m": 1024**2, "g": 1024**3, "t": 1024**4}
_SECONDS = {"s": 1, "m": 60, "h": 3600, "d": 86400, "w": 7 * 86400}


def cache_dir() -> Path:
    """``$NPR_CLUSTER_CACHE``, default ``~/.cache/npr-cluster``."""
    root = os.environ.get("NPR_CLUSTER_CACHE")
    return Path(root) if root else Path.home() / ".cache" / "npr-cluster"


def parse_size(text: str, what: str) -> int:
    """Bytes of ``10G``, ``500M``, ``1.5GiB``, ``123`` (binary units); UserError naming ``what``."""
    m = re.fullmatch(r"\s*(\d+(?:\.\d+)?)\s*([kmgt]?)(?:i?b)?\s*", text.lower())
    if not m:
        raise UserError(f"{what} must be a size like 10G, 500M or 1024 (bytes), got {text!r}")
    return int(float(m.group(1)) * _UNITS[m.group(2)])


def parse_duration(text: str, what: str) -> float:
    """Seconds of ``7d``, ``12h``, ``30m``, ``45s``, ``2w``; UserError naming ``what``."""
    m = re.fullmatch(r"\s*(\d+(?:\.\d+)?)\s*([smhdw])\s*", text.lower())
    if not m:
        raise UserError(f"{what} must be a duration like 7d, 12h, 30m or 45s, got {text!r}")
    return float(m.group(1)) * _SECONDS[m.group(2)]


def max_bytes() -> int | None:
    """The cap from ``NPR_CLUSTER_CACHE_MAX`` (default 10 GiB); None: no cap."""
    raw = os.environ.get(MAX_ENV, "").strip()
    if not raw:
        return DEFAULT_MAX_BYTES
    if raw.lower() in ("0", "none", "off"):
        return None
    return parse_size(raw, MAX_ENV)


def human(n: float) -> str:
    """``127.0 MiB``: binary units, as the cap is given."""
    for unit in ("B", "KiB", "MiB", "GiB"):
        if abs(n) < 1024:
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024
    return f"{n:.1f} TiB"


def _not_writable(folder: Path, exc: OSError) -> UserError:
    return UserError(
        f"cache folder '{folder}' is not writable ({exc.strerror}); "
        "set NPR_CLUSTER_CACHE to a folder you can write"
    )


def lock_path(path: Path) -> Path:
    return path.with_suffix(".lock")


@contextlib.contextmanager
def _flock(path: Path, shared: bool, wait: bool) -> Iterator[bool]:
    """Hold the lock of ``path``; yields False (holding nothing) when ``wait`` is
    False and someone else holds it. Leaves no lock file when it was the last holder."""
    lp = lock_path(path)
    try:
        lp.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise _not_writable(lp.parent, exc) from None
    mode = (fcntl.LOCK_SH if shared else fcntl.LOCK_EX) | (0 if wait else fcntl.LOCK_NB)
    while True:
        try:
            fd = os.open(lp, os.O_RDWR | os.O_CREAT, 0o666)
        except OSError as exc:
            raise _not_writable(lp.parent, exc) from None
        try:
            fcntl.flock(fd, mode)
        except BlockingIOError:
            os.close(fd)
            yield False
            return
        try:
            same = os.fstat(fd).st_ino == os.stat(lp).st_ino
        except FileNotFoundError:
            same = False
        if same:
            break
        os.close(fd)  # its last holder unlinked it while we waited: lock the new one
    try:
        yield True
    finally:
        _release(fd, lp)


def _release(fd: int, lp: Path) -> None:
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        pass  # still held by others (shared): the last of them removes it
    else:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(lp)
    finally:
        os.close(fd)


@contextlib.contextmanager
def lock(path: Path) -> Iterator[None]:
    """Exclusive: one process prepares (or checks) ``path`` at a time."""
    with _flock(path, shared=False, wait=True):
        yield


@contextlib.contextmanager
def in_use(path: Path) -> Iterator[None]:
    """Shared, for as long as a service uses ``path``: the cap and ``clear`` leave it.

    A file outside the cache folder, or a cache folder this process cannot
    write, is used without the mark (nothing here would remove it anyway).
    """
    with contextlib.ExitStack() as stack:
        if path.parent.resolve() == cache_dir().resolve():
            with contextlib.suppress(UserError):
                stack.enter_context(_flock(path, shared=True, wait=True))
        yield


def held(path: Path) -> bool:
    """Whether someone holds the lock of ``path`` (never creates a lock file)."""
    try:
        fd = os.open(lock_path(path), os.O_RDWR)
    except OSError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    finally:
        os.close(fd)
    return False


def touch(path: Path) -> None:
    """Mark ``path`` used now (its mtime is "last used"); a read-only cache keeps its dates."""
    with contextlib.suppress(OSError):
        os.utime(path)


@dataclass
class Entry:
    """One prepared file of the cache folder."""

    path: Path
    size: int
    last_used: float  # Unix time (the file's mtime)
    what: str  # "builtin:phantom@256, 2 workers, 256^3 bricks"
    in_use: bool


def _describe(path: Path) -> str:
    import h5py

    try:
        with h5py.File(path, "r") as fh:
            a = fh.attrs
            source = str(a.get("source", "")) or "?"
            shape = "x".join(str(int(v)) for v in a.get("shape_zyx", [])[::-1])
            workers, brick = int(a.get("workers", 0)), int(a.get("brick", 0))
            request = str(a.get("brick_request", ""))
            memory = int(a.get("memory_per_worker", 0))
    except (OSError, ValueError, TypeError):
        return "(unreadable: not a prepared file)"
    if request == "native":
        return f"{source} ({shape}), {workers} workers, native bricks"
    if request == "auto":
        return f"{source} ({shape}), {workers} workers, auto bricks ({memory} bytes per worker)"
    return f"{source} ({shape}), {workers} workers, {brick}^3 bricks"


def entries(folder: Path | None = None) -> list[Entry]:
    """The prepared files of the cache folder, least recently used first."""
    folder = folder or cache_dir()
    out = []
    for path in _prepared(folder):
        try:
            st = path.stat()
        except OSError:
            continue
        out.append(Entry(path, st.st_size, st.st_mtime, _describe(path), held(path)))
    return sorted(out, key=lambda e: e.last_used)


def _prepared(folder: Path) -> list[Path]:
    if not folder.is_dir():
        return []
    return [p for p in folder.iterdir() if PREPARED_NAME.match(p.name) and p.is_file()]


def _owner_of(p: Path) -> Path | None:
    """The prepared file a lock or temporary file belongs to (None: not ours)."""
    if p.suffix == ".lock":
        return p.with_suffix(".h5")
    m = TEMP_NAME.match(p.name)
    return p.parent / m.group("target") if m else None


def leftovers(folder: Path | None = None) -> list[Path]:
    """Lock files nobody holds and unfinished temporary files nobody writes."""
    folder = folder or cache_dir()
    if not folder.is_dir():
        return []
    return [p for p in folder.iterdir() if (o := _owner_of(p)) is not None and not held(o)]


def _clean_leftovers(folder: Path) -> None:
    for p in leftovers(folder):
        target = _owner_of(p)
        assert target is not None
        # Under the file's own lock, so no preparation can start meanwhile; a
        # lock file goes when it is released (this being its last holder).
        with _flock(target, shared=False, wait=False) as got:
            if got and p.suffix != ".lock":
                with contextlib.suppress(FileNotFoundError):
                    p.unlink()


def check_writable(folder: Path) -> None:
    """UserError (one line) when the cache folder exists but cannot be changed."""
    if folder.exists() and not folder.is_dir():
        raise UserError(f"cache folder '{folder}' is not a folder (NPR_CLUSTER_CACHE)")
    if folder.is_dir() and not os.access(folder, os.W_OK | os.X_OK):
        raise UserError(
            f"cache folder '{folder}' is not writable; set NPR_CLUSTER_CACHE to a folder "
            "you can write"
        )


def remove(entry: Entry) -> bool:
    """Remove one prepared file unless it is in use now; whether it was removed."""
    with _flock(entry.path, shared=False, wait=False) as got:
        if not got:
            return False
        try:
            entry.path.unlink()
        except FileNotFoundError:
            return False
        except OSError as exc:
            raise _not_writable(entry.path.parent, exc) from None
    return True


def clear(
    older_than_s: float | None = None, folder: Path | None = None
) -> tuple[list[Entry], list[Entry]]:
    """Remove the prepared files (last used more than ``older_than_s`` ago, if given)
    and the leftovers; ``(removed, kept because in use)``."""
    folder = folder or cache_dir()
    check_writable(folder)
    now = time.time()
    removed: list[Entry] = []
    busy: list[Entry] = []
    for e in entries(folder):
        if older_than_s is not None and now - e.last_used < older_than_s:
            continue
        (removed if remove(e) else busy).append(e)
    _clean_leftovers(folder)
    return removed, busy


def evict(
    cap: int | None, keep: Iterable[Path] = (), folder: Path | None = None, quiet: bool = False
) -> list[Entry]:
    """Remove least recently used files until the folder holds at most ``cap`` bytes.

    Never a file in ``keep``, in use, or used in the last :data:`FRESH_S`
    seconds; so the folder may stay above the cap. The removed entries.
    """
    if cap is None:
        return []
    folder = folder or cache_dir()
    kept = {p.resolve() for p in keep}
    files = entries(folder)
    total = sum(e.size for e in files)
    now = time.time()
    removed: list[Entry] = []
    for e in files:  # least recently used first
        if total <= cap:
            break
        if e.path.resolve() in kept or e.in_use or now - e.last_used < FRESH_S:
            continue
        if remove(e):
            total -= e.size
            removed.append(e)
            if not quiet:
                print(
                    f"npr-cluster: cache over its cap ({human(cap)}, {MAX_ENV}): removed "
                    f"{e.path.name} ({human(e.size)}, {e.what})",
                    file=sys.stderr,
                )
    return removed

"""numba's cache of the CPU kernels, dropped when a source they compile from changed.

numba keys a cached kernel on the text of the one file that defines it, not on
the files whose functions it inlines (``inline="always"``) or whose constants
it freezes: after an edit of ``contours.py`` alone, ``kernels.render_rect``
would load the old machine code from the cache. The kernels are cached from
several modules of this package (``kernels``, ``ray``), all compiled from
``kernels`` down, so :func:`drop_stale` keeps one digest of every module the
kernels compile from (``kernels`` and, transitively, each ``cluster`` module it
imports from) beside numba's cache files of this package and, when it differs
or is missing, removes every ``*.nbi`` and ``*.nbc`` of the package's cache
folder (:func:`cluster.numba_cache.drop_stale` does the work). The package's
``__init__`` calls it before the kernels load.

The digest is stored when the sources are read, the kernels compiled later:
:func:`recheck` (after the compile, under the compile lock) removes what this
process wrote if the sources changed meanwhile, so kernels of old sources
never stay in the cache under the new sources' digest.
"""

from __future__ import annotations

from pathlib import Path

from cluster import numba_cache
from cluster.numba_cache import digest, imported_modules, module_file

__all__ = [
    "cache_folder",
    "digest",
    "drop_stale",
    "imported_modules",
    "module_file",
    "recheck",
    "sources",
]

ROOT_MODULE = "cluster.node.cpu.kernels"
DIGEST_NAME = "kernel-sources.sha256"
CACHE_PATTERNS = ("*.nbi", "*.nbc")

# Where the sources are read: the folder that holds the `cluster` package.
_TOP = numba_cache.TOP
# The digest of the sources this process read when it imported the package.
_read: str | None = None


def sources(root: str = ROOT_MODULE) -> dict[str, bytes]:
    """The text of ``root`` and of every ``cluster`` module it imports from, transitively."""
    return numba_cache.sources(root, _TOP)


def cache_folder() -> Path:
    """The folder numba caches this package's kernels in (its locators' choice)."""
    return numba_cache.cache_folder(ROOT_MODULE)


def drop_stale() -> bool:
    """Remove this package's numba cache files if the kernels' sources changed.

    Returns whether the stored digest was missing or different (so the files,
    if any, were removed); False also when anything failed.
    """
    global _read
    try:
        folder = cache_folder()
        _read = digest(sources())
    except Exception:  # no locator for the folder: numba's own check stands alone
        return False
    return numba_cache.drop_stale(
        ROOT_MODULE, folder=folder, digest_name=DIGEST_NAME, patterns=CACHE_PATTERNS, new=_read
    )


def recheck() -> bool:
    """After a compile: if the kernels' sources changed since :func:`drop_stale` read
    them, remove the package's cache files and digest (returns whether it did)."""
    try:
        if _read is None or digest(sources()) == _read:
            return False
        numba_cache.remove(cache_folder(), (*CACHE_PATTERNS, DIGEST_NAME))
        return True
    except Exception:  # as drop_stale: never stops a renderer
        return False

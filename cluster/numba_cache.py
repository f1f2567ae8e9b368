"""numba's cache of a kernel module, dropped when a source it compiles from changed.

numba keys a cached kernel on the text of the one file that defines it, not on
the files whose functions it inlines (``inline="always"``) or whose constants
it freezes: after an edit of ``cluster/style/opacity.py`` alone, the kernels
that compile :func:`~cluster.style.opacity.correct_opacity` in would load the
old machine code from the cache. :func:`drop_stale` keeps a digest of every
module a kernel module compiles from (the root module and, transitively, each
``cluster`` module it imports from) beside numba's cache files, in the folder
numba's own cache locator picks for the root's source folder (under
``NUMBA_CACHE_DIR`` when that is set); when the stored digest differs or is
missing, it removes the cache files and stores the new digest.

By default the digest and the cache files are the root module's own
(``<module>.sources.sha256``; numba names a kernel's files
``<module>.<function>-<line>.py<version>.nbi`` and ``.nbc``), so two kernel
modules of one folder (``cluster/reference/exact_kernel.py`` and
``continuous_kernel.py``) are dropped apart; a package whose cached kernels
are spread over its modules (``cluster.node.cpu``, through
:mod:`cluster.node.cpu.cache_guard`) names one digest and every file of the
folder instead. Callers run it before their kernels are first called (numba
reads its cache on a kernel's first compile, not when it is defined).

Two processes starting at once may both remove and both store (the same
digest, written whole through a rename); a file the other one removed first is
skipped. :func:`drop_stale` never raises: where the folder cannot be found,
read or written (a read-only install), it does nothing and numba's own check
stands alone.
"""

from __future__ import annotations

import hashlib
import os
import re
import tempfile
import types
from collections.abc import Sequence
from pathlib import Path

from numba.core.caching import FunctionCache

_FROM = re.compile(r"^from\s+(cluster(?:\.\w+)*)\s+import\s+(\([^)]*\)|[^\n]*)", re.M)
_IMPORT = re.compile(r"^import\s+(cluster(?:\.\w+)*)", re.M)
_COMMENT = re.compile(r"#[^\n]*")

#: The folder that holds the ``cluster`` package (this file is cluster/numba_cache.py).
TOP = Path(__file__).resolve().parents[1]


def module_file(name: str, top: Path = TOP) -> Path | None:
    """The source file of module ``name`` under ``top`` (this checkout or install), or None."""
    base = top.joinpath(*name.split("."))
    for path in (base.with_suffix(".py"), base / "__init__.py"):
        if path.is_file():
            return path
    return None


def imported_modules(source: str, top: Path = TOP) -> set[str]:
    """The ``cluster`` modules a module's source imports from at its top level.

    ``from cluster.style import spheres`` names the submodule; the package
    itself counts only when a name comes from its ``__init__``. Read from the
    text (formatted imports, one module a statement) rather than a parse: this
    runs on every import of a kernel module.
    """
    source = _COMMENT.sub("", source)
    found = set(_IMPORT.findall(source))
    for module, names in _FROM.findall(source):
        words = [n.split()[0] for n in names.strip("()\n ").split(",") if n.strip()]
        subs = {f"{module}.{w}" for w in words if module_file(f"{module}.{w}", top) is not None}
        found |= subs
        if len(subs) < len(words):
            found.add(module)
    return found


def sources(root: str, top: Path = TOP) -> dict[str, bytes]:
    """The text of ``root`` and of every ``cluster`` module it imports from, transitively.

    This module, which the kernel modules import to call :func:`drop_stale`, is
    not compiled and does not count.
    """
    texts: dict[str, bytes] = {}
    todo = [root]
    while todo:
        name = todo.pop()
        path = module_file(name, top)
        if name in texts or name == __name__ or path is None:
            continue
        texts[name] = path.read_bytes()
        todo.extend(imported_modules(texts[name].decode("utf-8"), top))
    return texts


def digest(texts: dict[str, bytes]) -> str:
    """One hex digest of modules' names and texts (independent of their order)."""
    h = hashlib.sha256()
    for name in sorted(texts):
        h.update(name.encode() + b"\0" + hashlib.sha256(texts[name]).digest())
    return h.hexdigest()


def cache_folder(module: str) -> Path:
    """The folder numba caches the kernels of ``module`` in (its locators' choice)."""
    path = module_file(module)
    if path is None:
        raise FileNotFoundError(f"no source file for {module}")
    # A function "defined" in that file, for the locators (never called or compiled).
    probe = types.FunctionType(compile("", str(path), "exec"), {})
    return Path(FunctionCache(probe).cache_path)


def own_files(module: str) -> tuple[str, tuple[str, ...]]:
    """The digest's file name and the cache files' patterns of ``module``'s kernels alone."""
    stem = module.rpartition(".")[2]
    return f"{stem}.sources.sha256", (f"{stem}.*.nbi", f"{stem}.*.nbc")


def _store(folder: Path, name: str, text: str) -> None:
    fd, tmp = tempfile.mkstemp(dir=folder, prefix=name + ".")
    try:
        with os.fdopen(fd, "w") as f:
            f.write(text + "\n")
        os.chmod(tmp, 0o644)  # (mkstemp makes it 0600: other users of the cache read it)
        os.replace(tmp, folder / name)
    finally:
        Path(tmp).unlink(missing_ok=True)


def remove(folder: Path, patterns: Sequence[str]) -> None:
    """Remove the files of ``folder`` that match any of ``patterns`` (gone ones skipped)."""
    for pattern in patterns:
        for path in folder.glob(pattern):
            path.unlink(missing_ok=True)


def drop_stale(
    root: str,
    *,
    folder: Path | None = None,
    digest_name: str | None = None,
    patterns: Sequence[str] | None = None,
    top: Path = TOP,
    new: str | None = None,
) -> bool:
    """Remove ``root``'s numba cache files if a source its kernels compile from changed.

    ``folder`` defaults to :func:`cache_folder` of ``root``, ``digest_name``
    and ``patterns`` to :func:`own_files` of it; ``top`` is where the sources
    are read; ``new``: their digest, when the caller has it already. Returns
    whether the stored digest was missing or different (so the files, if any,
    were removed); False also when anything failed.
    """
    try:
        own_digest, own_patterns = own_files(root)
        folder = cache_folder(root) if folder is None else folder
        name = own_digest if digest_name is None else digest_name
        if new is None:
            texts = sources(root, top)
            if root not in texts:
                return False
            new = digest(texts)
        try:
            old = (folder / name).read_text().strip()
        except FileNotFoundError:
            old = ""
        if old == new:
            return False
        remove(folder, own_patterns if patterns is None else patterns)
        _store(folder, name, new)
        return True
    except Exception:  # a cache check must never stop the import (read-only install, ...)
        return False

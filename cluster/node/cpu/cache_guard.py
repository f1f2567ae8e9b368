"""numba's cache of the CPU kernels, dropped when a source they compile from changed.

numba keys a cached kernel on the text of the one file that defines it, not on
the files whose functions it inlines (``inline="always"``) or whose constants
it freezes: after an edit of ``contours.py`` alone, ``kernels.render_rect``
would load the old machine code from the cache. :func:`drop_stale` keeps a
digest of every module the kernels compile from (``kernels`` and, transitively,
each ``cluster`` module it imports from) beside numba's cache files of this
package, in the folder numba's own cache locator picks (under
``NUMBA_CACHE_DIR`` when that is set); when the stored digest differs or is
missing, it removes the package's ``*.nbi`` and ``*.nbc`` there and stores the
new digest. The package's ``__init__`` calls it before the kernels load.

Two processes starting at once may both remove and both store (the same
digest, written whole through a rename); a file the other one removed first is
skipped. It never raises: where the folder cannot be found, read or written (a
read-only install), it does nothing and numba's own check stands alone.
"""

from __future__ import annotations

import hashlib
import os
import re
import tempfile
from pathlib import Path

from numba.core.caching import FunctionCache

ROOT_MODULE = "cluster.node.cpu.kernels"
DIGEST_NAME = "kernel-sources.sha256"
CACHE_PATTERNS = ("*.nbi", "*.nbc")

_FROM = re.compile(r"^from\s+(cluster(?:\.\w+)*)\s+import\s+(\([^)]*\)|[^\n]*)", re.M)
_IMPORT = re.compile(r"^import\s+(cluster(?:\.\w+)*)", re.M)
_COMMENT = re.compile(r"#[^\n]*")

# The folder that holds the `cluster` package (this file is cluster/node/cpu/...).
_TOP = Path(__file__).resolve().parents[3]


def _probe() -> None:
    """A function of this package's folder for numba's cache locator (never compiled)."""


def module_file(name: str) -> Path | None:
    """The source file of module ``name`` under this checkout or install, or None."""
    base = _TOP.joinpath(*name.split("."))
    for path in (base.with_suffix(".py"), base / "__init__.py"):
        if path.is_file():
            return path
    return None


def imported_modules(source: str) -> set[str]:
    """The ``cluster`` modules a module's source imports from at its top level.

    ``from cluster.style import spheres`` names the submodule; the package
    itself counts only when a name comes from its ``__init__``. Read from the
    text (formatted imports, one module a statement) rather than a parse: this
    runs on every import of the package.
    """
    source = _COMMENT.sub("", source)
    found = set(_IMPORT.findall(source))
    for module, names in _FROM.findall(source):
        words = [n.split()[0] for n in names.strip("()\n ").split(",") if n.strip()]
        subs = {f"{module}.{w}" for w in words if module_file(f"{module}.{w}") is not None}
        found |= subs
        if len(subs) < len(words):
            found.add(module)
    return found


def sources(root: str = ROOT_MODULE) -> dict[str, bytes]:
    """The text of ``root`` and of every ``cluster`` module it imports from, transitively."""
    texts: dict[str, bytes] = {}
    todo = [root]
    while todo:
        name = todo.pop()
        path = module_file(name)
        if name in texts or path is None:
            continue
        texts[name] = path.read_bytes()
        todo.extend(imported_modules(texts[name].decode("utf-8")))
    return texts


def digest(texts: dict[str, bytes]) -> str:
    """One hex digest of modules' names and texts (independent of their order)."""
    h = hashlib.sha256()
    for name in sorted(texts):
        h.update(name.encode() + b"\0" + hashlib.sha256(texts[name]).digest())
    return h.hexdigest()


def cache_folder() -> Path:
    """The folder numba caches this package's kernels in (its locators' choice)."""
    return Path(FunctionCache(_probe).cache_path)


def _store(folder: Path, text: str) -> None:
    fd, tmp = tempfile.mkstemp(dir=folder, prefix=DIGEST_NAME + ".")
    try:
        with os.fdopen(fd, "w") as f:
            f.write(text + "\n")
        os.replace(tmp, folder / DIGEST_NAME)
    finally:
        Path(tmp).unlink(missing_ok=True)


def drop_stale() -> bool:
    """Remove this package's numba cache files if the kernels' sources changed.

    Returns whether the stored digest was missing or different (so the files,
    if any, were removed); False also when anything failed.
    """
    try:
        folder = cache_folder()
        new = digest(sources())
        try:
            old = (folder / DIGEST_NAME).read_text().strip()
        except FileNotFoundError:
            old = ""
        if old == new:
            return False
        for pattern in CACHE_PATTERNS:
            for path in folder.glob(pattern):
                path.unlink(missing_ok=True)
        _store(folder, new)
        return True
    except Exception:  # a cache check must never stop the import (read-only install, ...)
        return False

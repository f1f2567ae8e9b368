"""The reference kernels' cache guard: each kernel module's numba cache files
dropped when a source it compiles from changed, the other module's kept (no
kernel is compiled here)."""

from __future__ import annotations

import fnmatch
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from numba.core import config

import cluster
from cluster import numba_cache
from cluster.reference import continuous_kernel, exact_kernel

EXACT = "cluster.reference.exact_kernel"
CONTINUOUS = "cluster.reference.continuous_kernel"
#: numba's names of each module's cache files (index and one compiled overload)
BASES = {
    EXACT: exact_kernel.march_rays._cache._impl.filename_base,
    CONTINUOUS: continuous_kernel.march_continuous._cache._impl.filename_base,
}


def _files(module: str) -> list[str]:
    return [f"{BASES[module]}.nbi", f"{BASES[module]}.1.nbc"]


@pytest.fixture
def cache_dir(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """numba's cache folder of cluster/reference under a NUMBA_CACHE_DIR of the test's own."""
    monkeypatch.setattr(config, "CACHE_DIR", str(tmp_path))
    folder = numba_cache.cache_folder(EXACT)
    assert folder.parent == tmp_path
    assert numba_cache.cache_folder(CONTINUOUS) == folder  # one folder for both modules
    return folder


def _stale(folder: Path, module: str, stored: str) -> None:
    for name in _files(module):
        (folder / name).write_bytes(b"old kernel")
    (folder / numba_cache.own_files(module)[0]).write_text(stored + "\n")


def _current(module: str) -> str:
    return numba_cache.digest(numba_cache.sources(module))


def test_each_module_follows_the_opacity_correction_it_compiles_in():
    for module in (EXACT, CONTINUOUS):
        names = set(numba_cache.sources(module))
        assert {module, "cluster.style.opacity"} <= names
        # the numpy loops beside them and the guard they call are not compiled
        assert not names & {"cluster.reference.exact", "cluster.reference.continuous"}
        assert "cluster.numba_cache" not in names


def test_the_patterns_match_numbas_names_of_their_own_module_only():
    for module, other in ((EXACT, CONTINUOUS), (CONTINUOUS, EXACT)):
        patterns = numba_cache.own_files(module)[1]
        assert all(any(fnmatch.fnmatch(f, p) for p in patterns) for f in _files(module))
        assert not any(fnmatch.fnmatch(f, p) for p in patterns for f in _files(other))


def test_an_edit_changes_the_digests_of_the_modules_that_compile_it(tmp_path: Path):
    copy = tmp_path / "cluster"
    shutil.copytree(
        Path(cluster.__file__).parent, copy, ignore=shutil.ignore_patterns("__pycache__")
    )

    def digests() -> tuple[str, str]:
        return tuple(
            numba_cache.digest(numba_cache.sources(m, tmp_path)) for m in (EXACT, CONTINUOUS)
        )

    def edit(name: str) -> None:
        path = copy / name
        path.write_text(path.read_text() + "\n# edited\n")

    first = digests()
    assert first == (_current(EXACT), _current(CONTINUOUS))
    edit("reference/exact.py")  # the numpy loop: not compiled
    assert digests() == first
    edit("reference/exact_kernel.py")
    second = digests()
    assert second[0] != first[0] and second[1] == first[1]
    edit("style/opacity.py")
    third = digests()
    assert third[0] != second[0] and third[1] != second[1]


def test_a_stale_digest_drops_that_modules_files_only(cache_dir: Path):
    _stale(cache_dir, EXACT, "0" * 64)
    _stale(cache_dir, CONTINUOUS, _current(CONTINUOUS))
    assert numba_cache.drop_stale(EXACT)
    assert not any((cache_dir / f).exists() for f in _files(EXACT))
    assert all((cache_dir / f).exists() for f in _files(CONTINUOUS))
    assert (cache_dir / numba_cache.own_files(EXACT)[0]).read_text().strip() == _current(EXACT)
    assert not numba_cache.drop_stale(EXACT)
    assert not numba_cache.drop_stale(CONTINUOUS)
    assert all((cache_dir / f).exists() for f in _files(CONTINUOUS))


def test_a_missing_digest_drops_that_modules_files(cache_dir: Path):
    _stale(cache_dir, EXACT, _current(EXACT))
    _stale(cache_dir, CONTINUOUS, "")
    (cache_dir / numba_cache.own_files(CONTINUOUS)[0]).unlink()
    assert numba_cache.drop_stale(CONTINUOUS)
    assert not any((cache_dir / f).exists() for f in _files(CONTINUOUS))
    assert all((cache_dir / f).exists() for f in _files(EXACT))


def test_an_unknown_module_or_an_unwritable_folder_is_skipped(tmp_path: Path):
    assert not numba_cache.drop_stale("cluster.reference.no_such_kernel")
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    assert not numba_cache.drop_stale(EXACT, folder=blocker / "cache")


def test_importing_the_kernel_modules_drops_their_stale_caches(cache_dir: Path):
    _stale(cache_dir, EXACT, "0" * 64)
    _stale(cache_dir, CONTINUOUS, "0" * 64)
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache_dir.parent))
    code = f"import {EXACT}, {CONTINUOUS}"
    subprocess.run([sys.executable, "-c", code], env=env, check=True)
    for module in (EXACT, CONTINUOUS):
        assert not any((cache_dir / f).exists() for f in _files(module))
        assert (cache_dir / numba_cache.own_files(module)[0]).read_text().strip() == _current(
            module
        )

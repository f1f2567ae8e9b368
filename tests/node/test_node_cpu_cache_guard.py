"""The CPU kernels' cache guard: numba's cache files dropped when a source the
kernels compile from changed (no kernel is compiled here)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from numba.core import config

import cluster
from cluster.node.cpu import cache_guard

STALE = ("kernels.render_rect-151.py311.nbi", "kernels.render_rect-151.py311.1.nbc")


@pytest.fixture
def cache_dir(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """numba's cache folder for this package under a NUMBA_CACHE_DIR of the test's own."""
    monkeypatch.setattr(config, "CACHE_DIR", str(tmp_path))
    folder = cache_guard.cache_folder()
    assert folder.parent == tmp_path
    return folder


def _stale_files(folder: Path, stored: str) -> None:
    for name in STALE:
        (folder / name).write_bytes(b"old kernel")
    (folder / cache_guard.DIGEST_NAME).write_text(stored + "\n")


def test_sources_follow_the_inlined_and_imported_modules():
    names = set(cache_guard.sources())
    cpu = {"kernels", "ray", "contours", "interpolated", "simd", "units", "sphere", "tf2d"}
    assert {f"cluster.node.cpu.{n}" for n in cpu | {"layout"}} <= names
    assert {"cluster.style.opacity", "cluster.style.normals", "cluster.style.spheres"} <= names
    # the renderer's Python side is not compiled, nor the style documents and palettes
    assert "cluster.node.cpu.renderer" not in names
    assert not {"cluster.style.palettes", "cluster.style.document"} & names


def test_an_edit_of_a_module_the_kernels_compile_from_changes_the_digest(tmp_path, monkeypatch):
    here = cache_guard.digest(cache_guard.sources())
    copy = tmp_path / "cluster"
    shutil.copytree(
        Path(cluster.__file__).parent, copy, ignore=shutil.ignore_patterns("__pycache__")
    )
    monkeypatch.setattr(cache_guard, "_TOP", tmp_path)

    def edited(name: str) -> str:
        path = copy / name
        path.write_text(path.read_text() + "\n# edited\n")
        return cache_guard.digest(cache_guard.sources())

    assert cache_guard.digest(cache_guard.sources()) == here
    assert edited("node/cpu/renderer.py") == here  # not compiled
    seen = {here}
    for name in ("node/cpu/contours.py", "style/opacity.py", "style/normals.py"):
        seen.add(edited(name))
    assert len(seen) == 4


def test_imported_modules_reads_submodules_and_packages():
    source = (
        "from cluster.style import spheres, _check as ck  # a comment (with parens)\n"
        "from cluster.node.cpu.layout import (\n    FASTMATH,  # x\n    I_CTAB,\n)\n"
        "from cluster.style import Style\n"
        "import cluster.errors\n"
        "    from cluster.volume import curvature\n"
    )
    assert cache_guard.imported_modules(source) == {
        "cluster.style.spheres",
        "cluster.style._check",
        "cluster.node.cpu.layout",
        "cluster.style",
        "cluster.errors",
    }


def test_a_changed_digest_drops_the_cache_files(cache_dir: Path):
    _stale_files(cache_dir, "0" * 64)
    other = cache_dir.parent / "other_0123" / STALE[0]
    other.parent.mkdir()
    other.write_bytes(b"another package's kernel")
    assert cache_guard.drop_stale()
    assert not [p for p in cache_dir.iterdir() if p.suffix in (".nbi", ".nbc")]
    stored = (cache_dir / cache_guard.DIGEST_NAME).read_text().strip()
    assert stored == cache_guard.digest(cache_guard.sources())
    assert other.exists()
    assert sorted(p.name for p in cache_dir.iterdir()) == [cache_guard.DIGEST_NAME]


def test_a_matching_digest_keeps_the_cache_files(cache_dir: Path):
    _stale_files(cache_dir, cache_guard.digest(cache_guard.sources()))
    assert not cache_guard.drop_stale()
    assert all((cache_dir / name).exists() for name in STALE)


def test_a_missing_digest_drops_the_cache_files(cache_dir: Path):
    _stale_files(cache_dir, "")
    (cache_dir / cache_guard.DIGEST_NAME).unlink()
    assert cache_guard.drop_stale()
    assert not any((cache_dir / name).exists() for name in STALE)


def test_an_unwritable_folder_is_skipped(tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    monkeypatch.setattr(cache_guard, "cache_folder", lambda: blocker / "cache")
    assert not cache_guard.drop_stale()


def test_importing_the_package_drops_a_stale_cache(cache_dir: Path):
    _stale_files(cache_dir, "0" * 64)
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache_dir.parent))
    subprocess.run([sys.executable, "-c", "import cluster.node.cpu"], env=env, check=True)
    assert not any((cache_dir / name).exists() for name in STALE)
    stored = (cache_dir / cache_guard.DIGEST_NAME).read_text().strip()
    assert stored == cache_guard.digest(cache_guard.sources())


def test_recheck_drops_what_a_compile_of_older_sources_wrote(monkeypatch, tmp_path):
    monkeypatch.setattr(cache_guard, "cache_folder", lambda: tmp_path)
    stale = tmp_path / "kernels.render_rect-1.py311.nbi"
    stale.write_text("x")
    (tmp_path / cache_guard.DIGEST_NAME).write_text("new\n")
    now = cache_guard.digest(cache_guard.sources())
    monkeypatch.setattr(cache_guard, "_read", now)  # the sources did not change: kept
    assert cache_guard.recheck() is False and stale.exists()
    monkeypatch.setattr(cache_guard, "_read", "the digest of older sources")
    assert cache_guard.recheck() is True
    assert not stale.exists() and not (tmp_path / cache_guard.DIGEST_NAME).exists()

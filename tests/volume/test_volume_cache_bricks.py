"""The prepared-file cache by brick request: ``N``, ``native`` and ``auto`` (with its budget).

``resolve`` keys a cache file by the request (a number's key as it always was),
and a native file prepared again for another worker count stays native.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import pytest

from cluster.cli import main
from cluster.volume import open_prepared, resolve
from cluster.volume.bricksize import BrickSize, parse_memory
from cluster.volume.cache import cache_key, cache_path
from cluster.volume.cachefiles import PREPARED_NAME, entries
from cluster.volume.readers import canonical_builtin
from cluster.volume.types import FORMAT_VERSION
from testkit.volumes import ODD_SHAPE, ODD_SPACING, odd_native_texels, write_odd

SHAPE, SPACING = ODD_SHAPE, ODD_SPACING  # (z, y, x): odd, no power of two
BUDGET = parse_memory("2G")


@pytest.fixture
def folder(monkeypatch, tmp_path) -> Path:
    path = tmp_path / "cache"
    monkeypatch.setenv("NPR_CLUSTER_CACHE", str(path))
    return path


@pytest.fixture
def odd(tmp_path: Path) -> Path:
    return write_odd(tmp_path / "odd.h5")


def texels(path: Path) -> tuple[str, list[tuple[int, int, int]]]:
    with open_prepared(path) as pf:
        meta = pf.meta
    return meta.brick_request, [tuple(int(v) for v in b["texels_zyx"]) for b in meta.bricks]


def test_native_stays_native_at_every_worker_count(folder, odd):
    request = BrickSize("native", BUDGET)
    two = resolve(odd, 2, request, progress=False)
    assert texels(two) == ("native", odd_native_texels(2))
    three = resolve(odd, 3, request, progress=False)
    assert texels(three) == ("native", odd_native_texels(3))
    # A prepared native file asked for another worker count: its input, native again.
    again = resolve(two, 3, 256, progress=False)
    assert again == three and texels(again) == ("native", odd_native_texels(3))
    assert resolve(two, 2, 256, progress=False) == two  # the worker count matches: as is
    with open_prepared(three) as pf:
        assert pf.meta.memory_per_worker == BUDGET


def test_a_native_file_of_its_own_is_prepared_again_native(folder, odd, tmp_path):
    own = tmp_path / "own.h5"
    argv = ["prep", str(odd), "-o", str(own), "--workers", "2", "--brick", "native", "--quiet"]
    assert main(argv) == 0
    moved = resolve(own, 4, progress=False)
    assert moved.parent == folder and texels(moved) == ("native", odd_native_texels(4))


def test_each_request_has_a_cache_file_of_its_own(folder, odd):
    paths = {
        "48": resolve(odd, 2, 48, progress=False),
        "16": resolve(odd, 2, 16, progress=False),
        "native": resolve(odd, 2, BrickSize("native", BUDGET), progress=False),
        "auto-big": resolve(odd, 2, BrickSize("auto", BUDGET), progress=False),
        "auto-small": resolve(odd, 2, BrickSize("auto", 40 * 1024), progress=False),
    }
    assert len(set(paths.values())) == len(paths)
    assert all(PREPARED_NAME.match(p.name) for p in paths.values())
    assert "-bnative-" in paths["native"].name and "-b48-" in paths["48"].name
    assert texels(paths["auto-big"]) == ("auto", odd_native_texels(2))  # native fits 2G
    request, small = texels(paths["auto-small"])
    assert request == "auto" and all(np.prod(t) * 7 <= 40 * 1024 for t in small)
    assert len(entries(folder)) == len(paths)  # every one listed by `npr-cluster cache`
    described = {e.path: e.what for e in entries(folder)}
    assert "native bricks" in described[paths["native"]]
    assert "48^3 bricks" in described[paths["48"]]
    # A number with a budget is the number: the same file, the same key.
    assert resolve(odd, 2, BrickSize("16", BUDGET), progress=False) == paths["16"]
    assert cache_path(odd, 2, BrickSize("16", 1 << 20)) == cache_path(odd, 2, 16)


def test_the_key_of_a_number_is_unchanged(folder):
    """Cache files prepared with ``--brick N`` stay valid: the key text is the same."""
    ident = "builtin:" + canonical_builtin("builtin:phantom@24")
    text = f"{ident}|dataset=|workers=2|brick=64|v{FORMAT_VERSION}"
    assert cache_key("builtin:phantom@24", 2, 64) == hashlib.sha256(text.encode()).hexdigest()[:24]
    name = cache_path("builtin:phantom@24", 2, 64).name
    assert name == f"phantom-24-w2-b64-{cache_key('builtin:phantom@24', 2, 64)}.h5"
    keys = {
        cache_key("builtin:phantom@24", 2, BrickSize("native", BUDGET)),
        cache_key("builtin:phantom@24", 2, BrickSize("native", BUDGET // 2)),
        cache_key("builtin:phantom@24", 2, BrickSize("auto", BUDGET)),
        cache_key("builtin:phantom@24", 2, BrickSize("auto", BUDGET // 2)),
        cache_key("builtin:phantom@24", 2, 64),
    }
    assert len(keys) == 5

"""Prepared file round trip, lazy brick reads, atomic writes, and resolve() caching."""

from __future__ import annotations

import dataclasses
import json

import h5py
import numpy as np
import pytest

import cluster.volume.cache as cache
from cluster.errors import UserError
from cluster.volume import (
    FORMAT_VERSION,
    Brick,
    VolumeMeta,
    load,
    open_prepared,
    prepare,
    resolve,
    write_prepared,
)
from cluster.volume.fileformat import write_bricks

CONTRACT_META = {
    "format_version", "shape_zyx", "spacing_zyx", "dtype", "value_range", "levels",
    "magnitude_scale", "directions", "histogram", "histogram_edges", "index_histogram",
    "world_size_xyz", "dref", "radius", "workers", "brick", "tree", "bricks",
}  # fmt: skip
CONTRACT_BRICK = {
    "index", "scalar", "direction", "magnitude", "origin_xyz", "step_xyz", "lo_xyz", "hi_xyz",
    "block_min", "block_max",
}  # fmt: skip


@pytest.fixture(scope="module")
def prepared():
    return prepare(load("builtin:phantom@24"), 3, 16, progress=False)


def test_dataclasses_carry_the_contract_fields():
    assert CONTRACT_META <= {f.name for f in dataclasses.fields(VolumeMeta)}
    # beyond the contract: what a brick holds only when prepared with it (None / empty else)
    optional = {"curvature", "levels"}
    assert {f.name for f in dataclasses.fields(Brick)} == CONTRACT_BRICK | optional


def test_meta_content(prepared):
    m = prepared.meta
    assert m.format_version == FORMAT_VERSION and m.workers == 3 and m.brick == 16
    assert m.levels.shape == (256,) and np.all(np.diff(m.levels) > 0)
    assert m.directions.shape == (240, 3)
    assert m.index_histogram.sum() == 24**3 and m.histogram.sum() == 24**3
    assert m.mse_lloyd_max <= m.mse_uniform
    assert max(m.world_size_xyz) == pytest.approx(1.0)
    assert m.dref == pytest.approx(1 / 24)
    for b in prepared.bricks:
        assert b.scalar.shape == b.direction.shape == b.magnitude.shape == (16, 16, 16)
        assert b.scalar.dtype == np.uint8 and b.block_min.shape == (2, 2, 2)


def test_round_trip(tmp_path, prepared):
    path = write_prepared(prepared, tmp_path / "p.h5")
    with open_prepared(path) as pf:
        m = pf.meta
        for f in dataclasses.fields(VolumeMeta):
            a, b = getattr(m, f.name), getattr(prepared.meta, f.name)
            if isinstance(b, np.ndarray):
                np.testing.assert_array_equal(a, b)
            elif isinstance(b, tuple):
                assert tuple(a) == pytest.approx(b), f.name
            else:
                assert a == b, f.name
        for want in prepared.bricks:
            got = pf.brick(want.index)
            for f in dataclasses.fields(Brick):
                np.testing.assert_array_equal(getattr(got, f.name), getattr(want, f.name))
        with pytest.raises(UserError, match="brick index"):
            pf.brick(3)


def test_layout_lets_a_worker_read_only_its_brick(tmp_path, prepared):
    path = write_prepared(prepared, tmp_path / "p.h5")
    with h5py.File(path, "r") as fh:
        assert fh.attrs["format_version"] == FORMAT_VERSION
        assert json.loads(fh.attrs["tree"]) == prepared.meta.tree
        for i in range(3):
            for key in ("scalar", "direction", "magnitude"):
                ds = fh[f"bricks/{i}/{key}"]
                assert ds.dtype == np.uint8 and ds.chunks is not None


def test_failed_write_leaves_nothing(tmp_path, prepared):
    def bricks():
        yield prepared.bricks[0]
        raise RuntimeError("boom")

    out = tmp_path / "p.h5"
    with pytest.raises(RuntimeError):
        write_bricks(out, prepared.meta, bricks())
    assert list(tmp_path.iterdir()) == []


def test_not_a_prepared_file(tmp_path):
    path = tmp_path / "x.h5"
    with h5py.File(path, "w") as fh:
        fh["v"] = np.zeros((3, 3, 3))
    with pytest.raises(UserError, match="not a prepared file"):
        open_prepared(path)


@pytest.fixture
def counting(monkeypatch, tmp_path):
    monkeypatch.setenv("NPR_CLUSTER_CACHE", str(tmp_path / "cache"))
    calls = []
    real = cache.prepare_file

    def spy(*args, **kwargs):
        calls.append(args[2:4])
        return real(*args, **kwargs)

    monkeypatch.setattr(cache, "prepare_file", spy)
    return calls


def test_resolve_caches_builtins(counting, tmp_path):
    a = resolve("builtin:phantom@16", 2, brick=8, progress=False)
    assert a.parent == tmp_path / "cache" and len(counting) == 1
    assert resolve("builtin:phantom@16", 2, brick=8, progress=False) == a
    assert len(counting) == 1
    with open_prepared(a) as pf:
        assert pf.meta.workers == 2 and pf.meta.brick == 8
    b = resolve("builtin:phantom@16", 3, brick=8, progress=False)
    c = resolve("builtin:phantom@16", 2, brick=12, progress=False)
    assert len({a, b, c}) == 3 and len(counting) == 3


def test_resolve_keys_by_content(counting, tmp_path):
    path = tmp_path / "v.h5"
    data = np.random.default_rng(0).integers(0, 1000, (10, 10, 10)).astype(np.uint16)
    with h5py.File(path, "w") as fh:
        fh["v"] = data
    a = resolve(path, 2, brick=8, progress=False)
    assert resolve(path, 2, brick=8, progress=False) == a and len(counting) == 1
    with h5py.File(path, "w") as fh:
        fh["v"] = data + 1
    b = resolve(path, 2, brick=8, progress=False)
    assert b != a and len(counting) == 2


def test_resolve_prepared_file(counting, tmp_path):
    out = tmp_path / "p.h5"
    write_prepared(prepare(load("builtin:phantom@16"), 2, 8, progress=False), out)
    assert resolve(out, 2) == out and counting == []
    # Worker mismatch: the built-in source is known, so it is prepared again.
    again = resolve(out, 3)
    assert again != out and len(counting) == 1
    with open_prepared(again) as pf:
        assert pf.meta.workers == 3 and pf.meta.brick == 8


def test_resolve_prepared_file_with_lost_source(counting, tmp_path):
    src = tmp_path / "v.h5"
    with h5py.File(src, "w") as fh:
        fh["v"] = np.arange(1000, dtype=np.uint16).reshape(10, 10, 10)
    out = tmp_path / "p.h5"
    write_prepared(prepare(load(src), 2, 8, progress=False), out)
    src.unlink()
    with pytest.raises(UserError, match="2 bricks but 4 workers"):
        resolve(out, 4)


def test_damaged_brick_is_a_user_error(tmp_path, prepared):
    """A corrupt compressed chunk names the file and the brick, not an h5py traceback."""
    from testkit import corrupt_brick

    bad = corrupt_brick(write_prepared(prepared, tmp_path / "p.h5"), tmp_path / "bad.h5")
    with open_prepared(bad) as pf:
        pf.brick(0)  # the other bricks are still readable
        with pytest.raises(UserError, match=r"damaged: cannot read brick 1"):
            pf.brick(1)

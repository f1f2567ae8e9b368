"""The level-of-detail pyramid (``prep --levels N``; cluster.volume.pyramid, docs/format.md).

Each level equals a direct resample of the input: the whole volume
pre-filtered at once, Catmull-Rom resampled at the level's texel centres and
quantised with level 0's table, within one quantisation step (the prep
filters region by region). The texel centres lie on one lattice per level
(pitch ``2^k`` voxels) from at or below each brick's ``lo`` to at or above
its ``hi``, so bricks prepared apart hold the same texels. The file keeps
the levels; a file whose pyramid lacks a level, and ``--levels`` beyond the
floor, are refused in one line (exit 2, nothing written).
"""

from __future__ import annotations

import h5py
import numpy as np
import pytest
from scipy.ndimage import gaussian_filter

from cluster.cli import main
from cluster.host.startup import StartupStatus
from cluster.service.assemble import prepare_host
from cluster.service.options import ServeOptions
from cluster.volume import open_prepared, prepare, write_prepared
from cluster.volume.kdtree import World
from cluster.volume.prepare import iter_bricks
from cluster.volume.pyramid import TRUNCATE, level_pitch, prefilter_sigma
from cluster.volume.resample import axis_taps, resample_fields
from testkit.scenes import NATIVE, PYRAMID_SHAPE, PYRAMID_SPACING, blob_volume

SHAPE, SPACING = PYRAMID_SHAPE, PYRAMID_SPACING


@pytest.fixture(scope="module")
def volume():
    return blob_volume(SHAPE, SPACING)


@pytest.fixture(scope="module")
def three(volume):
    return prepare(volume, 3, NATIVE, progress=False, levels=2)


def test_levels_equal_a_direct_resample_within_one_step(volume, three):
    meta = three.meta
    world = World(meta.shape_zyx, meta.spacing_zyx)
    half = np.asarray(meta.world_size_xyz) / 2
    voxel = np.asarray(meta.world_size_xyz) / np.asarray(SHAPE[::-1])
    thresholds = np.asarray(meta.thresholds, np.float32)
    for k in (1, 2):
        whole = gaussian_filter(
            volume.data.astype(np.float32), prefilter_sigma(meta, k), mode="nearest",
            truncate=TRUNCATE,
        )  # fmt: skip
        np.testing.assert_allclose(level_pitch(meta, k), 2**k * voxel)
        for brick in three.bricks:
            level = brick.levels[k - 1]
            shape = level.scalar.shape
            pos = [
                level.origin_xyz[a] + np.arange(shape[2 - a]) * level.step_xyz[a] for a in range(3)
            ]
            for a in range(3):  # on the lattice, a ghost texel at or beyond each face
                j = (pos[a] + half[a]) / (2**k * voxel[a]) - 0.5
                np.testing.assert_allclose(j, np.rint(j), atol=1e-6)
                reach = level.step_xyz[a] * (1 + 1e-5)  # a centre on a face: one more
                assert brick.lo_xyz[a] - reach <= pos[a][0] <= brick.lo_xyz[a] + 1e-9
                assert brick.hi_xyz[a] - 1e-9 <= pos[a][-1] <= brick.hi_xyz[a] + reach
            taps = [axis_taps(world, a, pos[a]) for a in (2, 1, 0)]
            f, _ = resample_fields(whole, meta.spacing_zyx, taps, (0, shape[0]))
            want = np.searchsorted(thresholds, f, side="right")
            diff = np.abs(level.scalar.astype(np.int64) - want)
            assert diff.max() <= 1, (k, brick.index, int(diff.max()))
            assert (diff == 0).mean() > 0.95
            np.testing.assert_array_equal(level.lo_xyz, brick.lo_xyz)
            np.testing.assert_array_equal(level.hi_xyz, brick.hi_xyz)


def test_bricks_prepared_apart_hold_the_same_texels(volume, three):
    one = prepare(volume, 1, NATIVE, progress=False, levels=2).bricks[0]
    for k in (1, 2):
        whole = one.levels[k - 1]
        for brick in three.bricks:
            part = brick.levels[k - 1]
            off = np.rint((part.origin_xyz - whole.origin_xyz) / part.step_xyz).astype(int)
            z, y, x = part.scalar.shape
            sl = np.s_[off[2] : off[2] + z, off[1] : off[1] + y, off[0] : off[0] + x]
            for key in ("scalar", "direction", "magnitude"):
                np.testing.assert_array_equal(getattr(whole, key)[sl], getattr(part, key))


def test_the_file_keeps_every_level(three, tmp_path):
    path = write_prepared(three, tmp_path / "p.h5")
    with open_prepared(path) as pf:
        assert pf.meta.pyramid == 2
        assert pf.brick(1).levels == []  # level 0 only unless asked
        got = pf.brick(1, levels=True)
    want = three.bricks[1]
    assert len(got.levels) == 2
    for a, b in zip(got.levels, want.levels, strict=True):
        for key in ("scalar", "direction", "magnitude", "block_min", "block_max"):
            np.testing.assert_array_equal(getattr(a, key), getattr(b, key))
        np.testing.assert_array_equal(a.origin_xyz, b.origin_xyz)
        np.testing.assert_array_equal(a.step_xyz, b.step_xyz)


def test_a_pyramid_missing_a_level_is_refused(three, tmp_path, capsys):
    path = write_prepared(three, tmp_path / "cut.h5")
    with h5py.File(path, "a") as fh:
        del fh["bricks/2/levels/2"]
    assert main(["info", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert str(path) in err and "lacks level 2" in err, err


def test_prep_levels_and_beyond_the_floor(tmp_path, capsys):
    out = tmp_path / "p.h5"
    argv = ["prep", "builtin:phantom@32", "-o", str(out), "--workers", "2", "--quiet"]
    assert main([*argv, "--levels", "3"]) == 2  # 32 / 2^3 < 8 voxels
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--levels 3" in err and "at most 2" in err, err
    assert not out.exists() and list(tmp_path.iterdir()) == []
    assert main([*argv, "--levels", "2", "--brick", "native"]) == 0
    assert main(["info", str(out)]) == 0
    assert "pyramid           2 coarser levels" in capsys.readouterr().out
    with open_prepared(out) as pf:
        assert pf.meta.pyramid == 2
        brick = pf.brick(0, levels=True)
    assert [lv.scalar.shape for lv in brick.levels] == [(18, 18, 10), (10, 10, 6)]


def test_serve_says_when_a_file_has_no_levels_to_draft_from(volume, tmp_path, capsys):
    with_levels = write_prepared(prepare(volume, 2, NATIVE, progress=False, levels=1),
                                 tmp_path / "levels.h5")  # fmt: skip
    without = write_prepared(prepare(volume, 2, NATIVE, progress=False), tmp_path / "plain.h5")
    for path, warned in ((with_levels, False), (without, True)):
        opts = ServeOptions(volume=str(path), bind="tcp://127.0.0.1:0", draft_levels=True)
        setup = prepare_host(opts, 2, StartupStatus(say=lambda line: None))
        assert setup["meta"].pyramid == (0 if warned else 1)
        err = capsys.readouterr().err
        assert ("--draft-levels" in err and "no coarser levels" in err) == warned, err


def test_progress_counts_the_levels_slabs(volume, three):
    ticks = []
    bricks = list(
        iter_bricks(volume, three.meta, slab_texels=256, tick=lambda d, t: ticks.append((d, t)))
    )
    assert [len(b.levels) for b in bricks] == [2, 2, 2]
    total = ticks[-1][1]
    assert ticks[-1][0] == total and [d for d, _ in ticks] == list(range(1, total + 1))
    level0 = sum(-(-b.scalar.shape[0] // max(1, 256 // (b.scalar.shape[1] * b.scalar.shape[2])))
                 for b in bricks)  # fmt: skip
    assert total > level0

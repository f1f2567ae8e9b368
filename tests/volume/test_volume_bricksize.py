"""Brick sizes: ``native`` (the input's own resolution), ``auto`` (a memory budget) and ``N``.

The prepared geometry of native bricks is checked on an odd, anisotropic grid
for P = 1..8: texel counts, origin and step, texel centres on voxel centres,
and the interior texels equal to the voxels themselves before quantisation.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from cluster.errors import UserError
from cluster.volume import Volume
from cluster.volume.bricksize import (
    BYTES_PER_TEXEL,
    BrickSize,
    auto_factor,
    brick_size,
    brick_texels,
    parse_brick,
    parse_memory,
    resample_factors,
    resample_line,
    texels_zyx,
)
from cluster.volume.kdtree import World
from cluster.volume.prepare import build_meta, iter_bricks, prepare
from cluster.volume.resample import brick_taps, resample_fields

SHAPE = (23, 29, 19)  # (z, y, x): odd, no power of two (181 x 217 x 181 scaled down)
SPACING = (2.0, 0.7, 1.1)
BUDGET = 1 << 30


def odd_volume(shape=SHAPE, spacing=SPACING) -> Volume:
    rng = np.random.default_rng(3)
    z, y, x = np.meshgrid(*(np.arange(n, dtype=np.float32) for n in shape), indexing="ij")
    data = 300 * np.sin(x / 3) * np.cos(y / 4) + 40 * z + rng.normal(0, 5, shape)
    return Volume(data.astype(np.float32), spacing, "odd", "test")


def native(memory: int = BUDGET) -> BrickSize:
    return BrickSize("native", memory)


@pytest.mark.parametrize("workers", range(1, 9))
def test_native_bricks_hold_every_voxel_at_its_own_place(workers):
    vol = odd_volume()
    meta = build_meta(vol, workers, native())
    world = World(SHAPE, SPACING)
    voxel_world = world.spacing_xyz * world.scale
    assert meta.brick_request == "native" and len(meta.bricks) == workers
    covered = np.zeros(SHAPE, np.int64)
    for info, brick in zip(meta.bricks, iter_bricks(vol, meta), strict=True):
        lo, hi = info["voxel_lo_zyx"], info["voxel_hi_zyx"]
        covered[lo[0] : hi[0], lo[1] : hi[1], lo[2] : hi[2]] += 1
        want = tuple(h - v + 2 for v, h in zip(lo, hi, strict=True))
        assert tuple(info["texels_zyx"]) == want == texels_zyx(meta, info)
        assert brick.scalar.shape == brick.direction.shape == brick.magnitude.shape == want
        np.testing.assert_allclose(brick.step_xyz, voxel_world, rtol=1e-12)
        # texel 1 sits on the centre of the brick's first voxel, texel 0 on its ghost
        first = np.array([world.boundary(a, lo[2 - a]) for a in range(3)]) + voxel_world / 2
        np.testing.assert_allclose(brick.origin_xyz + brick.step_xyz, first, atol=1e-12)
        taps = brick_taps(world, brick.lo_xyz, brick.hi_xyz, want[::-1])
        f, _ = resample_fields(vol.data, SPACING, taps, (0, want[0]))
        own = vol.data[lo[0] : hi[0], lo[1] : hi[1], lo[2] : hi[2]]
        np.testing.assert_allclose(f[1:-1, 1:-1, 1:-1], own, atol=1e-3)
    assert (covered == 1).all()
    assert meta.brick == max(max(b["texels_zyx"]) for b in meta.bricks)
    assert resample_factors(meta) == (1.0, 1.0, 1.0) and resample_line(meta) is None


@pytest.mark.parametrize("workers", range(1, 9))
def test_auto_is_native_when_native_fits_and_else_the_finest_that_fits(workers):
    vol = odd_volume()
    nat = build_meta(vol, workers, native())
    auto = build_meta(vol, workers, BrickSize("auto", BUDGET))
    assert [b["texels_zyx"] for b in auto.bricks] == [b["texels_zyx"] for b in nat.bricks]
    need = max(math.prod(b["texels_zyx"]) for b in nat.bricks) * BYTES_PER_TEXEL
    tight = build_meta(vol, workers, BrickSize("auto", need - 1))
    sizes = [math.prod(b["texels_zyx"]) * BYTES_PER_TEXEL for b in tight.bricks]
    assert max(sizes) <= need - 1
    factors = resample_factors(tight)
    assert max(factors) > 1.0
    line = resample_line(tight)
    assert line is not None and line.startswith("resampled ")
    assert "per worker (--memory-per-worker); --brick native keeps full resolution" in line


def test_auto_picks_the_largest_common_resampling_that_fits():
    # one 100^3 brick, 1e6 bytes: 52^3 texels (50 interior, 2.0x) fit, 53^3 do not
    assert brick_texels(BrickSize("auto", 1_000_000), [[100, 100, 100]]) == [(52, 52, 52)]
    assert auto_factor([[100, 100, 100]], 1_000_000) == 2.0
    assert 53**3 * BYTES_PER_TEXEL > 1_000_000 >= 52**3 * BYTES_PER_TEXEL
    meta = build_meta(odd_volume((100, 100, 100), (1.0, 1.0, 1.0)), 1, BrickSize("auto", 10**6))
    assert resample_line(meta) == (
        "resampled 2.0x along x, y, z to fit 976.6 KiB per worker (--memory-per-worker); "
        "--brick native keeps full resolution"
    )


def test_fixed_bricks_state_each_axis_factor_from_the_real_numbers():
    meta = build_meta(odd_volume(), 2, 12)
    # the split cuts z (46 units against y's 20.3 and x's 20.9): bricks of 12 x 29 x 19
    # voxels (z, y, x) in 10 interior texels per axis
    assert [b["voxel_hi_zyx"][0] - b["voxel_lo_zyx"][0] for b in meta.bricks] == [12, 11]
    assert resample_factors(meta) == pytest.approx((1.9, 2.9, 1.2))
    assert resample_line(meta) == (
        "resampled 1.9x, 2.9x, 1.2x along x, y, z to fit 12^3 bricks; "
        "--brick native keeps full resolution"
    )
    big = build_meta(odd_volume(), 2, 40)  # upsampled on every axis: nothing to say
    assert max(resample_factors(big)) < 1 and resample_line(big) is None


def test_in_memory_and_fixed_bricks_stay_cubic():
    prep = prepare(odd_volume(), 3, brick=16, progress=False)
    assert prep.meta.brick == 16 and prep.meta.brick_request == "16"
    assert all(b.scalar.shape == (16, 16, 16) for b in prep.bricks)
    assert all(b["texels_zyx"] == [16, 16, 16] for b in prep.meta.bricks)


def test_old_records_without_texels_read_as_cubic():
    meta = build_meta(odd_volume(), 2, 12)
    for info in meta.bricks:
        del info["texels_zyx"]
    assert texels_zyx(meta, meta.bricks[0]) == (12, 12, 12)
    assert resample_factors(meta) == pytest.approx((1.9, 2.9, 1.2))


@pytest.mark.parametrize(
    ("text", "value"),
    [("2G", 2 << 30), ("512M", 512 << 20), ("1.5GiB", 3 << 29), ("64k", 65536), ("4000", 4000)],
)
def test_memory_sizes(text, value):
    assert parse_memory(text) == value


@pytest.mark.parametrize("text", ["", "G", "2X", "-1G", "0", "0M", "1e9", "two"])
def test_bad_memory_sizes_name_the_option(text):
    with pytest.raises(UserError, match="^--memory-per-worker must be a size"):
        parse_memory(text)


def test_brick_requests():
    assert [parse_brick(t) for t in ("native", "AUTO", "256", 8, "1024")] == [
        "native",
        "auto",
        "256",
        "8",
        "1024",
    ]
    for bad in ("7", "2", "0", "1025", "-8", "nat", "12.5", ""):
        with pytest.raises(UserError, match="^--brick must be native, auto or an integer"):
            parse_brick(bad)


def test_budgets_that_no_brick_fits_and_bricks_above_the_budget():
    with pytest.raises(UserError, match=r"^--memory-per-worker 3K fits no brick"):
        brick_size("auto", "3K")
    with pytest.raises(UserError, match=r"^--brick 512 needs 896.0 MiB per worker, above"):
        brick_size("512", "512M")
    assert brick_size("256", "512M") == BrickSize("256", 512 << 20)
    assert f"{brick_size('256', '2G')}^3" == "256^3" and str(brick_size("native", "2G")) == "native"
    vol = odd_volume()
    need = (SHAPE[0] + 2) * (SHAPE[1] + 2) * (SHAPE[2] + 2) * BYTES_PER_TEXEL
    assert build_meta(vol, 1, native(need)).bricks[0]["texels_zyx"] == [25, 31, 21]
    with pytest.raises(
        UserError,
        match=r"^--brick native needs 111.3 KiB \(113925 bytes\) per worker, above "
        r"--memory-per-worker \(113924 bytes\)",
    ):
        build_meta(vol, 1, native(need - 1))

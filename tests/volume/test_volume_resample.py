"""Gradients and cubic resampling: ghosts make every brick equal the unsplit volume."""

from __future__ import annotations

import numpy as np
import pytest

from cluster.volume import Volume, direction_index, prepare
from cluster.volume.kdtree import World
from cluster.volume.prepare import build_meta
from cluster.volume.resample import (
    block_summary,
    brick_taps,
    catmull_rom,
    gradient_region,
    resample_fields,
    texel_geometry,
)

SHAPE = (14, 12, 16)
SPACING = (1.4, 1.0, 0.8)


def _volume(seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    z, y, x = np.meshgrid(*[np.arange(n) for n in SHAPE], indexing="ij")
    smooth = 100 * np.sin(x / 3.0) * np.cos(y / 4.0) + 20 * z
    return (smooth + rng.normal(0, 5, SHAPE) + 500).astype(np.float32)


def _reference_gradient(f: np.ndarray, spacing) -> list[np.ndarray]:
    """Central differences with edge-replicated neighbours, written independently."""
    p = np.pad(f.astype(np.float64), 1, mode="edge")
    c = (slice(1, -1),) * 3
    out = []
    for a in range(3):
        hi, lo = list(c), list(c)
        hi[a], lo[a] = slice(2, None), slice(None, -2)
        out.append((p[tuple(hi)] - p[tuple(lo)]) / (2 * spacing[a]))
    return out


def test_whole_gradient_matches_numpy_inside():
    f = _volume()
    _, g = gradient_region(f, (0, 0, 0), SHAPE, SPACING)
    ref = np.gradient(f.astype(np.float64), *SPACING)
    for a in range(3):
        inner = (slice(1, -1),) * 3
        np.testing.assert_allclose(g[a][inner], ref[a][inner], rtol=1e-5, atol=1e-3)
        np.testing.assert_allclose(g[a], _reference_gradient(f, SPACING)[a], rtol=1e-5, atol=1e-3)


@pytest.mark.parametrize("seed", range(5))
def test_region_gradients_equal_unsplit(seed):
    f = _volume(seed)
    whole_f, whole_g = gradient_region(f, (0, 0, 0), SHAPE, SPACING)
    rng = np.random.default_rng(seed)
    lo = [int(rng.integers(0, n - 1)) for n in SHAPE]
    hi = [int(rng.integers(lo[a] + 1, SHAPE[a] + 1)) for a in range(3)]
    sub = tuple(slice(lo[a], hi[a]) for a in range(3))
    rf, rg = gradient_region(f, tuple(lo), tuple(hi), SPACING)
    np.testing.assert_array_equal(rf, whole_f[sub])
    for a in range(3):
        np.testing.assert_array_equal(rg[a], whole_g[a][sub])


def test_catmull_rom_properties():
    t = np.linspace(0, 1, 11)
    w = catmull_rom(t)
    np.testing.assert_allclose(w.sum(axis=1), 1.0)
    np.testing.assert_allclose(w[0], [0, 1, 0, 0], atol=1e-15)
    # Reproduces linear functions exactly: taps at -1, 0, 1, 2.
    np.testing.assert_allclose(w @ np.array([-1.0, 0.0, 1.0, 2.0]), t, atol=1e-12)


def _cubic(d: np.ndarray) -> np.ndarray:
    """Keys cubic convolution kernel, a = -0.5 (= Catmull-Rom), by distance."""
    d = np.abs(d)
    return np.where(
        d <= 1,
        1.5 * d**3 - 2.5 * d**2 + 1,
        np.where(d < 2, -0.5 * d**3 + 2.5 * d**2 - 4 * d + 2, 0.0),
    )


def _brute_resample(f: np.ndarray, p_xyz: np.ndarray) -> np.ndarray:
    """Resample the whole volume at world points (m, 3), independently of the package."""
    n_xyz = np.array(SHAPE[::-1])
    s_xyz = np.array(SPACING[::-1])
    phys = n_xyz * s_xyz
    scale = 1 / phys.max()
    u = (p_xyz / scale + phys / 2) / s_xyz - 0.5  # continuous voxel index (x, y, z)
    base = np.floor(u).astype(int)
    total = np.zeros(len(p_xyz))
    for dz in range(-1, 3):
        for dy in range(-1, 3):
            for dx in range(-1, 3):
                idx = base + np.array([dx, dy, dz])
                w = np.prod(_cubic(u - idx), axis=1)
                c = np.clip(idx, 0, n_xyz - 1)
                total += w * f[c[:, 2], c[:, 1], c[:, 0]]
    return total


@pytest.mark.parametrize("workers", [1, 3, 4])
def test_brick_texels_equal_whole_volume_resampled(workers):
    f = _volume(1)
    grads = _reference_gradient(f, SPACING)  # (gz, gy, gx)
    vol = Volume(f, SPACING, "t", "t")
    meta = build_meta(vol, workers, 10)
    world = World(SHAPE, SPACING)
    rng = np.random.default_rng(workers)
    for info in meta.bricks:
        lo, hi = np.array(info["lo_xyz"]), np.array(info["hi_xyz"])
        taps = brick_taps(world, lo, hi, 10)
        scalar, grad = resample_fields(f, SPACING, taps, (0, 10))
        origin, step = texel_geometry(lo, hi, 10)
        picks = np.concatenate([rng.integers(0, 10, (200, 3)), [[0, 0, 0], [9, 9, 9]]])
        p = origin + picks[:, ::-1] * step  # picks are (k, j, i)
        k, j, i = picks.T
        np.testing.assert_allclose(scalar[k, j, i], _brute_resample(f, p), rtol=1e-4, atol=1e-2)
        for a_xyz in range(3):
            want = _brute_resample(grads[2 - a_xyz], p)
            np.testing.assert_allclose(grad[k, j, i, a_xyz], want, rtol=1e-3, atol=1e-2)


def test_texel_geometry_and_ghost_ranges():
    f = _volume()
    meta = build_meta(Volume(f, SPACING, "t", "t"), 3, 12)
    for info in meta.bricks:
        lo, hi = np.array(info["lo_xyz"]), np.array(info["hi_xyz"])
        origin, step = texel_geometry(lo, hi, 12)
        np.testing.assert_allclose(origin + 0.5 * step, lo)
        np.testing.assert_allclose(origin + 10.5 * step, hi)
        for a in range(3):
            assert info["ghost_lo_zyx"][a] <= info["voxel_lo_zyx"][a]
            assert info["ghost_hi_zyx"][a] >= info["voxel_hi_zyx"][a]
            assert 0 <= info["ghost_lo_zyx"][a] and info["ghost_hi_zyx"][a] <= SHAPE[a]


def test_block_summary_matches_brute_force():
    a = np.random.default_rng(0).integers(0, 256, (20, 17, 24)).astype(np.uint8)
    mn, mx = block_summary(a)
    assert mn.shape == (3, 3, 3)
    for bz in range(3):
        for by in range(3):
            for bx in range(3):
                blk = a[8 * bz : 8 * bz + 9, 8 * by : 8 * by + 9, 8 * bx : 8 * bx + 9]
                assert mn[bz, by, bx] == blk.min() and mx[bz, by, bx] == blk.max()


def test_brick_indices_follow_the_float_texels():
    f = _volume(2)
    prep = prepare(Volume(f, SPACING, "t", "t"), 2, 10, progress=False)
    world = World(SHAPE, SPACING)
    m = prep.meta
    for brick, info in zip(prep.bricks, m.bricks, strict=True):
        taps = brick_taps(world, np.array(info["lo_xyz"]), np.array(info["hi_xyz"]), 10)
        scalar, grad = resample_fields(f, SPACING, taps, (0, 10))
        np.testing.assert_array_equal(
            brick.scalar, np.searchsorted(m.thresholds.astype(np.float32), scalar, side="right")
        )
        mag = np.linalg.norm(grad.astype(np.float64), axis=-1)
        np.testing.assert_allclose(
            brick.magnitude, np.clip(np.rint(mag / m.magnitude_scale * 255), 0, 255), atol=1
        )
        live = brick.magnitude > 0
        agree = brick.direction[live] == direction_index(-grad[live].astype(np.float64))
        assert agree.mean() > 0.999
        assert np.all(brick.direction[~live] == 255)
        mn, mx = block_summary(brick.scalar)
        np.testing.assert_array_equal(brick.block_min, mn)
        np.testing.assert_array_equal(brick.block_max, mx)

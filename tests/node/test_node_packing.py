"""Pure-numpy parts of the renderers: the GL palette packing; the shared core's block
ranges, skipping maps and screen rectangle."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from cluster.node.core.occupancy import (
    block_occupancy,
    block_range,
    empty_distance,
    occupied_texel_box,
)
from cluster.node.gl.packing import ROWS_PER_SET, pack_palettes

pytestmark = pytest.mark.timeout(60)


def test_block_range_matches_brute_force():
    rng = np.random.default_rng(3)
    a = rng.integers(0, 256, (13, 17, 9), dtype=np.uint8)
    for block in (2, 4, 8):
        lo, hi = block_range(a, block)
        nb = [-(-n // block) for n in a.shape]
        assert lo.shape == tuple(nb)
        for k, j, i in np.ndindex(*nb):
            cell = a[k * block : k * block + block + 1, j * block : j * block + block + 1,
                     i * block : i * block + block + 1]  # fmt: skip
            assert lo[k, j, i] == cell.min() and hi[k, j, i] == cell.max()


def test_block_occupancy_is_any_visible_index_in_range():
    rng = np.random.default_rng(4)
    visible = rng.random(256) < 0.1
    bmin = rng.integers(0, 256, (5, 6, 7))
    bmax = np.minimum(255, bmin + rng.integers(0, 40, bmin.shape))
    occ = block_occupancy(visible, bmin, bmax)
    want = np.array(
        [visible[a : b + 1].any() for a, b in zip(bmin.ravel(), bmax.ravel(), strict=True)]
    )
    np.testing.assert_array_equal(occ.ravel(), want)


def test_empty_distance_is_chessboard_distance_to_an_occupied_block():
    rng = np.random.default_rng(5)
    occ = rng.random((7, 8, 9)) < 0.04
    occ[3, 4, 4] = True
    dist = empty_distance(occ)
    pts = np.argwhere(occ)
    for idx in np.ndindex(*occ.shape):
        want = 0 if occ[idx] else int(np.abs(pts - np.array(idx)).max(axis=1).min())
        assert dist[idx] == want
    assert (empty_distance(np.zeros((2, 2, 2), bool)) == 255).all()


def test_occupied_texel_box():
    occ = np.zeros((4, 5, 6), bool)
    assert occupied_texel_box(occ, 4) is None
    occ[1, 2, 3] = occ[2, 4, 1] = True
    lo, hi = occupied_texel_box(occ, 4)
    np.testing.assert_array_equal(lo, [4, 8, 4])  # x, y, z
    np.testing.assert_array_equal(hi, [16, 20, 12])


def test_pack_palettes_layout():
    k = 3
    rng = np.random.default_rng(6)
    pal = SimpleNamespace(
        tf=rng.random((k, 256, 4)), tone=rng.random((k, 256, 3)), sil=rng.random((k, 256)),
        spec=rng.random((k, 256, 3)), g1=rng.random((k, 256)), g2=rng.random((k, 256)),
        pos=rng.random((k, 256, 4)),
    )  # fmt: skip
    t = pack_palettes(pal)
    assert t.shape == (ROWS_PER_SET * k + 1, 256, 4) and t.dtype == np.float32
    s = 2
    np.testing.assert_allclose(t[5 * s + 0], pal.tf[s], rtol=1e-6)
    np.testing.assert_allclose(t[5 * s + 1, :, :3], pal.tone[s], rtol=1e-6)
    np.testing.assert_allclose(t[5 * s + 1, :, 3], pal.sil[s], rtol=1e-6)
    np.testing.assert_allclose(t[5 * s + 2, :, :3], pal.spec[s], rtol=1e-6)
    np.testing.assert_allclose(t[5 * s + 3, :, 0], pal.g1[s], rtol=1e-6)
    np.testing.assert_allclose(t[5 * s + 3, :, 1], pal.g2[s], rtol=1e-6)
    np.testing.assert_allclose(t[5 * s + 4], pal.pos[s], rtol=1e-6)
    np.testing.assert_allclose(t[-1, :, 3], pal.tf[:, :, 3].max(axis=0), rtol=1e-6)


@pytest.mark.parametrize("projection", ["orthographic", "perspective"])
def test_screen_rect_holds_every_pixel_whose_ray_meets_the_box(projection):
    from cluster.node.core.frames import screen_rect
    from cluster.style import Camera, View

    lo, hi = np.array([-0.3, -0.1, -0.4]), np.array([0.2, 0.35, 0.1])
    for eye in ([0.5, 0.7, 2.5], [-2.0, 0.3, 1.0], [0.2, -2.4, 0.3]):
        up = [0, 0, 1] if abs(eye[1]) > 2 else [0, 1, 0]
        cam = Camera.from_view(
            View.from_dict({"eye": eye, "up": up, "size": [40, 30], "projection": projection})
        )
        x0, y0, w, h = screen_rect(cam, lo, hi)
        o, d = cam.rays()
        with np.errstate(divide="ignore", invalid="ignore"):
            t1, t2 = (lo - o) / d, (hi - o) / d
        tmin = np.minimum(t1, t2).max(axis=-1)
        tmax = np.maximum(t1, t2).min(axis=-1)
        hit = tmax >= np.maximum(tmin, 0)
        inside = np.zeros_like(hit)
        inside[y0 : y0 + h, x0 : x0 + w] = True
        assert hit.any()
        assert not (hit & ~inside).any()
        assert inside.sum() <= 2 * hit.sum() + 4 * (w + h)  # and not much more

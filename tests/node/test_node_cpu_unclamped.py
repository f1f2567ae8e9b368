"""The CPU walk's unclamped reads (layout.I_UNCLAMPED): where the renderer allows them.

Inside the safe range of a ray (every sample owned), the kernel reads a
sample's 8 texel neighbours without clamping their indices. That is sound
only where the texels cover the owned box with a texel to spare inside, so
the renderer sets the flag per brick from its geometry; these tests check
that every brick the prep and the pyramid write gets it, that a brick
without the margin does not, and that the two walks draw the same image
(and the reference's).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from test_node_seams import STYLE as SEAMS_STYLE

from cluster.node.cpu import CpuBrickRenderer
from cluster.node.cpu import layout as L
from cluster.reference import render_brick
from cluster.style import Camera, View, build_palettes
from cluster.volume import prepare
from cluster.volume.pyramid import level_brick
from testkit.scenes import NATIVE, PYRAMID_SHAPE, PYRAMID_SPACING, blob_volume

STYLE = SEAMS_STYLE.patch({"sampling": 1.0})  # (the seams tests' set, every plane)


def _flag(brick, meta) -> int:
    with CpuBrickRenderer(brick, meta, threads=1) as r:
        return int(r._ipar[L.I_UNCLAMPED])


@pytest.mark.parametrize("workers", [1, 2, 3, 4])
def test_every_prepared_brick_reads_unclamped(workers):
    prep = prepare(blob_volume((13, 11, 9)), workers, brick=8, progress=False)
    assert [_flag(b, prep.meta) for b in prep.bricks] == [1] * len(prep.bricks)


def test_every_level_of_the_pyramid_reads_unclamped():
    prep = prepare(blob_volume(PYRAMID_SHAPE, PYRAMID_SPACING), 1, NATIVE, progress=False, levels=2)
    brick = prep.bricks[0]
    assert [_flag(level_brick(brick, k), prep.meta) for k in range(3)] == [1, 1, 1]


def test_a_brick_without_the_margin_reads_clamped():
    prep = prepare(blob_volume((13, 11, 9)), 1, brick=16, progress=False)
    brick = prep.bricks[0]
    # Its owned box grown past its last texels: samples there need the clamps.
    grown = dataclasses.replace(brick, hi_xyz=np.asarray(brick.hi_xyz) + np.asarray(brick.step_xyz))
    assert _flag(grown, prep.meta) == 0


@pytest.mark.parametrize("classification", ["corners", "interpolated"])
@pytest.mark.parametrize("eye", [[2.0, 1.4, 1.7], [0, 0, 3]], ids=["oblique", "axis"])
def test_the_clamped_and_unclamped_walks_draw_the_same_image(classification, eye):
    prep = prepare(blob_volume((13, 11, 9)), 2, brick=8, progress=False)
    style = STYLE.patch({"classification": classification})
    view = View.from_dict({"eye": eye, "size": [64, 64]})
    cam = Camera.from_view(view)
    pal = build_palettes(style, view, prep.meta, cam)
    for brick in prep.bricks:
        with CpuBrickRenderer(brick, prep.meta, threads=1) as r:
            fast = r.render(pal, cam).to_full()
            r._ipar[L.I_UNCLAMPED] = 0
            clamped = r.render(pal, cam).to_full()
        assert fast[..., 3].max() > 0.3
        np.testing.assert_allclose(fast, clamped, atol=1e-6)
        want = render_brick(brick, prep.meta, pal, cam).to_full()
        np.testing.assert_allclose(fast, want, atol=2 / 255)

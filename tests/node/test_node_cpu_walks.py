"""The corners walk compiled three times (cluster.node.cpu.ray): each draws the same image.

A frame without a 2-D TF, contours or a depth channel takes
``shade_ray_plain``, one with contours alone ``shade_ray_contours``; the
same frames with the halo's depth channel on take ``shade_ray``, and their
RGBA must not change by a bit's worth. All equal the reference.
"""

from __future__ import annotations

import numpy as np
import pytest

from cluster.node.cpu import CpuBrickRenderer
from cluster.reference import render_brick
from cluster.style import Camera, Style, View, build_palettes
from cluster.volume import prepare
from testkit.scenes import blob_volume

STYLE = Style.from_dict(
    {
        "sets": [
            {
                "transfer": {
                    "space": "index",
                    "points": [[0, 1, 1, 1, 0], [60, 0.9, 0.7, 0.5, 0.1], [255, 1, 1, 1, 0.7]],
                },
                "silhouette": {"enabled": True, "width": 0.3, "opacity": 0.8},
                "specular": {"enabled": True, "strength": 0.4, "shininess": 16},
            }
        ],
    }
)


@pytest.mark.parametrize("contours", [False, True], ids=["plain", "contours"])
@pytest.mark.parametrize("projection", ["orthographic", "perspective"])
def test_the_lean_and_the_full_corners_walk_draw_one_image(projection, contours):
    prep = prepare(blob_volume((13, 11, 9)), 2, brick=8, progress=False, curvature=contours)
    view = View.from_dict({"eye": [2.0, 1.4, 1.7], "size": [64, 64], "projection": projection})
    cam = Camera.from_view(view)
    style = STYLE
    if contours:
        style = Style.from_dict(
            {"sets": [dict(STYLE.to_dict()["sets"][0], silhouette={"thickness": 2.0})]}
        )
    plain = build_palettes(style, view, prep.meta, cam)
    with_depth = build_palettes(style.patch({"halo": {"enabled": True}}), view, prep.meta, cam)
    assert plain.hit_alpha == 0 < with_depth.hit_alpha
    assert bool(np.any(np.asarray(plain.sil_thickness) > 0)) == contours
    for brick in prep.bricks:
        with CpuBrickRenderer(brick, prep.meta, threads=1) as r:
            a = r.render(plain, cam)
            b = r.render(with_depth, cam)
        assert a.to_full()[..., 3].max() > 0.3
        assert b.depth_full() is not None
        np.testing.assert_allclose(a.to_full(), b.to_full(), atol=1e-6)
        want = render_brick(brick, prep.meta, plain, cam).to_full()
        np.testing.assert_allclose(a.to_full(), want, atol=2 / 255)

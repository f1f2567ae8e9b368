"""Split frames have no seams.

A view along an axis with an odd image side puts a column (or row) of ray
origins exactly on a k-d split plane; a ray lying in a brick's face must still
be drawn, by exactly one brick. Each (size, view) frame is rendered unsplit
once and compared with its splits into 2..8 bricks, cut on the unsplit brick's
texel grid (:func:`testkit.scenes.kd_split`) so the splits must match it.
"""

from __future__ import annotations

import numpy as np
import pytest

from cluster.compositing import composite_serial, visibility_order
from cluster.reference import render_brick
from cluster.style import Camera, Style, View, build_palettes
from testkit.scenes import blob_volume, kd_split, prepared, save_diff

pytestmark = pytest.mark.timeout(120)

SPLIT_TOL = 1e-4  # as test_node_render's split test
SIZES = [(511, 511), (509, 503), (512, 512)]
VIEWS = {
    "+x": {"eye": [3, 0, 0]},
    "-x": {"eye": [-3, 0, 0]},
    "+y": {"eye": [0, 3, 0], "up": [0, 0, 1]},
    "-y": {"eye": [0, -3, 0], "up": [0, 0, 1]},
    "+z": {"eye": [0, 0, 3]},
    "-z": {"eye": [0, 0, -3]},
    "+z-persp": {"eye": [0, 0, 3], "projection": "perspective", "fov_y": 40},
    "oblique": {"eye": [2.0, 1.4, 1.7]},
}
STYLE = Style.from_dict(
    {
        "sampling": 2.0,  # coarse planes: these frames are big
        "depth_cue": {"enabled": False},
        "sets": [
            {
                "transfer": {
                    "space": "index",
                    "points": [[0, 1, 1, 1, 0], [60, 0.9, 0.7, 0.5, 0.05], [255, 1, 1, 1, 0.6]],
                },
                "silhouette": {"enabled": True, "width": 0.3, "opacity": 0.8},
            }
        ],
    }
)


@pytest.fixture(scope="module")
def whole():
    """A 16-interval cube brick: the cuts of 2, 4 and 8 bricks fall on x, y, z = 0."""
    return prepared(blob_volume((14, 14, 14)), workers=1, brick=18)


@pytest.fixture(scope="module")
def split_renderers(ctx, whole):
    """BrickRenderers of every split (P = 2..8), built once for the module."""
    from cluster.node import BrickRenderer

    out = {}
    for p in range(2, 9):
        bricks, tree = kd_split(whole.bricks[0], p)
        out[p] = ([BrickRenderer(b, whole.meta, ctx) for b in bricks], tree)
    out[1] = ([BrickRenderer(whole.bricks[0], whole.meta, ctx)], {"brick": 0})
    yield out
    for renderers, _ in out.values():
        for r in renderers:
            r.release()


def lines_of(mask: np.ndarray) -> str:
    cols = np.flatnonzero(mask.any(axis=0))
    rows = np.flatnonzero(mask.any(axis=1))
    return f"columns {cols[:8].tolist()}, rows {rows[:8].tolist()}"


@pytest.mark.gl
@pytest.mark.parametrize("size", SIZES, ids=[f"{w}x{h}" for w, h in SIZES])
@pytest.mark.parametrize("name", list(VIEWS))
def test_split_frames_have_no_seams(split_renderers, whole, name, size, artifacts):
    # The volume fills the middle ~45% of the frame: rays off it are not cast.
    vw = View.from_dict({"ortho_height": 2.2, **VIEWS[name], "size": list(size)})
    cam = Camera.from_view(vw)
    pal = build_palettes(STYLE, vw, whole.meta, cam)

    def frame(p: int) -> np.ndarray:
        renderers, tree = split_renderers[p]
        parts = [r.render(pal, cam) for r in renderers]
        return composite_serial(parts, visibility_order(tree, cam)).to_full()

    want = frame(1)
    shown = want[..., 3] > 1e-3
    assert shown.mean() > 0.1, "the case must show something"
    # The one-brick frame itself: no empty line through the middle of the volume.
    w, h = size
    assert shown[h // 2, w // 3 : 2 * w // 3].all() and shown[h // 3 : 2 * h // 3, w // 2].all()
    for p in range(2, 9):
        got = frame(p)
        holes = shown & (got[..., 3] == 0)
        if holes.any() or float(np.abs(got - want).max()) > SPLIT_TOL:
            save_diff(artifacts, f"seam_{name}_{w}x{h}_p{p}", got, want)
        assert not holes.any(), f"{p} bricks: background where one brick draws: {lines_of(holes)}"
        err = float(np.abs(got - want).max())
        assert err <= SPLIT_TOL, f"{p} bricks: split differs by {err}"


@pytest.mark.parametrize("name", ["+x", "-y", "+z", "+z-persp"])
def test_reference_split_frames_have_no_seams(whole, name):
    """The numpy reference decides ownership per sample (no slab test): the same
    check on a small odd frame, pixel centres on the planes x, y, z = 0."""
    vw = View.from_dict({"ortho_height": 2.2, **VIEWS[name], "size": [41, 41]})
    cam = Camera.from_view(vw)
    pal = build_palettes(STYLE, vw, whole.meta, cam)
    want = render_brick(whole.bricks[0], whole.meta, pal, cam).to_full()
    shown = want[..., 3] > 1e-3
    assert shown[20, 14:27].all() and shown[14:27, 20].all()
    for p in (2, 4, 8):
        bricks, tree = kd_split(whole.bricks[0], p)
        parts = [render_brick(b, whole.meta, pal, cam) for b in bricks]
        got = composite_serial(parts, visibility_order(tree, cam)).to_full()
        holes = shown & (got[..., 3] == 0)
        assert not holes.any(), f"{p} bricks: background where one brick draws: {lines_of(holes)}"
        assert float(np.abs(got - want).max()) <= SPLIT_TOL

"""Clip planes (docs/contract.md#sampling): the view's ``clip`` keeps samples with
``n . p <= d``. GL against the numpy reference, split against unsplit, and
analytic cases (a plane keeping nothing, a plane keeping everything)."""

from __future__ import annotations

import numpy as np
import pytest

from cluster.compositing import composite_serial, visibility_order
from cluster.reference import render_brick
from cluster.style import Camera, View, build_palettes
from testkit.scenes import ORTHO, PERSP, gl_frame, kd_split, lit_style, save_diff

pytestmark = [pytest.mark.gl, pytest.mark.timeout(180)]

TOL = 2.0 / 255.0
SPLIT_TOL = 1e-4  # as test_node_render's split test

STYLE = lit_style(0.8)
CASES = {
    "axis_ortho": {**ORTHO, "clip": [[1, 0, 0, 0.04]]},
    "axis_persp": {**PERSP, "clip": [[0, 0, 1, -0.03]]},
    "oblique_ortho": {**ORTHO, "clip": [[1, 1, -0.5, 0.02]]},
    "oblique_persp": {**PERSP, "clip": [[-0.3, 1, 0.7, -0.05]]},
    "facing_ortho": {**ORTHO, "clip": [[-0.6, -0.5, -2.7, -0.1]]},  # normal along the view
    "corner_cut": {**PERSP, "clip": [[1, 0, 0, 0.1], [0, 1, 0, 0.05], [0, 0, 1, 0.12]]},
    "slab": {**ORTHO, "clip": [[0, 1, 0, 0.08], [0, -1, 0, 0.08]]},
    "six": {
        **PERSP,
        "clip": [[1, 0, 0, 0.2], [-1, 0, 0, 0.25], [0, 1, 0, 0.15], [0, -1, 0, 0.2]]
        + [[0, 0, 1, 0.3], [0, 0, -1, 0.1]],
    },
    # Rays of the middle column lie in the plane x = 0 (odd width, view along -z).
    "in_plane": {"eye": [0, 0, 3], "size": [41, 37], "clip": [[1, 0, 0, 0]]},
}


def inputs(meta, view_doc):
    vw = View.from_dict(view_doc)
    cam = Camera.from_view(vw)
    return build_palettes(STYLE, vw, meta, cam), cam


@pytest.mark.parametrize("name", sorted(CASES))
def test_clipped_frame_matches_reference(gl, blob, name, artifacts):
    brick = blob.bricks[0]
    pal, cam = inputs(blob.meta, CASES[name])
    want = render_brick(brick, blob.meta, pal, cam).to_full()
    got = gl_frame(gl, brick, blob.meta, pal, cam)
    unclipped_doc = {k: v for k, v in CASES[name].items() if k != "clip"}
    unclipped = render_brick(brick, blob.meta, *inputs(blob.meta, unclipped_doc)).to_full()
    err = float(np.abs(got - want).max())
    if err > TOL:
        save_diff(artifacts, f"clip_{name}", got, want)
    assert want[..., 3].max() > 0.3, "the case must show something"
    assert float(np.abs(want - unclipped).max()) > 0.1, "the planes must cut something"
    assert err <= TOL, f"{name}: max abs error {err:.4f}"


def test_clip_keeps_only_the_kept_side(blob):
    """Reference, view along -z, plane x <= 0: the right half is empty, the left
    half is the unclipped frame's (those rays never cross the plane)."""
    doc = {"eye": [0, 0, 3], "size": [40, 40]}
    pal, cam = inputs(blob.meta, {**doc, "clip": [[1, 0, 0, 0]]})
    clipped = render_brick(blob.bricks[0], blob.meta, pal, cam).to_full()
    pal0, cam0 = inputs(blob.meta, doc)
    whole = render_brick(blob.bricks[0], blob.meta, pal0, cam0).to_full()
    assert whole[:, 20:, 3].max() > 0.3
    assert np.all(clipped[:, 20:] == 0)
    np.testing.assert_array_equal(clipped[:, :20], whole[:, :20])


def test_jittered_clipped_frame_matches_reference(gl, blob, artifacts):
    brick = blob.bricks[0]
    pal, cam = inputs(blob.meta, CASES["oblique_persp"])
    want = render_brick(brick, blob.meta, pal, cam, seed=3).to_full()
    got = gl_frame(gl, brick, blob.meta, pal, cam, seed=3)
    err = float(np.abs(got - want).max())
    if err > TOL:
        save_diff(artifacts, "clip_jitter", got, want)
    assert err <= TOL


def test_a_plane_keeping_nothing_gives_an_empty_frame(gl, blob):
    doc = {**PERSP, "clip": [[0.2, 1, 0, -2.0]]}  # keeps y <= -2: outside the volume
    pal, cam = inputs(blob.meta, doc)
    got = gl_frame(gl, blob.bricks[0], blob.meta, pal, cam)
    assert got.shape == (32, 36, 4) and not got.any()
    assert not render_brick(blob.bricks[0], blob.meta, pal, cam).data.any()


def test_a_plane_keeping_everything_changes_nothing(gl, blob):
    pal, cam = inputs(blob.meta, {**ORTHO, "clip": [[1, -1, 0.5, 2.0]]})
    got = gl_frame(gl, blob.bricks[0], blob.meta, pal, cam)
    pal0, cam0 = inputs(blob.meta, ORTHO)
    np.testing.assert_array_equal(got, gl_frame(gl, blob.bricks[0], blob.meta, pal0, cam0))


@pytest.mark.parametrize("name", ["oblique_persp", "corner_cut", "in_plane"])
def test_clipped_split_equals_unsplit(gl, cube, name, artifacts):
    from cluster.node import BrickRenderer

    whole = cube.bricks[0]
    pal, cam = inputs(cube.meta, CASES[name])
    want = gl_frame(gl, whole, cube.meta, pal, cam, seed=2)
    assert want[..., 3].max() > 0.3
    for workers in (2, 3, 4, 8):
        bricks, tree = kd_split(whole, workers)
        parts = []
        for b in bricks:
            with BrickRenderer(b, cube.meta, gl) as r:
                parts.append(r.render(pal, cam, seed=2))
        got = composite_serial(parts, visibility_order(tree, cam)).to_full()
        err = float(np.abs(got - want).max())
        if err > SPLIT_TOL:
            save_diff(artifacts, f"clip_split_{name}_{workers}", got, want)
        assert err <= SPLIT_TOL, f"{workers} bricks, {name}: split differs by {err}"


def test_clipped_reference_split_equals_unsplit(cube):
    pal, cam = inputs(cube.meta, CASES["corner_cut"])
    want = render_brick(cube.bricks[0], cube.meta, pal, cam).to_full()
    bricks, tree = kd_split(cube.bricks[0], 4)
    parts = [render_brick(b, cube.meta, pal, cam) for b in bricks]
    got = composite_serial(parts, visibility_order(tree, cam)).to_full()
    assert want[..., 3].max() > 0.3
    assert float(np.abs(got - want).max()) <= SPLIT_TOL

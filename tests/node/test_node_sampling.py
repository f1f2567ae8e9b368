"""Jittered frames and drafts (docs/contract.md#sampling): GL against the numpy reference,
and split bricks against the whole one (tiny volumes, small images)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from cluster.compositing import composite_serial, visibility_order
from cluster.protocol.quality import RATIOS, Quality
from cluster.reference import render_brick
from cluster.style import Camera, Style, View, build_palettes
from cluster.style.sampling import frame_inputs, reduced_size
from testkit.scenes import ORTHO, PERSP, gl_frame, kd_split, lit_style, save_diff

pytestmark = [pytest.mark.gl, pytest.mark.timeout(180)]

TOL = 2.0 / 255.0
SPLIT_TOL = 1e-4  # as test_node_render: the same samples, texel coordinates rounded apart

# Coarse planes and a steep transfer function, so moving the samples shows.
STYLE = lit_style(
    1.5,
    [[0, 1, 1, 1, 0], [120, 0.9, 0.6, 0.4, 0], [140, 0.9, 0.5, 0.3, 0.9], [255, 1, 0.9, 0.8, 0.9]],
)
# A soft transfer function for split == unsplit: the bricks' texel coordinates
# round apart by ~1e-7 (their origins differ), which a steep one amplifies.
SOFT = lit_style(1.5)
VIEWS = {"ortho": ORTHO, "persp": PERSP}


def inputs(meta, view_doc, style=STYLE):
    vw = View.from_dict(view_doc)
    cam = Camera.from_view(vw)
    return build_palettes(style, vw, meta, cam), cam


@pytest.mark.parametrize("name", sorted(VIEWS))
@pytest.mark.parametrize("seed", [1, 2, 7])
def test_jittered_frame_matches_reference(gl, blob, name, seed, artifacts):
    brick = blob.bricks[0]
    pal, cam = inputs(blob.meta, VIEWS[name])
    want = render_brick(brick, blob.meta, pal, cam, seed=seed).to_full()
    got = gl_frame(gl, brick, blob.meta, pal, cam, seed)
    still = render_brick(brick, blob.meta, pal, cam).to_full()
    err = float(np.abs(got - want).max())
    if err > TOL:
        save_diff(artifacts, f"jitter_{name}_{seed}", got, want)
    assert want[..., 3].max() > 0.3, "the case must show something"
    # The jitter moves samples: the frame must differ from the still beyond the tolerance.
    assert float(np.abs(want - still).max()) > 5 * TOL
    assert err <= TOL, f"seed {seed} {name}: max abs error {err:.4f}"


def test_seed_zero_is_the_unjittered_frame(gl, blob):
    brick = blob.bricks[0]
    pal, cam = inputs(blob.meta, VIEWS["persp"])
    from cluster.node import BrickRenderer

    with BrickRenderer(brick, blob.meta, gl) as r:
        np.testing.assert_array_equal(
            r.render(pal, cam, seed=0).to_full(), r.render(pal, cam).to_full()
        )
    np.testing.assert_array_equal(
        render_brick(brick, blob.meta, pal, cam, seed=0).data,
        render_brick(brick, blob.meta, pal, cam).data,
    )


def test_negative_seed_is_refused(gl, blob):
    from cluster.node import BrickRenderer

    pal, cam = inputs(blob.meta, VIEWS["ortho"])
    with BrickRenderer(blob.bricks[0], blob.meta, gl) as r, pytest.raises(ValueError, match="seed"):
        r.render(pal, cam, seed=-1)


def split_frame(ctx, whole, meta, workers, pal, cam, seed):
    from cluster.node import BrickRenderer

    bricks, tree = kd_split(whole, workers)
    parts = []
    for b in bricks:
        with BrickRenderer(b, meta, ctx) as r:
            parts.append(r.render(pal, cam, seed=seed))
    return composite_serial(parts, visibility_order(tree, cam)).to_full()


@pytest.mark.parametrize("name", sorted(VIEWS))
def test_jittered_split_equals_unsplit(gl, cube, name, artifacts):
    whole = cube.bricks[0]
    pal, cam = inputs(cube.meta, VIEWS[name], SOFT)
    seed = 3
    want = gl_frame(gl, whole, cube.meta, pal, cam, seed)
    assert want[..., 3].max() > 0.3
    for workers in (1, 2, 3, 4):
        got = split_frame(gl, whole, cube.meta, workers, pal, cam, seed)
        err = float(np.abs(got - want).max())
        if err > SPLIT_TOL:
            save_diff(artifacts, f"jitter_split_{name}_{workers}", got, want)
        assert err <= SPLIT_TOL, f"{workers} bricks, {name}: split differs by {err}"


def test_jittered_reference_split_equals_unsplit(cube):
    whole = cube.bricks[0]
    pal, cam = inputs(cube.meta, VIEWS["persp"], SOFT)
    want = render_brick(whole, cube.meta, pal, cam, seed=5).to_full()
    bricks, tree = kd_split(whole, 3)
    parts = [render_brick(b, cube.meta, pal, cam, seed=5) for b in bricks]
    got = composite_serial(parts, visibility_order(tree, cam)).to_full()
    assert want[..., 3].max() > 0.3
    assert float(np.abs(got - want).max()) <= SPLIT_TOL


# -- drafts -------------------------------------------------------------------

DRAFT_VIEW = View.from_dict({"eye": [0.7, -0.5, 2.6], "size": [48, 40]})


def test_frame_inputs_of_a_still_are_the_plain_frame(blob):
    pal, cam = frame_inputs(STYLE, DRAFT_VIEW, blob.meta, Quality())
    plain = build_palettes(STYLE, DRAFT_VIEW, blob.meta)
    assert (cam.width, cam.height) == DRAFT_VIEW.size
    assert pal.ds == plain.ds and pal.corr_exponent == plain.corr_exponent


@pytest.mark.parametrize("ratio", RATIOS)
def test_frame_inputs_of_a_draft(blob, ratio):
    q = Quality(kind="draft", ratio=ratio, spacing=2.0, seed=4)
    pal, cam = frame_inputs(STYLE, DRAFT_VIEW, blob.meta, q)
    still = build_palettes(STYLE, DRAFT_VIEW, blob.meta)
    assert (cam.width, cam.height) == reduced_size(48, 40, ratio)
    assert cam.ortho_height == DRAFT_VIEW.ortho_height
    assert pal.ds == pytest.approx(2.0 * still.ds)
    assert pal.corr_exponent == pytest.approx(2.0 * still.corr_exponent)


@pytest.mark.parametrize("spacing", [1.0, 2.0, 4.0])
@pytest.mark.parametrize("ratio", RATIOS)
def test_jittered_draft_matches_reference(gl, blob, ratio, spacing, artifacts):
    q = Quality(kind="draft", ratio=ratio, spacing=spacing, seed=2)
    pal, cam = frame_inputs(STYLE, DRAFT_VIEW, blob.meta, q)
    brick = blob.bricks[0]
    want = render_brick(brick, blob.meta, pal, cam, seed=q.seed).to_full()
    got = gl_frame(gl, brick, blob.meta, pal, cam, q.seed)
    assert got.shape[:2] == (cam.height, cam.width)
    err = float(np.abs(got - want).max())
    if err > TOL:
        save_diff(artifacts, f"draft_{ratio}_{spacing}", got, want)
    assert want[..., 3].max() > 0.3, "the case must show something"
    assert err <= TOL, f"ratio {ratio} spacing {spacing}: max abs error {err:.4f}"


def test_draft_opacity_is_corrected_for_its_spacing(blob):
    """Opacity per unit length stays put: a draft's alpha is the still's, to one
    sample's worth of path length, on a soft ramp where sampling error is small."""
    soft = Style.from_dict(
        {
            "depth_cue": {"enabled": False},
            "sets": [
                {
                    "transfer": {
                        "space": "index",
                        "points": [[0, 1, 1, 1, 0], [255, 1, 1, 1, 0.3]],
                    },
                    "silhouette": {"enabled": False},
                    "specular": {"enabled": False},
                }
            ],
        }
    )
    brick = blob.bricks[0]
    pal, cam = frame_inputs(soft, DRAFT_VIEW, blob.meta, Quality())
    still = render_brick(brick, blob.meta, pal, cam).to_full()[..., 3]
    q = Quality(kind="draft", spacing=4.0)
    pal4, cam4 = frame_inputs(soft, DRAFT_VIEW, blob.meta, q)
    draft = render_brick(brick, blob.meta, pal4, cam4).to_full()[..., 3]
    uncorrected = dataclasses.replace(pal4, corr_exponent=pal.corr_exponent)
    thin = render_brick(brick, blob.meta, uncorrected, cam4).to_full()[..., 3]
    centre = (slice(14, 26), slice(18, 30))
    assert still[centre].min() > 0.3
    assert np.abs(draft - still)[centre].max() < 0.08
    assert (still - thin)[centre].min() > 0.1  # without the correction: far too thin


def test_jittered_draft_split_equals_unsplit(gl, cube, artifacts):
    q = Quality(kind="draft", ratio=0.5, spacing=2.0, seed=6)
    pal, cam = frame_inputs(SOFT, View.from_dict(VIEWS["persp"]), cube.meta, q)
    whole = cube.bricks[0]
    want = gl_frame(gl, whole, cube.meta, pal, cam, q.seed)
    assert want[..., 3].max() > 0.3
    for workers in (2, 3, 4):
        got = split_frame(gl, whole, cube.meta, workers, pal, cam, q.seed)
        err = float(np.abs(got - want).max())
        if err > SPLIT_TOL:
            save_diff(artifacts, f"draft_split_{workers}", got, want)
        assert err <= SPLIT_TOL, f"{workers} bricks: draft split differs by {err}"

"""Drafts from the pyramid's levels (``prep --levels``, ``serve --draft-levels``).

A :class:`LevelRenderer` draws a draft at the coarsest level whose texels are
at most its sample spacing along the ray and half its pixel across it, and a
still at level 0; each level's frame on the CPU and GL backends equals the
numpy reference renderer on that level's brick within 2/255, the split bricks
composite to the unsplit frame at every level (P = 1..4, prepared apart),
and the offline pipeline's frames without ``draft_levels`` are those of
level 0 bit for bit.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_node_render import ALL, CASES, TOL, one_set, style, view

from cluster.compositing import composite_serial, visibility_order
from cluster.node.cpu import CpuBrickRenderer
from cluster.node.levels import LevelRenderer, pixel_footprint
from cluster.offline import OfflineRenderer
from cluster.protocol.quality import Quality
from cluster.reference import render_brick
from cluster.style import Camera, Style, View
from cluster.style.sampling import frame_inputs
from cluster.volume import prepare, write_prepared
from cluster.volume.pyramid import draft_level, level_brick, level_meta, texel_size
from testkit.scenes import NATIVE, PYRAMID_SHAPE, PYRAMID_SPACING, blob_volume, save_diff

pytestmark = pytest.mark.timeout(300)

SHAPE, SPACING = PYRAMID_SHAPE, PYRAMID_SPACING
SPLIT_TOL = 1e-4  # as the native split tests
#: A still pixel of VIEW covers one level-0 texel (a draft pixel 1 / ratio of them).
PIXELS = 64
#: (quality, the level it draws at on VIEW with two coarser levels): along the ray
#: 2^k <= spacing (ds = spacing texels at sampling 1), across it 2^k <= 1 / (2 ratio).
QUALITIES = [
    (Quality("still"), 0),
    (Quality("still", seed=2, pass_index=2, passes=3), 0),
    (Quality("draft", ratio=1.0, spacing=8.0, seed=3), 0),
    (Quality("draft", ratio=0.5, spacing=2.0, seed=1), 0),
    (Quality("draft", ratio=0.25, spacing=1.5), 0),
    (Quality("draft", ratio=0.25, spacing=2.0, seed=1), 1),
    (Quality("draft", ratio=0.25, spacing=8.0), 1),
    (Quality("draft", ratio=0.125, spacing=3.0, seed=2), 1),
    (Quality("draft", ratio=0.125, spacing=4.0, seed=1), 2),
    (Quality("draft", ratio=0.125, spacing=8.0), 2),
]


def texel_view(meta, projection="orthographic"):
    """A PIXELS^2 view of the blob whose still pixel is one level-0 texel at the target."""
    height = PIXELS * texel_size(meta)
    doc = {"eye": [0.5, 0.6, 2.7], "size": [PIXELS, PIXELS], "ortho_height": height}
    if projection == "perspective":
        fov = 2 * math.degrees(math.atan(height / 2 / math.dist((0.5, 0.6, 2.7), (0, 0, 0))))
        doc.update(projection="perspective", fov_y=fov)
    return View.from_dict(doc)


@pytest.fixture(scope="module")
def volume():
    return blob_volume(SHAPE, SPACING)


@pytest.fixture(scope="module")
def one(volume):
    return prepare(volume, 1, NATIVE, progress=False, levels=2)


@pytest.mark.parametrize(
    "ds, footprint, levels, k",
    [(2, 4, 2, 1), (2, 3.9, 2, 0), (1.9, 100, 2, 0), (4, 8, 2, 2), (4, 7.9, 2, 1),
     (8, 100, 2, 2), (8, 100, 5, 3), (8, 100, 0, 0), (0.5, 0.5, 2, 0)],
)  # fmt: skip
def test_the_rule(ds, footprint, levels, k):
    assert draft_level(ds, footprint, 1.0, levels) == k
    assert draft_level(ds * 0.01, footprint * 0.01, 0.01, levels) == k  # in any unit


@pytest.mark.parametrize("projection", ["orthographic", "perspective"])
def test_the_level_of_each_quality(one, projection):
    st = style([one_set()], sampling=1.0)
    vw = texel_view(one.meta, projection)
    assert pixel_footprint(Camera.from_view(vw)) == pytest.approx(texel_size(one.meta))
    with LevelRenderer(one.bricks[0], one.meta, "cpu") as lr:
        assert lr.levels == 2
        for quality, k in QUALITIES:
            lr.choose(quality)
            pal, cam = frame_inputs(st, vw, one.meta, quality)
            assert lr.level_of(pal, cam) == k, quality
    plain = prepare(blob_volume(SHAPE, SPACING), 1, NATIVE, progress=False)
    with LevelRenderer(plain.bricks[0], plain.meta, "cpu") as lr:  # no pyramid: level 0
        lr.choose(QUALITIES[-1][0])
        pal, cam = frame_inputs(st, vw, one.meta, QUALITIES[-1][0])
        assert lr.levels == 0 and lr.level_of(pal, cam) == 0


@pytest.mark.parametrize("name", ["plain", "perspective_all"])
def test_a_draft_at_level_k_equals_the_reference_on_level_k(one, name, artifacts):
    st, vw = CASES[name]
    brick, meta = one.bricks[0], one.meta
    with LevelRenderer(brick, meta, "cpu") as lr, CpuBrickRenderer(brick, meta) as plain:
        for k, seed in ((0, 0), (1, 1), (2, 2)):
            # full ratio, so every level draws the whole view (the level forced, not chosen)
            quality = Quality("draft", ratio=1.0, spacing=float(2**k), seed=seed)
            pal, cam = frame_inputs(st, vw, meta, quality)
            got = lr.renderers[k].render(pal, cam, seed=seed).to_full()
            want = render_brick(level_brick(brick, k), level_meta(meta, k), pal, cam, seed=seed)
            want = want.to_full()
            err = float(np.abs(got - want).max())
            if err > TOL:
                save_diff(artifacts, f"pyramid_{name}_{k}", got, want)
            assert want[..., 3].max() > 0.2, "the case must show something"
            assert err <= TOL, f"level {k} differs from the reference by {err:.4f}"
            same = plain.render(pal, cam, seed=seed).to_full()
            if k == 0:  # level 0: the plain renderer's frame, bit for bit
                np.testing.assert_array_equal(got, same)
            else:  # a coarser level draws another frame
                assert not np.array_equal(got, same)
        st1, tv = style([one_set()], sampling=1.0), texel_view(meta)
        for quality, k in QUALITIES:  # and each quality is drawn at its level
            pal, cam = frame_inputs(st1, tv, meta, quality)
            lr.choose(quality)
            got = lr.render(pal, cam, seed=quality.seed).to_full()
            assert lr.level == k
            with CpuBrickRenderer(level_brick(brick, k), level_meta(meta, k)) as at_k:
                np.testing.assert_array_equal(
                    got, at_k.render(pal, cam, seed=quality.seed).to_full()
                )


@pytest.mark.parametrize("workers", [2, 3, 4])
def test_split_equals_unsplit_at_every_level(volume, one, workers):
    doc = style([one_set(**ALL)], depth=True).to_dict()  # (the native split test's frame)
    for s in doc["sets"]:  # soft enough that no ray reaches the CPU kernel's opacity stop
        s["transfer"]["points"] = [[*p[:4], 0.2 * p[4]] for p in s["transfer"]["points"]]
    st = Style.from_dict(doc)
    vw = view(eye=(1.1, 0.8, 2.0), projection="perspective")
    split = prepare(volume, workers, NATIVE, progress=False, levels=2)
    for k in (0, 1, 2):
        quality = Quality("draft", ratio=1.0, spacing=float(2**k)) if k else Quality("still")
        pal, cam = frame_inputs(st, vw, one.meta, quality)  # full ratio: the level forced
        frames = []
        for prep in (one, split):
            meta = level_meta(prep.meta, k)
            order = visibility_order(prep.meta.tree, cam)
            ref = [render_brick(level_brick(b, k), meta, pal, cam) for b in prep.bricks]
            cpu = []
            for b in prep.bricks:
                with LevelRenderer(b, prep.meta, "cpu") as lr:
                    cpu.append(lr.renderers[k].render(pal, cam))
            frames.append(
                (composite_serial(ref, order).to_full(), composite_serial(cpu, order).to_full())
            )
        (whole_ref, whole_cpu), (got_ref, got_cpu) = frames
        assert 0.2 < whole_ref[..., 3].max() < 0.95
        assert float(np.abs(got_ref - whole_ref).max()) <= SPLIT_TOL, (k, "reference")
        assert float(np.abs(got_cpu - whole_cpu).max()) <= SPLIT_TOL, (k, "cpu")


def test_offline_frames_use_the_levels_only_when_asked(one, tmp_path):
    st, vw = style([one_set()], sampling=1.0), texel_view(one.meta)
    path = write_prepared(one, tmp_path / "p.h5")
    draft = Quality("draft", ratio=0.25, spacing=2.0, seed=1)
    with (
        OfflineRenderer(path, backend="cpu") as plain,
        OfflineRenderer(path, backend="cpu", draft_levels=True) as levels,
    ):
        assert not isinstance(plain.renderers[0], LevelRenderer)
        for quality in (Quality("still"), draft):
            a, _ = plain.render_pass(st, vw, quality)
            b, _ = levels.render_pass(st, vw, quality)
            with CpuBrickRenderer(one.bricks[0], one.meta) as r:  # (the draft: level 1)
                pal, cam = frame_inputs(st, vw, one.meta, quality)
                np.testing.assert_array_equal(a, r.render(pal, cam, seed=quality.seed).to_full())
            if quality.kind == "still":
                np.testing.assert_array_equal(a, b)
            else:
                assert not np.array_equal(a, b)


def test_gl_draws_each_quality_at_its_level(one, gl, artifacts):
    st, vw = style([one_set(**ALL)], sampling=1.0), texel_view(one.meta)
    brick, meta = one.bricks[0], one.meta
    with LevelRenderer(brick, meta, "gl", gl) as lr:
        for quality, k in QUALITIES:
            pal, cam = frame_inputs(st, vw, meta, quality)
            lr.choose(quality)
            got = lr.render(pal, cam, seed=quality.seed).to_full()
            assert lr.level == k
            want = render_brick(level_brick(brick, k), level_meta(meta, k), pal, cam,
                                seed=quality.seed).to_full()  # fmt: skip
            err = float(np.abs(got - want).max())
            if err > TOL:
                save_diff(artifacts, f"pyramid_gl_{k}_{quality.ratio:g}", got, want)
            assert err <= TOL, f"{quality}: GL level {k} differs by {err:.4f}"

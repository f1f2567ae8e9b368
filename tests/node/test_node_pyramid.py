"""Drafts from the pyramid's levels (``prep --levels``, ``serve --draft-levels``).

A :class:`LevelRenderer` draws a draft of ratio ``r`` and spacing ``s`` at
level ``min(N, floor(log2 s), floor(log2(1 / r)) - 1)`` and a still at level
0; each level's frame on the CPU backend equals the numpy reference renderer
on that level's brick within 2/255, the split bricks composite to the
unsplit frame at every level (P = 1..4, prepared apart), and the offline
pipeline's frames without ``draft_levels`` are those of level 0 bit for bit.
"""

from __future__ import annotations

import numpy as np
import pytest
from test_node_render import ALL, CASES, TOL, one_set, style, view

from cluster.compositing import composite_serial, visibility_order
from cluster.node.cpu import CpuBrickRenderer
from cluster.node.levels import LevelRenderer
from cluster.offline import OfflineRenderer
from cluster.protocol.quality import Quality
from cluster.reference import render_brick
from cluster.style import Style
from cluster.style.sampling import frame_inputs
from cluster.volume import prepare, write_prepared
from cluster.volume.bricksize import BrickSize
from cluster.volume.pyramid import level_brick, level_meta
from testkit.scenes import blob_volume, save_diff

pytestmark = pytest.mark.timeout(300)

NATIVE = BrickSize("native", 1 << 30)
SHAPE = (35, 33, 37)
SPACING = (1.3, 1.0, 0.8)
SPLIT_TOL = 1e-4  # as the native split tests
#: (quality, the level it draws at) with two coarser levels.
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
]


@pytest.fixture(scope="module")
def volume():
    return blob_volume(SHAPE, SPACING)


@pytest.fixture(scope="module")
def one(volume):
    return prepare(volume, 1, NATIVE, progress=False, levels=2)


def test_the_level_of_each_quality(one):
    with LevelRenderer(one.bricks[0], one.meta, "cpu") as lr:
        assert lr.levels == 2
        for quality, k in QUALITIES:
            assert lr.choose(quality) == k, quality
    with LevelRenderer(prepare(blob_volume(SHAPE, SPACING), 1, NATIVE, progress=False).bricks[0],
                       one.meta, "cpu") as lr:  # fmt: skip
        assert lr.levels == 0 and lr.choose(QUALITIES[-1][0]) == 0  # no pyramid: level 0


@pytest.mark.parametrize("name", ["plain", "perspective_all"])
def test_a_draft_at_level_k_equals_the_reference_on_level_k(one, name, artifacts):
    st, vw = CASES[name]
    brick, meta = one.bricks[0], one.meta
    with LevelRenderer(brick, meta, "cpu") as lr, CpuBrickRenderer(brick, meta) as plain:
        for k, seed in ((0, 0), (1, 1), (2, 2)):
            # full ratio, so every level draws the whole view (the level forced, not chosen)
            quality = Quality("draft", ratio=1.0, spacing=float(2**k), seed=seed)
            pal, cam = frame_inputs(st, vw, meta, quality)
            lr.level = k
            got = lr.render(pal, cam, seed=seed).to_full()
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
        for quality, k in QUALITIES:  # and each quality is drawn at its level
            pal, cam = frame_inputs(st, vw, meta, quality)
            lr.choose(quality)
            got = lr.render(pal, cam, seed=quality.seed).to_full()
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
                    lr.level = k
                    cpu.append(lr.render(pal, cam))
            frames.append(
                (composite_serial(ref, order).to_full(), composite_serial(cpu, order).to_full())
            )
        (whole_ref, whole_cpu), (got_ref, got_cpu) = frames
        assert 0.2 < whole_ref[..., 3].max() < 0.95
        assert float(np.abs(got_ref - whole_ref).max()) <= SPLIT_TOL, (k, "reference")
        assert float(np.abs(got_cpu - whole_cpu).max()) <= SPLIT_TOL, (k, "cpu")


def test_offline_frames_use_the_levels_only_when_asked(one, tmp_path):
    st, vw = CASES["plain"]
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
            with CpuBrickRenderer(one.bricks[0], one.meta) as r:
                pal, cam = frame_inputs(st, vw, one.meta, quality)
                np.testing.assert_array_equal(a, r.render(pal, cam, seed=quality.seed).to_full())
            if quality.kind == "still":
                np.testing.assert_array_equal(a, b)
            else:
                assert not np.array_equal(a, b)

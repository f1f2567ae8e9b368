"""The CPU backend's interpolated classification (docs/contract.md#classification).

:class:`cluster.node.cpu.CpuBrickRenderer` against the numpy reference
(``cluster.reference.render_brick``, whose ``classify_interpolated`` states the
mode) within 2/255 per channel on every feature, several sets, both transfer
spaces, both projections, jittered frames, drafts and clip planes; split
bricks (P = 1..8, odd sizes, axis views) against the whole one; a constant
volume and a checkerboard (no gradient to normalise) finite, symmetric and as
the reference; the skipping rule (the neighbours' index range, not their own
indices); the kernel's range table against a brute-force one. The corners
mode's own tests (test_node_cpu.py and the adopted GL modules) are unchanged.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from test_node_random import random_case

from cluster.compositing import composite_serial, visibility_order
from cluster.node.core.frames import STOP_ALPHA
from cluster.node.core.occupancy import block_range
from cluster.node.cpu import CpuBrickRenderer
from cluster.node.cpu.interpolated import highlight
from cluster.node.cpu.tables import range_alpha_bits
from cluster.protocol.quality import Quality
from cluster.reference import render_brick
from cluster.style import Camera, Style, View, build_palettes
from cluster.style.sampling import frame_inputs
from cluster.volume import Volume
from testkit.scenes import PERSP, blob_volume, kd_split, prepared, save_diff

pytestmark = pytest.mark.timeout(300)

TOL = 2.0 / 255.0
SPLIT_TOL = 1e-4  # as the corners split tests: the same samples, texel coordinates rounded apart
OFF = {"enabled": False}
TF = {
    "space": "index",
    "points": [
        [0, 1, 1, 1, 0],
        [70, 0.9, 0.6, 0.4, 0.0],
        [150, 0.9, 0.7, 0.5, 0.45],
        [255, 1, 0.95, 0.9, 0.9],
    ],
}
ALL = {
    "tone": {
        "enabled": True,
        "keys": [[-1, 0.3, 0.35, 0.7], [0.1, 0.6, 0.6, 0.6], [1, 1, 0.9, 0.6]],
    },
    "silhouette": {
        "enabled": True,
        "width": 0.3,
        "fade": 0.2,
        "opacity": 0.8,
        "color": [0.1, 0, 0.2],
    },
    "specular": {"enabled": True, "strength": 0.5, "shininess": 8, "color": [1, 1, 0.9]},
    "gradient": {"tone": [[0, 0.3], [0.5, 1]], "outline": [[0, 0], [0.2, 1], [1, 1]]},
    "position": {
        "enabled": True,
        "space": "object",
        "axis": [0, 1, 0],
        "points": [[0, 1, 0.8, 0.8, 0.2], [1, 0.8, 1, 1, 1]],
    },
}
LIT = dict(ALL, position=OFF)
DEPTH = {"enabled": True, "near": [1, 0.95, 0.8], "far": [0.4, 0.5, 1.0]}


def one_set(**features) -> dict:
    """A set with every feature off except those given."""
    s = {"transfer": TF, "tone": OFF, "silhouette": OFF, "specular": OFF, "position": OFF}
    s["gradient"] = {"tone": [[0, 1], [1, 1]], "outline": [[0, 1], [1, 1]]}
    s.update(features)
    return s


def style(sets, depth=False, sampling=0.9, classification="interpolated", **kw) -> Style:
    doc = {"sampling": sampling, "depth_cue": DEPTH if depth else OFF, "sets": sets}
    return Style.from_dict({**doc, "classification": classification, **kw})


def view(eye=(0.5, 0.6, 2.7), size=(40, 36), **kw) -> View:
    return View.from_dict({"eye": list(eye), "size": list(size), **kw})


def inputs(st, vw, meta):
    cam = Camera.from_view(vw)
    return build_palettes(st, vw, meta, cam), cam


def frame(brick, meta, pal, cam, seed=0, **kw) -> np.ndarray:
    with CpuBrickRenderer(brick, meta, **kw) as r:
        return r.render(pal, cam, seed=seed).to_full()


def check(prep, pal, cam, name, artifacts, seed=0, brick_index=0) -> float:
    """CPU == reference within TOL on one brick; returns the max difference."""
    assert pal.interpolated
    brick = prep.bricks[brick_index]
    want = render_brick(brick, prep.meta, pal, cam, seed=seed).to_full()
    got = frame(brick, prep.meta, pal, cam, seed)
    assert np.isfinite(got).all()
    err = float(np.abs(got - want).max())
    if err > TOL:
        save_diff(artifacts, f"cpu_interp_{name}", got, want)
    assert want[..., 3].max() > 0.2, "the case must show something"
    assert err <= TOL, f"{name}: max abs error {err:.4f} > {TOL:.4f}"
    return err


VALUE_TF = {
    "space": "value",
    "points": [[0, 1, 1, 1, 0], [250, 0.8, 0.5, 0.3, 0.0], [700, 0.9, 0.7, 0.4, 0.5]]
    + [[1200, 1, 1, 0.9, 0.8]],
}
SECOND_TF = {
    "space": "index",
    "points": [[0, 0.2, 0.3, 1, 0.05], [100, 0.2, 0.4, 1, 0.1], [101, 0, 0, 0, 0]],
}
THIRD_TF = {"space": "index", "points": [[180, 1, 0.2, 0.1, 0], [230, 1, 0.2, 0.1, 0.8]]}
FAINT_TF = {"space": "index", "points": [[0, 1, 1, 1, 0], [255, 1, 1, 1, 0.2]]}
CASES = {
    "plain": (style([one_set()]), view()),
    "tone": (style([one_set(tone=ALL["tone"])]), view()),
    "silhouette": (style([one_set(silhouette=ALL["silhouette"])]), view()),
    "silhouette_hard_edge": (
        style([one_set(silhouette=dict(ALL["silhouette"], fade=0.0, width=0.4))]),
        view(),
    ),
    "specular": (style([one_set(specular=ALL["specular"])]), view()),
    "specular_sharp": (
        style([one_set(specular=dict(ALL["specular"], shininess=64, strength=1.0))]),
        view(eye=(-0.4, 0.3, 2.8)),
    ),
    "gradient": (style([one_set(gradient=ALL["gradient"])]), view()),
    "depth_cue": (style([one_set()], depth=True), view()),
    "position_object": (style([one_set(position=ALL["position"])]), view()),
    "position_view": (
        style([one_set(position=dict(ALL["position"], space="view", axis=[0, 0, -1]))]),
        view(),
    ),
    "value_space": (style([one_set(**ALL, transfer=VALUE_TF)], depth=True), view()),
    "ortho_all": (style([one_set(**ALL)], depth=True), view(eye=(1.9, 1.2, 1.6))),
    "perspective_all": (
        style([one_set(**ALL)], depth=True),
        view(eye=(0.9, -0.7, 2.2), projection="perspective", fov_y=35),
    ),
    "three_sets_all": (
        style(
            [
                one_set(**ALL),
                one_set(**LIT, transfer=SECOND_TF),
                one_set(tone=ALL["tone"], transfer=THIRD_TF),
            ],
            depth=True,
            sampling=0.6,
        ),
        view(eye=(-1.2, 1.0, 2.3), up=(0.2, 1, 0)),
    ),
    "eight_sets": (
        style([one_set(**ALL, transfer=FAINT_TF)] * 7 + [one_set(**LIT, transfer=VALUE_TF)]),
        view(eye=(0.3, -1.0, 2.4)),
    ),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_matches_reference(blob, name, artifacts):
    st, vw = CASES[name]
    check(blob, *inputs(st, vw, blob.meta), name, artifacts)


SIDES = {
    "+x": (2.6, 0.15, 0.1),
    "-x": (-2.6, -0.1, 0.15),
    "+y": (0.1, 2.6, 0.15),
    "-y": (-0.15, -2.6, 0.1),
    "+z": (0.15, 0.1, 2.6),
    "-z": (0.1, -0.15, -2.6),
}


@pytest.mark.parametrize("side", sorted(SIDES))
def test_each_side_matches_reference(blob, side, artifacts):
    up = (0, 0, 1) if "y" in side else (0, 1, 0)
    vw = view(eye=SIDES[side], up=up, size=(32, 32))
    st = style([one_set(**ALL)], depth=True, sampling=1.0)
    check(blob, *inputs(st, vw, blob.meta), f"side{side}", artifacts)


@pytest.mark.parametrize("seed", range(24))
def test_random_styles_match_reference(blob, seed, artifacts):
    st, vw = random_case(seed)
    st = dataclasses.replace(st, classification="interpolated")
    pal, cam = inputs(st, vw, blob.meta)
    want = render_brick(blob.bricks[0], blob.meta, pal, cam).to_full()
    got = frame(blob.bricks[0], blob.meta, pal, cam)
    err = float(np.abs(got - want).max())
    if err > TOL:
        save_diff(artifacts, f"cpu_interp_random_{seed}", got, want)
    assert err <= TOL, f"seed {seed} ({len(st.sets)} sets): max abs error {err:.4f}"


def test_a_brick_of_a_real_split_matches_reference(artifacts):
    prep = prepared(blob_volume(), workers=3, brick=16)
    st = style([one_set(**ALL)], depth=True)
    pal, cam = inputs(st, view(eye=(1.1, 0.8, 2.0), projection="perspective"), prep.meta)
    for i in range(3):
        check(prep, pal, cam, f"split3_{i}", artifacts, brick_index=i)


def test_the_mode_changes_the_frame_and_modes_alternate_on_one_renderer(blob):
    """The interpolated frame is not the corners one, and one renderer switching
    modes frame by frame gives each mode's own frame, bit for bit."""
    st_i, vw = CASES["ortho_all"]
    pal_i, cam = inputs(st_i, vw, blob.meta)
    pal_c, _ = inputs(dataclasses.replace(st_i, classification="corners"), vw, blob.meta)
    brick = blob.bricks[0]
    want_i = frame(brick, blob.meta, pal_i, cam)
    want_c = frame(brick, blob.meta, pal_c, cam)
    assert float(np.abs(want_i - want_c).max()) > 10 * TOL
    with CpuBrickRenderer(brick, blob.meta) as r:
        for pal, want in [(pal_c, want_c), (pal_i, want_i), (pal_c, want_c), (pal_i, want_i)]:
            np.testing.assert_array_equal(r.render(pal, cam).to_full(), want)


def test_skip_block_size_and_thread_count_do_not_change_the_image(blob):
    st, vw = CASES["three_sets_all"]
    pal, cam = inputs(st, vw, blob.meta)
    images = [frame(blob.bricks[0], blob.meta, pal, cam, block=b) for b in (2, 4, 8)]
    images.append(frame(blob.bricks[0], blob.meta, pal, cam, threads=1))
    for img in images[1:]:
        np.testing.assert_allclose(img, images[0], atol=1e-5)


# -- jitter, drafts, clip planes ------------------------------------------------

LIT_STYLE = style([one_set(**LIT)], depth=True, sampling=1.5)
ORTHO_DOC = {"eye": [0.6, 0.5, 2.7], "size": [36, 32]}


@pytest.mark.parametrize("doc", [ORTHO_DOC, PERSP], ids=["ortho", "persp"])
@pytest.mark.parametrize("seed", [1, 7])
def test_jittered_frame_matches_reference(blob, doc, seed, artifacts):
    pal, cam = inputs(LIT_STYLE, View.from_dict(doc), blob.meta)
    still = render_brick(blob.bricks[0], blob.meta, pal, cam).to_full()
    moved = render_brick(blob.bricks[0], blob.meta, pal, cam, seed=seed).to_full()
    assert float(np.abs(moved - still).max()) > 5 * TOL, "the jitter must move samples"
    check(blob, pal, cam, f"jitter_{seed}", artifacts, seed=seed)


@pytest.mark.parametrize("ratio, spacing", [(1.0, 2.0), (0.5, 1.0), (0.25, 4.0)])
def test_jittered_draft_matches_reference(blob, ratio, spacing, artifacts):
    q = Quality(kind="draft", ratio=ratio, spacing=spacing, seed=2)
    vw = View.from_dict({"eye": [0.7, -0.5, 2.6], "size": [48, 40]})
    pal, cam = frame_inputs(LIT_STYLE, vw, blob.meta, q)
    check(blob, pal, cam, f"draft_{ratio}_{spacing}", artifacts, seed=q.seed)


CLIPS = {
    "oblique_persp": {**PERSP, "clip": [[-0.3, 1, 0.7, -0.05]]},
    "corner_cut": {**PERSP, "clip": [[1, 0, 0, 0.1], [0, 1, 0, 0.05], [0, 0, 1, 0.12]]},
    "slab_ortho": {**ORTHO_DOC, "clip": [[0, 1, 0, 0.08], [0, -1, 0, 0.08]]},
    "in_plane": {"eye": [0, 0, 3], "size": [41, 37], "clip": [[1, 0, 0, 0]]},
}


@pytest.mark.parametrize("name", sorted(CLIPS))
def test_clipped_frame_matches_reference(blob, name, artifacts):
    pal, cam = inputs(LIT_STYLE, View.from_dict(CLIPS[name]), blob.meta)
    assert len(cam.clip) > 0
    unclipped = {k: v for k, v in CLIPS[name].items() if k != "clip"}
    whole = render_brick(
        blob.bricks[0], blob.meta, *inputs(LIT_STYLE, View.from_dict(unclipped), blob.meta)
    ).to_full()
    cut = render_brick(blob.bricks[0], blob.meta, pal, cam).to_full()
    assert float(np.abs(cut - whole).max()) > 0.1, "the planes must cut something"
    check(blob, pal, cam, f"clip_{name}", artifacts, seed=3)


# -- split == unsplit ----------------------------------------------------------------

#: Soft enough that no ray reaches the opacity where the kernel stops it (each
#: brick stops on its own; what that leaves out is up to 1/2048 per channel).
SOFT_TF = {
    "space": "index",
    "points": [[0, 1, 1, 1, 0], [90, 0.9, 0.6, 0.4, 0.0], [255, 1, 0.9, 0.8, 0.3]],
}
SOFT = style([one_set(**LIT, transfer=SOFT_TF)], depth=True, sampling=1.25)
SPLIT_VIEWS = {
    # rays in the split planes x = 0 and y = 0 (odd image sides)
    "+x": {"eye": [3, 0, 0], "size": [41, 37]},
    "-y": {"eye": [0, -3, 0], "up": [0, 0, 1], "size": [37, 41]},
    "+z": {"eye": [0, 0, 3], "size": [39, 39]},
    "+z_persp": {"eye": [0, 0, 3], "size": [39, 41], "projection": "perspective"},
    "oblique_persp": {"eye": [-1.5, 0.7, 2.0], "size": [41, 37], "projection": "perspective"},
}


@pytest.fixture(scope="module")
def odd():
    """One brick of 15 x 13 x 17 texels: odd sides, so no split plane is a texel's."""
    return prepared(blob_volume((13, 11, 15)), workers=1, brick=17)


@pytest.mark.parametrize("name", sorted(SPLIT_VIEWS))
def test_split_equals_unsplit(odd, name, artifacts):
    whole = odd.bricks[0]
    assert all(n % 2 == 1 for n in whole.scalar.shape)
    pal, cam = inputs(SOFT, View.from_dict(SPLIT_VIEWS[name]), odd.meta)
    seed = 0 if name.startswith("+") else 4
    want = frame(whole, odd.meta, pal, cam, seed)
    assert 0.3 < want[..., 3].max() < STOP_ALPHA
    for workers in range(1, 9):
        bricks, tree = kd_split(whole, workers)
        parts = []
        for b in bricks:
            with CpuBrickRenderer(b, odd.meta) as r:
                parts.append(r.render(pal, cam, seed=seed))
        got = composite_serial(parts, visibility_order(tree, cam)).to_full()
        holes = (want[..., 3] > 1e-3) & (got[..., 3] == 0)
        err = float(np.abs(got - want).max())
        if err > SPLIT_TOL or holes.any():
            save_diff(artifacts, f"cpu_interp_split_{name}_{workers}", got, want)
        assert not holes.any(), f"{workers} bricks, {name}: background where one brick draws"
        assert err <= SPLIT_TOL, f"{workers} bricks, {name}: split differs by {err}"


# -- where the gradient vanishes, and the skipping rule --------------------------------

#: Lit along the view (a head light), looked at along z: a volume symmetric in x
#: and y renders an image symmetric in its columns and rows.
HEADLIGHT = {"light": [0, 0, 1]}
AXIS_VIEW = {"eye": [0, 0, 3], "size": [33, 33]}


def volume_prep(data: np.ndarray, name: str):
    """``data`` prepared as one brick of its own texels (2 ghosts a side, not resampled)."""
    volume = Volume(data.astype(np.float32), (1.0, 1.0, 1.0), name, "test")
    return prepared(volume, brick=max(data.shape) + 2)


def assert_symmetric(img: np.ndarray, tol: float) -> None:
    assert float(np.abs(img - img[:, ::-1]).max()) <= tol, "not symmetric in x"
    assert float(np.abs(img - img[::-1, :]).max()) <= tol, "not symmetric in y"


def test_a_constant_volume_is_lit_without_a_normal(artifacts):
    """No gradient anywhere: every sample takes Tone(0), no outline, no highlight."""
    prep = volume_prep(np.full((11, 13, 15), 100.0), "flat")
    flat_tf = {"space": "index", "points": [[0, 0.8, 0.6, 0.4, 0.1], [255, 0.8, 0.6, 0.4, 0.1]]}
    st = style([one_set(**LIT, transfer=flat_tf)], depth=True, **HEADLIGHT)
    pal, cam = inputs(st, View.from_dict(AXIS_VIEW), prep.meta)
    check(prep, pal, cam, "flat", artifacts)
    got = frame(prep.bricks[0], prep.meta, pal, cam)
    assert_symmetric(got, 1e-5)
    plain = dict(LIT, silhouette=OFF, specular=OFF)
    pal0, _ = inputs(style([one_set(**plain, transfer=flat_tf)], depth=True, **HEADLIGHT),
                     View.from_dict(AXIS_VIEW), prep.meta)  # fmt: skip
    np.testing.assert_allclose(got, frame(prep.bricks[0], prep.meta, pal0, cam), atol=1e-6)


def test_a_checkerboard_renders_finite_symmetric_and_as_the_reference(artifacts):
    """Alternating texels: the central differences vanish inside (no normal) and
    the faces have one. Clipped to the inside, where every neighbour's gradient
    vanishes, the frame is symmetric (the codebook is not, so a lit frame is
    symmetric only to its quantisation)."""
    z, y, x = np.indices((13, 13, 13))
    board = np.where((x + y + z) % 2 == 0, 900.0, 100.0).astype(np.float32)
    prep = volume_prep(board, "checker")
    brick = prep.bricks[0]
    assert brick.scalar.shape == (15, 15, 15) and len(np.unique(brick.scalar)) == 2
    assert brick.magnitude[3:-3, 3:-3, 3:-3].max() == 0 < brick.magnitude.max()
    tf = {"space": "value", "points": [[100, 0.9, 0.7, 0.5, 0.0], [900, 1, 0.9, 0.8, 0.6]]}
    st = style([one_set(**LIT, transfer=tf)], depth=True, **HEADLIGHT)
    pal, cam = inputs(st, View.from_dict(AXIS_VIEW), prep.meta)
    check(prep, pal, cam, "checker", artifacts)
    inner = 0.5 - 3.5 * float(brick.step_xyz[0])
    planes = [[a * s, b * s, c * s, inner] for a, b, c in np.eye(3) for s in (1, -1)]
    pal, cam = inputs(st, View.from_dict({**AXIS_VIEW, "clip": planes}), prep.meta)
    check(prep, pal, cam, "checker_inside", artifacts)
    assert_symmetric(render_brick(brick, prep.meta, pal, cam).to_full(), 1e-6)
    assert_symmetric(frame(brick, prep.meta, pal, cam), 1e-5)


def test_samples_between_transparent_texels_are_not_skipped(artifacts):
    """A ball whose texels take only the indices 40 and 200, and a TF that is 0
    at both and opaque between them: corners sees nothing, the interpolated mode
    the ball's boundary layer (its samples' index range holds the TF's alpha)."""
    z, y, x = np.indices((12, 12, 12))
    inside = (x - 5.5) ** 2 + (y - 5.5) ** 2 + (z - 5.5) ** 2 < 16.0
    prep = volume_prep(np.where(inside, 1000.0, 0.0), "ball")
    ball = prep.bricks[0]
    scalar = np.where(ball.scalar == ball.scalar.max(), 200, 40).astype(np.uint8)
    bmin, bmax = block_range(scalar, 8)
    brick = dataclasses.replace(ball, scalar=scalar, block_min=bmin, block_max=bmax)
    prep = dataclasses.replace(prep, bricks=[brick])
    band = {
        "space": "index",
        "points": [[41, 1, 0.8, 0.6, 0], [120, 1, 0.8, 0.6, 0.6], [199, 1, 0.8, 0.6, 0]],
    }
    vw = view(eye=(0.4, 0.3, 2.8), size=(32, 32))
    pal, cam = inputs(style([one_set(**LIT, transfer=band)]), vw, prep.meta)
    check(prep, pal, cam, "band", artifacts)
    pal_c, _ = inputs(style([one_set(transfer=band)], classification="corners"), vw, prep.meta)
    assert not frame(brick, prep.meta, pal_c, cam).any()


def test_the_range_table_says_where_each_set_has_alpha():
    rng = np.random.default_rng(3)
    tf = np.zeros((5, 256, 4), np.float32)
    for k in range(5):
        spots = rng.choice(256, size=k * 3, replace=False)
        tf[k, spots, 3] = rng.uniform(0.01, 1.0, size=len(spots))
    bits = range_alpha_bits(tf).reshape(256, 256)
    pairs = rng.integers(0, 256, size=(3000, 2))
    pairs = np.vstack([pairs, [[0, 255], [7, 7], [255, 255], [0, 0]]])
    for a, b in pairs:
        want = 0
        for k in range(5):
            if a <= b and (tf[k, a : b + 1, 3] > 0).any():
                want |= 1 << k
        assert bits[a, b] == want, (a, b)


def test_the_inlined_power_is_numpy_s():
    """The highlight's log2 / exp2 (no library call in the kernel) against numpy's power."""
    rng = np.random.default_rng(11)
    x = np.concatenate([rng.uniform(0, 1, 4000), [0.0, 1e-30, 1e-6, 0.5, 0.999999, 1.0]])
    x = x.astype(np.float32)
    for shininess in (1.0, 8.0, 24.0, 64.0, 512.0):
        s32 = np.float32(shininess)
        got = np.array([highlight(v, np.float32(0.7), s32) for v in x])
        want = 0.7 * x.astype(np.float64) ** shininess
        np.testing.assert_allclose(got, want, rtol=1e-6 * (1 + shininess), atol=1e-9)
    assert highlight(np.float32(-0.3), np.float32(1.0), np.float32(8.0)) == 0.0
    assert highlight(np.float32(0.9), np.float32(0.0), np.float32(8.0)) == 0.0

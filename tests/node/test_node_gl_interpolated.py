"""The GL renderer's interpolated classification (docs/contract.md#classification).

GL against the numpy reference (``cluster.reference.render_brick``, whose
``classify_interpolated`` states the mode) within 2/255 per channel on every
feature, both projections, jittered frames, drafts and clip planes; split
bricks against the whole one; the mode is a program variant that leaves the
corners frames as they were. Tiny volumes (<= 18 texels a side), images <= 48^2.
"""

from __future__ import annotations

import dataclasses
from types import SimpleNamespace

import numpy as np
import pytest

from cluster.compositing import composite_serial, visibility_order
from cluster.node.core.occupancy import block_range
from cluster.node.cpu import CpuBrickRenderer
from cluster.node.gl.packing import (
    ROW_GRAD,
    ROW_POS,
    ROW_SPEC,
    ROW_TF,
    ROW_TONE_SIL,
    ROWS_PER_SET,
    pack_interpolated_palettes,
    pack_interpolated_voxels,
    pack_palettes,
)
from cluster.protocol.quality import Quality
from cluster.reference import render_brick
from cluster.style import Camera, Style, View, build_palettes
from cluster.style.sampling import frame_inputs
from cluster.volume import Volume
from testkit.scenes import PERSP, blob_volume, gl_frame, kd_split, prepared, save_diff

pytestmark = [pytest.mark.gl, pytest.mark.timeout(240)]

TOL = 2.0 / 255.0
SPLIT_TOL = 1e-4  # as test_node_render: the same samples, texel coordinates rounded apart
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
DEPTH = {"enabled": True, "near": [1, 0.95, 0.8], "far": [0.4, 0.5, 1.0]}


def one_set(**features) -> dict:
    """A set with every feature off except those given."""
    s = {"transfer": TF, "tone": OFF, "silhouette": OFF, "specular": OFF, "position": OFF}
    s["gradient"] = {"tone": [[0, 1], [1, 1]], "outline": [[0, 1], [1, 1]]}
    s.update(features)
    return s


def style(sets, depth=False, sampling=0.9, classification="interpolated") -> Style:
    return Style.from_dict(
        {
            "sampling": sampling,
            "depth_cue": DEPTH if depth else OFF,
            "classification": classification,
            "sets": sets,
        }
    )


def view(eye=(0.5, 0.6, 2.7), size=(40, 36), **kw) -> View:
    return View.from_dict({"eye": list(eye), "size": list(size), **kw})


def inputs(st, vw, meta):
    cam = Camera.from_view(vw)
    return build_palettes(st, vw, meta, cam), cam


def check(gl, prep, pal, cam, name, artifacts, seed=0, brick_index=0) -> float:
    """GL == reference within TOL on one brick; returns the max difference."""
    assert pal.interpolated
    brick = prep.bricks[brick_index]
    want = render_brick(brick, prep.meta, pal, cam, seed=seed).to_full()
    got = gl_frame(gl, brick, prep.meta, pal, cam, seed)
    assert np.isfinite(got).all()
    err = float(np.abs(got - want).max())
    if err > TOL:
        save_diff(artifacts, f"interp_{name}", got, want)
    assert want[..., 3].max() > 0.2, "the case must show something"
    assert err <= TOL, f"{name}: max abs error {err:.4f} > {TOL:.4f}"
    return err


VALUE_TF = {
    "space": "value",
    "points": [[0, 1, 1, 1, 0], [250, 0.8, 0.5, 0.3, 0.0], [700, 0.9, 0.7, 0.4, 0.5]]
    + [[1200, 1, 1, 0.9, 0.8]],
}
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
                one_set(
                    **dict(ALL, position=OFF),
                    transfer={
                        "space": "index",
                        "points": [
                            [0, 0.2, 0.3, 1, 0.05],
                            [100, 0.2, 0.4, 1, 0.1],
                            [101, 0, 0, 0, 0],
                        ],
                    },
                ),
                one_set(
                    tone=ALL["tone"],
                    transfer={
                        "space": "index",
                        "points": [[180, 1, 0.2, 0.1, 0], [230, 1, 0.2, 0.1, 0.8]],
                    },
                ),
            ],
            depth=True,
            sampling=0.6,
        ),
        view(eye=(-1.2, 1.0, 2.3), up=(0.2, 1, 0)),
    ),
    "eight_sets": (
        style(
            [one_set(**ALL, transfer=dict(TF, points=[[0, 1, 1, 1, 0], [255, 1, 1, 1, 0.2]]))] * 8
        ),
        view(eye=(0.3, -1.0, 2.4)),
    ),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_matches_reference(gl, blob, name, artifacts):
    st, vw = CASES[name]
    check(gl, blob, *inputs(st, vw, blob.meta), name, artifacts)


SIDES = {
    "+x": (2.6, 0.15, 0.1),
    "-x": (-2.6, -0.1, 0.15),
    "+y": (0.1, 2.6, 0.15),
    "-z": (0.1, -0.15, -2.6),
}


@pytest.mark.parametrize("side", sorted(SIDES))
def test_each_side_matches_reference(gl, blob, side, artifacts):
    up = (0, 0, 1) if "y" in side else (0, 1, 0)
    vw = view(eye=SIDES[side], up=up, size=(32, 32))
    st = style([one_set(**ALL)], depth=True, sampling=1.0)
    check(gl, blob, *inputs(st, vw, blob.meta), f"side{side}", artifacts)


def test_the_mode_changes_the_frame(gl, blob):
    """The interpolated frame is not the corners one (so the checks above see the mode)."""
    st_i, vw = CASES["ortho_all"]
    st_c = style([one_set(**ALL)], depth=True, classification="corners")
    pal_i, cam = inputs(st_i, vw, blob.meta)
    pal_c, _ = inputs(st_c, vw, blob.meta)
    brick = blob.bricks[0]
    got = gl_frame(gl, brick, blob.meta, pal_i, cam)
    corners = render_brick(brick, blob.meta, pal_c, cam).to_full()
    assert float(np.abs(got - corners).max()) > 10 * TOL


def test_a_brick_of_a_real_split_matches_reference(gl, artifacts):
    prep = prepared(blob_volume(), workers=3, brick=16)
    st = style([one_set(**ALL)], depth=True)
    pal, cam = inputs(st, view(eye=(1.1, 0.8, 2.0), projection="perspective"), prep.meta)
    for i in range(3):
        check(gl, prep, pal, cam, f"split3_{i}", artifacts, brick_index=i)


# -- jitter, drafts, clip planes ------------------------------------------------

LIT = style([one_set(**dict(ALL, position=OFF))], depth=True, sampling=1.5)
ORTHO_DOC = {"eye": [0.6, 0.5, 2.7], "size": [36, 32]}


@pytest.mark.parametrize("doc", [ORTHO_DOC, PERSP], ids=["ortho", "persp"])
@pytest.mark.parametrize("seed", [1, 7])
def test_jittered_frame_matches_reference(gl, blob, doc, seed, artifacts):
    pal, cam = inputs(LIT, View.from_dict(doc), blob.meta)
    still = render_brick(blob.bricks[0], blob.meta, pal, cam).to_full()
    moved = render_brick(blob.bricks[0], blob.meta, pal, cam, seed=seed).to_full()
    assert float(np.abs(moved - still).max()) > 5 * TOL, "the jitter must move samples"
    check(gl, blob, pal, cam, f"jitter_{seed}", artifacts, seed=seed)


@pytest.mark.parametrize("ratio, spacing", [(1.0, 2.0), (0.5, 1.0), (0.25, 4.0)])
def test_jittered_draft_matches_reference(gl, blob, ratio, spacing, artifacts):
    q = Quality(kind="draft", ratio=ratio, spacing=spacing, seed=2)
    pal, cam = frame_inputs(
        LIT, View.from_dict({"eye": [0.7, -0.5, 2.6], "size": [48, 40]}), blob.meta, q
    )
    check(gl, blob, pal, cam, f"draft_{ratio}_{spacing}", artifacts, seed=q.seed)


CLIPS = {
    "oblique_persp": {**PERSP, "clip": [[-0.3, 1, 0.7, -0.05]]},
    "corner_cut": {**PERSP, "clip": [[1, 0, 0, 0.1], [0, 1, 0, 0.05], [0, 0, 1, 0.12]]},
    "slab_ortho": {**ORTHO_DOC, "clip": [[0, 1, 0, 0.08], [0, -1, 0, 0.08]]},
    "in_plane": {"eye": [0, 0, 3], "size": [41, 37], "clip": [[1, 0, 0, 0]]},
}


@pytest.mark.parametrize("name", sorted(CLIPS))
def test_clipped_frame_matches_reference(gl, blob, name, artifacts):
    pal, cam = inputs(LIT, View.from_dict(CLIPS[name]), blob.meta)
    unclipped = {k: v for k, v in CLIPS[name].items() if k != "clip"}
    whole = render_brick(
        blob.bricks[0], blob.meta, *inputs(LIT, View.from_dict(unclipped), blob.meta)
    ).to_full()
    cut = render_brick(blob.bricks[0], blob.meta, pal, cam).to_full()
    assert float(np.abs(cut - whole).max()) > 0.1, "the planes must cut something"
    check(gl, blob, pal, cam, f"clip_{name}", artifacts, seed=3)


# -- split == unsplit --------------------------------------------------------------

SOFT = style(
    [
        one_set(
            **dict(ALL, position=OFF),
            transfer={
                "space": "index",
                "points": [[0, 1, 1, 1, 0], [90, 0.9, 0.6, 0.4, 0.0], [255, 1, 0.9, 0.8, 0.7]],
            },
        )
    ],
    depth=True,
    sampling=1.25,
)
SPLIT_VIEWS = {
    "oblique_persp": {"eye": [-1.5, 0.7, 2.0], "size": [41, 37], "projection": "perspective"},
    "axis_x": {"eye": [3, 0, 0], "size": [41, 37]},  # rays in the split planes x = 0, y = 0
    "axis_z_persp": {"eye": [0, 0, 3], "size": [39, 41], "projection": "perspective"},
}


@pytest.mark.parametrize("name", sorted(SPLIT_VIEWS))
def test_split_equals_unsplit(gl, cube, name, artifacts):
    from cluster.node import BrickRenderer

    whole = cube.bricks[0]
    pal, cam = inputs(SOFT, View.from_dict(SPLIT_VIEWS[name]), cube.meta)
    seed = 0 if name == "axis_x" else 4
    want = gl_frame(gl, whole, cube.meta, pal, cam, seed)
    assert want[..., 3].max() > 0.3
    for workers in (1, 2, 3, 4):
        bricks, tree = kd_split(whole, workers)
        parts = []
        for b in bricks:
            with BrickRenderer(b, cube.meta, gl) as r:
                parts.append(r.render(pal, cam, seed=seed))
        got = composite_serial(parts, visibility_order(tree, cam)).to_full()
        err = float(np.abs(got - want).max())
        if err > SPLIT_TOL:
            save_diff(artifacts, f"interp_split_{name}_{workers}", got, want)
        assert err <= SPLIT_TOL, f"{workers} bricks, {name}: split differs by {err}"


# -- where the gradient vanishes, and the skipping rule --------------------------------


def volume_prep(data: np.ndarray, name: str):
    return prepared(Volume(data.astype(np.float32), (1.0, 1.0, 1.0), name, "test"), brick=16)


def test_a_constant_volume_is_lit_without_a_normal(gl, artifacts):
    """No gradient anywhere: every sample takes Tone(0), no outline, no highlight."""
    prep = volume_prep(np.full((10, 12, 14), 100.0), "flat")
    flat_tf = {"space": "index", "points": [[0, 0.8, 0.6, 0.4, 0.1], [255, 0.8, 0.6, 0.4, 0.1]]}
    st = style([one_set(**dict(ALL, position=OFF), transfer=flat_tf)])
    pal, cam = inputs(st, view(eye=(0.4, 0.3, 2.8), size=(24, 24)), prep.meta)
    check(gl, prep, pal, cam, "flat", artifacts)
    got = gl_frame(gl, prep.bricks[0], prep.meta, pal, cam)
    no_sil = style(
        [one_set(**dict(ALL, position=OFF, silhouette=OFF, specular=OFF), transfer=flat_tf)]
    )
    pal0, _ = inputs(no_sil, view(eye=(0.4, 0.3, 2.8), size=(24, 24)), prep.meta)
    np.testing.assert_allclose(got, gl_frame(gl, prep.bricks[0], prep.meta, pal0, cam), atol=1e-6)


def test_a_checkerboard_renders_finite_and_matches_reference(gl, artifacts):
    """Saddles everywhere: the corners' normals cancel at the cell centres."""
    z, y, x = np.indices((12, 12, 12))
    prep = volume_prep(np.where((x + y + z) % 2 == 0, 900.0, 100.0), "checker")
    seen = {"space": "index", "points": [[0, 0.9, 0.7, 0.5, 0.15], [255, 1, 0.9, 0.8, 0.5]]}
    st = style([one_set(**dict(ALL, position=OFF), transfer=seen)], depth=True)
    pal, cam = inputs(st, view(eye=(0.5, 0.4, 2.7), size=(32, 32)), prep.meta)
    check(gl, prep, pal, cam, "checker", artifacts)


def test_samples_between_transparent_texels_are_not_skipped(gl, blob, artifacts):
    """Two scalar indices whose own TF alpha is 0, and a TF opaque only between
    them: corners sees nothing, the interpolated mode sees the boundary layer."""
    b = blob.bricks[0]
    scalar = np.where(b.scalar > 90, 200, 20).astype(np.uint8)
    bmin, bmax = block_range(scalar, 8)
    two = dataclasses.replace(b, scalar=scalar, block_min=bmin, block_max=bmax)
    prep = SimpleNamespace(bricks=[two], meta=blob.meta)
    band = {
        "space": "index",
        "points": [[21, 1, 0.8, 0.6, 0], [110, 1, 0.8, 0.6, 0.6], [199, 1, 0.8, 0.6, 0]],
    }
    vw = view(eye=(0.4, 0.3, 2.8), size=(32, 32))
    pal, cam = inputs(style([one_set(transfer=band)]), vw, prep.meta)
    check(gl, prep, pal, cam, "band", artifacts)
    pal_c, _ = inputs(style([one_set(transfer=band)], classification="corners"), vw, prep.meta)
    assert not gl_frame(gl, two, prep.meta, pal_c, cam).any()


# -- packing (pure numpy), program variants and uploads -----------------------------


def test_modes_alternate_on_one_renderer(gl, blob):
    """Switching programs frame by frame gives each mode's own frame, bit for bit."""
    from cluster.node import BrickRenderer

    st_i = style([one_set(**ALL)], depth=True)
    st_c = style([one_set(**ALL)], depth=True, classification="corners")
    vw = view()
    pal_i, cam = inputs(st_i, vw, blob.meta)
    pal_c, _ = inputs(st_c, vw, blob.meta)
    brick = blob.bricks[0]
    want_i = gl_frame(gl, brick, blob.meta, pal_i, cam)
    want_c = gl_frame(gl, brick, blob.meta, pal_c, cam)
    with BrickRenderer(brick, blob.meta, gl) as r:
        for pal, want in [(pal_c, want_c), (pal_i, want_i), (pal_c, want_c), (pal_i, want_i)]:
            np.testing.assert_array_equal(r.render(pal, cam).to_full(), want)


def test_interpolated_textures_are_uploaded_once_on_first_use(gl, blob):
    from cluster.node import BrickRenderer

    brick = blob.bricks[0]
    voxel_bytes = brick.scalar.size * 4
    vw = view()
    pal_c, cam = inputs(style([one_set()], classification="corners"), vw, blob.meta)
    pal_i, _ = inputs(style([one_set(), one_set(**ALL)]), vw, blob.meta)
    with BrickRenderer(brick, blob.meta, gl) as r:
        r.render(pal_c, cam)
        assert r.stats["voxel_bytes_uploaded"] == voxel_bytes
        r.render(pal_i, cam)
        # scalar (half) and (m / 255) N, m (4 halves) per texel
        assert r.stats["voxel_bytes_uploaded"] == voxel_bytes + brick.scalar.size * 10
        assert r.stats["last_frame_palette_bytes"] == (5 * 2 + 1) * 256 * 16
        total = r.stats["bytes_uploaded_total"]
        r.render(pal_i, cam)
        assert r.stats["voxel_bytes_uploaded"] == voxel_bytes + brick.scalar.size * 10
        assert r.stats["bytes_uploaded_total"] == total + r.stats["last_frame_bytes"]


# -- GL == CPU ----------------------------------------------------------------------


@pytest.mark.parametrize("name", ["perspective_all", "three_sets_all", "value_space"])
def test_matches_the_cpu_backend(gl, blob, name, artifacts):
    from cluster.node import BrickRenderer

    st, vw = CASES[name]
    pal, cam = inputs(st, vw, blob.meta)
    brick = blob.bricks[0]
    for seed in (0, 5):
        with CpuBrickRenderer(brick, blob.meta) as cpu:
            want = cpu.render(pal, cam, seed=seed).to_full()
        with BrickRenderer(brick, blob.meta, gl) as r:
            got = r.render(pal, cam, seed=seed).to_full()
        err = float(np.abs(got - want).max())
        if err > TOL:
            save_diff(artifacts, f"interp_cpu_{name}_{seed}", got, want)
        assert want[..., 3].max() > 0.2
        assert err <= TOL, f"{name}, seed {seed}: GL and CPU differ by {err:.4f}"


def test_interpolated_packing(blob):
    """Tone row = tone_nl, the other rows as the corners table; texels (m / 255) N_d, m."""
    st = style([one_set(**ALL), one_set(tone=ALL["tone"])], depth=True)
    pal, _ = inputs(st, view(), blob.meta)
    table = pack_interpolated_palettes(pal)
    corners = pack_palettes(pal)
    assert table.shape == corners.shape
    rows = table[:-1].reshape(2, ROWS_PER_SET, 256, 4)
    np.testing.assert_allclose(rows[:, ROW_TONE_SIL, :, :3], pal.tone_nl, rtol=1e-6)
    np.testing.assert_array_equal(rows[:, ROW_SPEC], 0.0)
    for row in (ROW_TF, ROW_GRAD, ROW_POS):
        np.testing.assert_array_equal(rows[:, row], corners[:-1].reshape(rows.shape)[:, row])
    np.testing.assert_array_equal(table[-1], corners[-1])

    direction = blob.bricks[0].direction.copy()
    direction[::3] = 255  # "no gradient" texels among the others
    brick = dataclasses.replace(blob.bricks[0], direction=direction)
    scalar, grad = pack_interpolated_voxels(brick, blob.meta.directions)
    np.testing.assert_array_equal(scalar, brick.scalar)
    np.testing.assert_array_equal(grad[..., 3], brick.magnitude)
    d, m = brick.direction.astype(int), brick.magnitude / 255.0
    normal = np.where((d < 240)[..., None], np.asarray(blob.meta.directions)[np.minimum(d, 239)], 0)
    np.testing.assert_allclose(grad[..., :3], normal * m[..., None], rtol=1e-3, atol=1e-6)
    assert (grad[::3, ..., :3] == 0).all() and (np.abs(grad[1::3, ..., :3]).sum(-1) > 0).any()

"""GL brick renderer against the numpy reference and analytic cases (llvmpipe).

Tiny volumes (<= 18 texels a side) and small images (<= 48 x 48). Images are
compared as premultiplied RGBA; diff images go to the ``artifacts`` folder.
"""

from __future__ import annotations

import numpy as np
import pytest

from cluster.reference import render_brick
from cluster.style import Camera, Style, View, build_palettes
from cluster.volume import Volume, direction_index, directions
from testkit.scenes import (
    SPLIT_EYES,
    assert_split_matches,
    blob_volume,
    prepared,
    save_diff,
    split_halves,
)

pytestmark = [pytest.mark.gl, pytest.mark.timeout(120)]

TOL = 2.0 / 255.0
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


def one_set(**features) -> dict:
    """A set with every feature off except those given."""
    s = {"transfer": TF, "tone": OFF, "silhouette": OFF, "specular": OFF, "position": OFF}
    s["gradient"] = {"tone": [[0, 1], [1, 1]], "outline": [[0, 1], [1, 1]]}
    s.update(features)
    return s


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


def style(sets, depth=False, sampling=0.9) -> Style:
    return Style.from_dict(
        {"sampling": sampling, "depth_cue": DEPTH if depth else OFF, "sets": sets}
    )


def view(eye=(0.5, 0.6, 2.7), size=(40, 36), **kw) -> View:
    return View.from_dict({"eye": list(eye), "size": list(size), **kw})


def render_gl(gl_ctx, brick, meta, st, vw, **kw):
    from cluster.node import BrickRenderer

    cam = Camera.from_view(vw)
    pal = build_palettes(st, vw, meta, cam)
    with BrickRenderer(brick, meta, gl_ctx, **kw) as r:
        return r.render(pal, cam).to_full()


def check_against_reference(gl_ctx, prep, st, vw, name, artifacts, brick_index=0):
    brick = prep.bricks[brick_index]
    cam = Camera.from_view(vw)
    pal = build_palettes(st, vw, prep.meta, cam)
    want = render_brick(brick, prep.meta, pal, cam).to_full()
    got = render_gl(gl_ctx, brick, prep.meta, st, vw)
    err = float(np.abs(got - want).max())
    if err > TOL:
        save_diff(artifacts, f"node_{name}", got, want)
    assert want[..., 3].max() > 0.2, "the case must show something"
    assert err <= TOL, f"{name}: max abs error {err:.4f} > {TOL:.4f}"


CASES = {
    "plain": (style([one_set()]), view()),
    "tone": (style([one_set(tone=ALL["tone"])]), view()),
    "silhouette": (style([one_set(silhouette=ALL["silhouette"])]), view()),
    "specular": (style([one_set(specular=ALL["specular"])]), view()),
    "gradient": (style([one_set(gradient=ALL["gradient"])]), view()),
    "depth_cue": (style([one_set()], depth=True), view()),
    "position_object": (style([one_set(position=ALL["position"])]), view()),
    "position_view": (
        style([one_set(position=dict(ALL["position"], space="view", axis=[0, 0, -1]))]),
        view(),
    ),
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
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_matches_reference(gl, blob, name, artifacts):
    st, vw = CASES[name]
    check_against_reference(gl, blob, st, vw, name, artifacts)


SIDES = {
    "+x": (2.6, 0.15, 0.1),
    "-x": (-2.6, -0.1, 0.15),
    "+y": (0.1, 2.6, 0.15),
    "-y": (-0.15, -2.6, 0.1),
    "+z": (0.15, 0.1, 2.6),
    "-z": (0.1, -0.15, -2.6),
}


@pytest.mark.parametrize("side", sorted(SIDES))
def test_each_side_matches_reference(gl, blob, side, artifacts):
    up = (0, 0, 1) if "y" in side else (0, 1, 0)
    vw = view(eye=SIDES[side], up=up, size=(32, 32))
    st = style([one_set(**ALL)], depth=True, sampling=1.0)
    check_against_reference(gl, blob, st, vw, f"side{side}", artifacts)


def test_split_brick_of_a_real_split_matches_reference(gl, artifacts):
    """Each brick of a 3-way prepared split alone, perspective, all features."""
    prep = prepared(blob_volume(), workers=3, brick=16)
    st = style([one_set(**ALL)], depth=True)
    vw = view(eye=(1.1, 0.8, 2.0), projection="perspective")
    for i in range(3):
        check_against_reference(gl, prep, st, vw, f"split3_{i}", artifacts, brick_index=i)


def uniform_prep(shape_zyx, value=100.0):
    vol = Volume(np.full(shape_zyx, value, np.float32), (1.0, 1.0, 1.0), "flat", "test")
    return prepared(vol, workers=1, brick=16)


@pytest.mark.parametrize("axis", ["z", "x"])
def test_uniform_volume_opacity_follows_path_length(gl, axis):
    """Uniform TF alpha a: opacity 1 - (1 - a)^(L / dref) through depth L."""
    prep = uniform_prep((10, 12, 16))
    meta = prep.meta
    a = 0.08
    colour = (0.8, 0.5, 0.3)
    st = style(
        [one_set(transfer={"space": "index", "points": [[0, *colour, a], [255, *colour, a]]})],
        sampling=0.7,
    )
    eye = (0, 0, 3) if axis == "z" else (3, 0, 0)
    vw = view(eye=eye, size=(24, 24))
    img = render_gl(gl, prep.bricks[0], meta, st, vw)
    cam = Camera.from_view(vw)
    ds = 0.7 * meta.dref
    k = 2 if axis == "z" else 0
    half = meta.world_size_xyz[k] / 2
    # Planes dot(p, forward) = n ds inside the slab [-half, half] along the axis.
    n = np.arange(-1000, 1001)
    count = int(np.sum(np.abs(n * ds) <= half))
    path = count * ds
    assert abs(path - 2 * half) <= ds
    want_alpha = 1 - (1 - a) ** (path / meta.dref)
    centre = img[12, 12]
    assert centre[3] == pytest.approx(want_alpha, abs=1e-3)
    np.testing.assert_allclose(centre[:3], np.array(colour) * want_alpha, atol=1e-3)
    # Off the box: nothing.
    corner = img[0, 0] if cam.ortho_height * 0.5 > half + 0.05 else np.zeros(4)
    assert corner[3] == 0.0


def ramp_prep():
    """f = x: the normal N = -grad f / |grad f| is -x everywhere."""
    x = np.arange(16, dtype=np.float32)
    data = np.broadcast_to(x * 10.0 + 5.0, (16, 16, 16)).copy()
    return prepared(Volume(data, (1.0, 1.0, 1.0), "ramp", "test"), workers=1, brick=16)


def ramp_tf(a=0.15):
    return {"space": "index", "points": [[0, 1, 1, 1, a], [255, 1, 1, 1, a]]}


def test_ramp_tone_is_tone_of_n_dot_l(gl):
    prep = ramp_prep()
    keys = [[-1, 0.1, 0.2, 0.3], [1, 0.9, 0.8, 0.7]]
    st = style([one_set(transfer=ramp_tf(), tone={"enabled": True, "keys": keys})])
    vw = view(eye=(0, 0, 3), size=(24, 24))
    img = render_gl(gl, prep.bricks[0], prep.meta, st, vw)
    j = int(direction_index(np.array([[-1.0, 0.0, 0.0]]))[0])
    n_j = directions()[j]
    light = np.array([-0.4, 0.5, 1.0]) / np.linalg.norm([-0.4, 0.5, 1.0])  # view = world here
    d = float(n_j @ light)
    want = np.array(
        [np.interp(d, [-1, 1], [k0, k1]) for k0, k1 in zip(keys[0][1:], keys[1][1:], strict=True)]
    )
    px = img[8:16, 8:16].reshape(-1, 4)
    np.testing.assert_allclose(px[:, :3] / px[:, 3:4], np.broadcast_to(want, (64, 3)), atol=2e-3)


def _samples_through(prep, ds, axis):
    half = prep.meta.world_size_xyz[axis] / 2
    n = np.arange(-1000, 1001)
    return int(np.sum(np.abs(n * ds) <= half + 1e-9))


def test_ramp_silhouette_across_and_along_the_gradient(gl):
    """Seen across its gradient (N.V = 0) the ramp is all outline; along it, none."""
    prep = ramp_prep()
    sil = {"enabled": True, "width": 0.3, "fade": 0.1, "opacity": 1.0, "color": [0, 0, 0]}
    a = 0.15
    with_sil = style([one_set(transfer=ramp_tf(a), silhouette=sil)], sampling=0.8)
    without = style([one_set(transfer=ramp_tf(a))], sampling=0.8)
    ds = 0.8 * prep.meta.dref
    corr = 1 - (1 - a) ** 0.8

    across = view(eye=(0, 0, 3), size=(24, 24))
    img = render_gl(gl, prep.bricks[0], prep.meta, with_sil, across)
    # Per sample: a black layer of alpha corr over a white one of alpha corr.
    rgb, alpha = 0.0, 0.0
    for _ in range(_samples_through(prep, ds, 2)):
        for layer_rgb in (0.0, corr):
            rgb += (1 - alpha) * layer_rgb
            alpha += (1 - alpha) * corr
    centre = img[12, 12]
    assert centre[3] == pytest.approx(alpha, abs=2e-3)
    np.testing.assert_allclose(centre[:3], rgb, atol=2e-3)

    along = view(eye=(3, 0, 0), size=(24, 24))
    got = render_gl(gl, prep.bricks[0], prep.meta, with_sil, along)
    plain = render_gl(gl, prep.bricks[0], prep.meta, without, along)
    assert plain[12, 12, 3] > 0.5
    np.testing.assert_allclose(got, plain, atol=1e-5)


def test_split_bricks_composite_to_the_unsplit_render(gl, artifacts):
    """Two bricks cut from one brick's texels (shared texel grid) composite exactly."""
    from cluster.node import BrickRenderer
    from cluster.volume import Brick

    prep = prepared(blob_volume((14, 14, 14)), workers=1, brick=18)
    whole = prep.bricks[0]
    assert isinstance(split_halves(whole)[0], Brick)
    st = style([one_set(**ALL)], depth=True, sampling=0.75)
    for i, eye in enumerate(SPLIT_EYES):
        for projection in ("orthographic", "perspective"):
            vw = view(eye=eye, size=(40, 40), projection=projection)
            cam = Camera.from_view(vw)
            pal = build_palettes(st, vw, prep.meta, cam)
            assert_split_matches(
                lambda b: BrickRenderer(b, prep.meta, gl),
                whole,
                pal,
                cam,
                artifacts,
                f"node_split_{i}_{projection}",
            )


def test_skip_block_size_does_not_change_the_image(gl, blob):
    st = style([one_set(**ALL)], depth=True)
    vw = view(eye=(0.7, -0.4, 2.5))
    images = [render_gl(gl, blob.bricks[0], blob.meta, st, vw, block=b) for b in (2, 4, 8)]
    np.testing.assert_allclose(images[0], images[1], atol=1e-5)
    np.testing.assert_allclose(images[0], images[2], atol=1e-5)


@pytest.mark.parametrize("mode", ["texture", "ssbo"])
def test_palette_storage_kinds_agree(gl, blob, mode):
    st = style([one_set(**ALL), one_set(tone=ALL["tone"])], depth=True)
    vw = view()
    want = render_gl(gl, blob.bricks[0], blob.meta, st, vw, palette_mode="ubo")
    got = render_gl(gl, blob.bricks[0], blob.meta, st, vw, palette_mode=mode)
    np.testing.assert_allclose(got, want, atol=1e-5)


def test_voxels_are_uploaded_once(gl, blob):
    from cluster.node import BrickRenderer

    brick = blob.bricks[0]
    voxel_bytes = brick.scalar.size * 4
    with BrickRenderer(brick, blob.meta, gl) as r:
        assert r.stats["voxel_bytes_uploaded"] == voxel_bytes
        total = r.stats["bytes_uploaded_total"]
        for i, (nsets, eye) in enumerate([(1, (0, 0, 3)), (2, (2, 1, 1)), (1, (-1, 2, 1))]):
            st = style([one_set(**ALL)] * nsets)
            vw = view(eye=eye)
            cam = Camera.from_view(vw)
            r.render(build_palettes(st, vw, blob.meta, cam), cam)
            s = r.stats
            assert s["voxel_bytes_uploaded"] == voxel_bytes
            assert s["last_frame_palette_bytes"] == (5 * nsets + 1) * 256 * 16
            assert s["last_frame_bytes"] < 2048 + s["last_frame_palette_bytes"] + brick.scalar.size
            assert s["bytes_uploaded_total"] == total + s["last_frame_bytes"]
            total = s["bytes_uploaded_total"]
            assert s["frames"] == i + 1
        # Occupancy depends on the TFs only: unchanged TFs send none.
        assert r.stats["last_frame_occupancy_bytes"] == 0


def test_release_is_idempotent_and_render_after_release_fails(gl, blob):
    from cluster.node import BrickRenderer

    r = BrickRenderer(blob.bricks[0], blob.meta, gl)
    r.release()
    r.release()
    with pytest.raises(RuntimeError):
        vw = view()
        r.render(build_palettes(style([one_set()]), vw, blob.meta), Camera.from_view(vw))


def test_fully_transparent_style_gives_an_empty_image(gl, blob):
    st = style(
        [one_set(transfer={"space": "index", "points": [[0, 1, 1, 1, 0], [255, 1, 1, 1, 0]]})]
    )
    from cluster.node import BrickRenderer

    vw = view()
    cam = Camera.from_view(vw)
    with BrickRenderer(blob.bricks[0], blob.meta, gl) as r:
        img = r.render(build_palettes(st, vw, blob.meta, cam), cam)
    assert img.is_empty
    assert img.full_shape == (36, 40)


def test_missing_gl_version_is_a_clear_error():
    from cluster.node import RendererError, create_context

    with pytest.raises(RendererError, match="OpenGL 9.9"):
        create_context(require=990)

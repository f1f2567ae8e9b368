"""Reference renderer against analytic answers (tiny volumes, small images)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from cluster.reference import render_brick
from cluster.style import Camera, Style, View, build_palettes

pytestmark = pytest.mark.timeout(60)

OFF = {"enabled": False}
N_MINUS_X = 0  # direction index whose normal is -x in the stand-in codebook
N_MINUS_Z = 1


def make_meta(n_long=8, world=(1.0, 1.0, 1.0)):
    """Stand-in VolumeMeta with exact axis normals at known indices."""
    rng = np.random.default_rng(0)
    d = rng.normal(size=(240, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    d[N_MINUS_X] = [-1, 0, 0]
    d[N_MINUS_Z] = [0, 0, -1]
    return SimpleNamespace(
        levels=np.arange(256, dtype=np.float64),
        directions=d,
        dref=1.0 / n_long,
        radius=0.5 * np.sqrt(3),
        world_size_xyz=world,
    )


def make_brick(scalar_zyx, direction=None, magnitude=None, lo=(-0.5,) * 3, hi=(0.5,) * 3):
    """Brick-like object: texel arrays (z, y, x) with one ghost texel beyond each face."""
    s = np.asarray(scalar_zyx)
    if s.dtype != np.uint8:
        s = np.clip(np.rint(s), 0, 255).astype(np.uint8)
    shape_xyz = np.array(s.shape[::-1], dtype=np.float64)
    lo, hi = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
    step = (hi - lo) / (shape_xyz - 2)
    full = np.full(s.shape, 255, np.uint8)
    return SimpleNamespace(
        index=0,
        scalar=s,
        direction=full
        if direction is None
        else np.broadcast_to(direction, s.shape).astype(np.uint8),
        magnitude=full
        if magnitude is None
        else np.broadcast_to(magnitude, s.shape).astype(np.uint8),
        origin_xyz=lo - step / 2,
        step_xyz=step,
        lo_xyz=lo,
        hi_xyz=hi,
    )


def plain_set(points, space="index", **extra):
    return {
        "transfer": {"space": space, "points": points},
        "tone": OFF,
        "silhouette": OFF,
        "specular": OFF,
        "gradient": OFF,
        "position": OFF,
        **extra,
    }


def render(brick, meta, style_doc, view_doc):
    style = Style.from_dict({"depth_cue": OFF, **style_doc})
    view = View.from_dict(view_doc)
    pal = build_palettes(style, view, meta)
    img = render_brick(brick, meta, pal, Camera.from_view(view))
    assert img.rect == (0, 0, view.width, view.height) and img.full_shape == (
        view.height,
        view.width,
    )
    assert img.data.dtype == np.float32
    return img.data


A = 0.1
SMALL = {"size": [33, 33], "ortho_height": 1.2}


@pytest.mark.parametrize(("world", "samples"), [((1, 1, 1), 17), ((2, 2, 2), 16)])
def test_uniform_volume_opacity_along_axis(world, samples):
    """Path length 1 = 8 dref; ds = dref / 2 -> 16 planes inside, 17 with both outer faces."""
    meta = make_meta(8, world)
    brick = make_brick(np.full((10, 10, 10), 100))
    img = render(brick, meta, {"sampling": 0.5, "sets": [plain_set([[0, 1, 1, 1, A]])]}, SMALL)
    alpha = img[16, 16, 3]
    assert alpha == pytest.approx(1 - (1 - A) ** (samples * 0.5), abs=1e-5)
    if samples == 16:  # internal faces: exactly 1 - (1 - a)^(L / dref)
        assert alpha == pytest.approx(1 - (1 - A) ** 8, abs=1e-5)
    assert np.allclose(img[16, 16, :3], alpha, atol=1e-5)  # white, premultiplied
    assert np.all(img[0, :, 3] == 0) and np.all(img[:, -1, 3] == 0)  # outside the box


def test_uniform_volume_oblique_path_length():
    meta = make_meta(8)
    brick = make_brick(np.full((10, 10, 10), 100))
    eye = np.array([3.0, 1.2, 2.0])
    f = -eye / np.linalg.norm(eye)
    length = 1 / np.abs(f).max()  # central ray through the origin leaves via the x faces
    img = render(
        brick,
        meta,
        {"sampling": 0.5, "sets": [plain_set([[0, 1, 1, 1, A]])]},
        {**SMALL, "eye": eye.tolist()},
    )
    alpha = img[16, 16, 3]
    n = length / (0.5 / 8)
    lo, hi = (1 - (1 - A) ** ((n - 1) * 0.5), 1 - (1 - A) ** ((n + 1) * 0.5))
    assert lo - 1e-6 <= alpha <= hi + 1e-6


def ramp_brick(n=10):
    """Values rise along x (index 10..250); the normal -grad f / |grad f| is -x."""
    x = np.linspace(10, 250, n)
    s = np.broadcast_to(x[None, None, :], (n, n, n))
    return make_brick(s, direction=N_MINUS_X, magnitude=200)


KEYS = [[-1, 0.1, 0.2, 0.3], [1, 0.9, 0.8, 0.7]]


@pytest.mark.parametrize("light", [[-0.4, 0.5, 1.0], [1, 0, 0.2], [-1, 0, 0]])
def test_linear_ramp_shows_tone_of_its_normal(light):
    meta = make_meta(8)
    tf = [[0, 1, 1, 1, 0.0], [255, 1, 1, 1, 0.3]]  # alpha varies, colour is white
    doc = {"light": light, "sets": [plain_set(tf, tone={"enabled": True, "keys": KEYS})]}
    img = render(ramp_brick(), meta, doc, SMALL)
    nl = np.dot([-1, 0, 0], np.asarray(light) / np.linalg.norm(light))  # view = world here
    k = np.asarray(KEYS)
    tone = [np.interp(nl, k[:, 0], k[:, c]) for c in (1, 2, 3)]
    rows, cols = np.nonzero(img[..., 3] > 1e-3)
    assert len(rows) > 100
    ratio = img[rows, cols, :3] / img[rows, cols, 3:4]
    assert np.allclose(ratio, tone, atol=1e-5)


def _accumulate(rgb, a, n):
    """n identical premultiplied samples composited front to back."""
    total = 1 - (1 - a) ** n
    return rgb / a * total, total


def test_silhouette_across_and_along_the_gradient():
    meta = make_meta(8)
    a = 0.2
    sil = {"enabled": True, "width": 0.2, "fade": 0.2, "opacity": 1.0, "color": [0, 0, 0]}
    on = {"sets": [plain_set([[0, 1, 1, 1, a]], silhouette=sil)]}
    off = {"sets": [plain_set([[0, 1, 1, 1, a]])]}
    n = 9  # 8 dref with ds = dref: 8 planes inside plus both outer faces
    # Across: looking along -z, N = -x, N.V = 0 -> full silhouette on every sample.
    across = render(ramp_brick(), meta, on, SMALL)[16, 16]
    a1 = a_s = a
    alpha = a_s + (1 - a_s) * a1
    rgb, total = _accumulate((1 - a_s) * a1, alpha, n)
    assert across[3] == pytest.approx(total, abs=1e-5)
    assert across[0] == pytest.approx(rgb, abs=1e-5)
    assert across[0] < render(ramp_brick(), meta, off, SMALL)[16, 16, 0] - 0.05
    # Along: looking along -x, |N.V| = 1 -> no silhouette at all.
    side = {**SMALL, "eye": [3, 0, 0]}
    along_on = render(ramp_brick(), meta, on, side)
    along_off = render(ramp_brick(), meta, off, side)
    assert np.allclose(along_on, along_off, atol=1e-7)
    rgb, total = _accumulate(a, a, n)
    assert along_on[16, 16, 3] == pytest.approx(total, abs=1e-5)


def test_post_classification_on_a_two_texel_step():
    """Texels 0 | 255 across x = 0; the TF is 0 below 200: pre-classification gives 0."""
    meta = make_meta(2)
    s = np.zeros((4, 4, 4))
    s[..., 2:] = 255
    brick = make_brick(s)
    tf = [[0, 1, 1, 1, 0], [200, 1, 1, 1, 0], [255, 1, 1, 1, 0.8]]
    img = render(brick, meta, {"sampling": 0.25, "sets": [plain_set(tf)]}, SMALL)
    n = 9  # 1 / (ds = 1/8) planes, both outer faces
    post = 1 - (1 - 0.5 * 0.8) ** (n * 0.25)  # midpoint: half of TF(0) + half of TF(255)
    tf_arr = np.asarray(tf)
    pre_alpha = np.interp(127.5, tf_arr[:, 0], tf_arr[:, 4])
    pre = 1 - (1 - pre_alpha) ** (n * 0.25)
    assert pre == 0
    assert img[16, 16, 3] == pytest.approx(post, abs=1e-5)  # pixel centre at x = 0
    # At x = 0.25 (a texel centre of the 255 side) the sample is fully TF(255).
    x = 0.25
    px = int(round((x / 0.6 + 1) / 2 * 33 - 0.5))
    xc = ((px + 0.5) / 33 * 2 - 1) * 0.6
    frac = (xc - (-0.25)) / 0.5  # texel 1 at -0.25, texel 2 at 0.25
    a = min(frac, 1) * 0.8
    assert img[16, px, 3] == pytest.approx(1 - (1 - a) ** (n * 0.25), abs=1e-4)


def smooth_brick(n_owned, lo, hi, full_lo=-0.5, full_n=16):
    """Texels of one analytic field on the global grid of a full_n^3 volume."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    step = 1.0 / full_n
    shape = ((hi - lo) / step).round().astype(int) + 2
    centres = [lo[a] - step / 2 + step * np.arange(shape[a]) for a in range(3)]
    x, y, z = np.meshgrid(*centres, indexing="ij")
    r = np.sqrt(x**2 + 0.7 * y**2 + 1.3 * z**2)
    val = np.clip(255 * (1 - r / 0.6), 0, 255).transpose(2, 1, 0)  # to (z, y, x)
    g = np.stack([x, 0.7 * y, 1.3 * z], axis=-1).transpose(2, 1, 0, 3)
    code = make_meta().directions
    dirs = np.argmax(g @ code.T, axis=-1)  # normal points outward from the dense centre
    mag = np.clip(255 * np.linalg.norm(g, axis=-1), 0, 255)
    return make_brick(val, direction=dirs, magnitude=mag.astype(np.uint8), lo=lo, hi=hi)


def test_split_render_composites_to_the_unsplit_one():
    meta = make_meta(16)
    style = {
        "depth_cue": {"enabled": True},
        "sets": [
            {"transfer": {"space": "index", "points": [[40, 1, 0.9, 0.8, 0], [200, 1, 1, 1, 0.5]]}},
            {
                "transfer": {
                    "space": "index",
                    "points": [[150, 0.5, 0.6, 1, 0], [255, 0.5, 0.6, 1, 1]],
                },
                "position": {"enabled": True},
            },
        ],
    }
    view = {"size": [32, 32], "eye": [2.0, 1.0, 2.5], "projection": "perspective", "fov_y": 35}
    whole = smooth_brick(16, (-0.5, -0.5, -0.5), (0.5, 0.5, 0.5))
    left = smooth_brick(8, (-0.5, -0.5, -0.5), (0.0, 0.5, 0.5))
    right = smooth_brick(8, (0.0, -0.5, -0.5), (0.5, 0.5, 0.5))
    full = render(whole, meta, style, view)
    near = render(right, meta, style, view)  # the eye is on the +x side
    far = render(left, meta, style, view)
    composite = near + (1 - near[..., 3:4]) * far
    assert full[..., 3].max() > 0.3
    assert np.abs(composite - full).max() < 2e-5

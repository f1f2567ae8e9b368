"""The continuous model's float64 frame (cluster.reference.continuous).

It is the interpolated classification without quantisation, so: it agrees with
the numpy reference renderer's interpolated mode on a smooth volume up to the
quantisation the product does (8-bit index and magnitude, 240 directions); it
gives closed forms where the model has them (a constant volume has no normal
anywhere, a linear ramp one normal everywhere); it stays finite and symmetric
where the gradient vanishes (a checkerboard); and its numba loop is its numpy loop.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from cluster.reference.continuous import field_of, march, render_continuous
from cluster.reference.exact_grid import brick_grid, input_grid
from cluster.reference.render import render_brick
from cluster.style import Camera, Style, View, build_palettes, piecewise, presets
from cluster.volume import Volume, load, prepare
from cluster.volume.prepare import build_meta

pytestmark = pytest.mark.timeout(120)

COMPILED = [False, True]  # numba is a main dependency: both loops are always tested
OFF = {"enabled": False}
COLOUR = (0.9, 0.6, 0.3)


def _style(alpha_points, space="value", **parts) -> Style:
    rs = {
        "transfer": {"space": space, "points": alpha_points},
        "tone": {"enabled": True},
        "silhouette": OFF,
        "specular": OFF,
        "gradient": OFF,
        "position": OFF,
    }
    rs.update(parts)
    return Style.from_dict({"sets": [rs], "depth_cue": OFF, "light": [-0.3, -0.5, 1.0]})


def _flat(lo, hi, alpha):
    return [[lo, *COLOUR, alpha], [hi, *COLOUR, alpha]]


def _plane_count(ds, half=0.5):
    """Planes n ds inside [-half, half] (the box's extent along the default view's z)."""
    return math.floor(half / ds + 1e-6) - math.ceil(-half / ds - 1e-6) + 1


def _interior(grid, view, margin=1):
    """Pixels whose rays blend voxels at least ``margin`` from the x and y faces."""
    o, _ = Camera.from_view(view).rays()
    t = (o[..., :2] - grid.origin_xyz[:2]) / grid.step_xyz[:2]
    n = np.array(grid.value.shape[2:0:-1])
    return np.all((t >= margin) & (t <= n - 1 - margin), axis=-1)


# ------------------------------------------------------ the numba loop is the numpy loop


@pytest.fixture(scope="module")
def phantom():
    vol = load("builtin:phantom@24")
    return vol, build_meta(vol, 1, 26)


def _index_space(style, meta):
    """The preset with its TF moved to "index" space (the fractional Lloyd-Max index)."""
    levels = np.asarray(meta.levels, float)
    sets = []
    for rs in style.sets:
        pts = tuple(
            (float(np.interp(p[0], levels, np.arange(256.0))), *p[1:]) for p in rs.transfer.points
        )
        sets.append(dataclasses.replace(rs, transfer=type(rs.transfer)("index", pts)))
    return dataclasses.replace(style, sets=tuple(sets))


@pytest.mark.parametrize("variant", ["tone-silhouette", "illustration", "index"])
def test_compiled_loop_is_the_numpy_loop(phantom, variant):
    vol, meta = phantom
    view = View.from_dict({"size": [40, 36], "eye": [1.2, 1.4, 2.4], "projection": "perspective"})
    style = presets.get("illustration" if variant == "illustration" else "tone-silhouette", meta)
    if variant == "index":
        style = _index_space(style, meta)
    grid = input_grid(vol.data, vol.spacing_zyx)
    a, _ = render_continuous(grid, style, view, meta, compiled=False, eps=0.0)
    b, _ = render_continuous(grid, style, view, meta, compiled=True, eps=0.0)
    assert a[..., 3].max() > 0.5  # the frame shows something
    np.testing.assert_allclose(b, a, atol=1e-9)


def test_the_crop_keeps_a_tf_bump_between_two_voxel_values():
    """Voxels 0 and 10 side by side, alpha > 0 only on (4, 6): no voxel is opaque, the cells
    between them are, and the crop keeps them (an uncropped field gives the same frame)."""
    data = np.zeros((6, 6, 6), np.float32)
    data[:, :, 3:] = 10.0
    vol = Volume(data, (1.0, 1.0, 1.0), "step", "test")
    meta = build_meta(vol, 1, 8)
    style = _style([[4, *COLOUR, 0.0], [5, *COLOUR, 0.5], [6, *COLOUR, 0.0]])
    view = View.from_dict({"size": [33, 9]})  # the bump is a fifth of a voxel: a ray at x = 0
    grid = input_grid(vol.data, vol.spacing_zyx)
    field = field_of(grid, style, meta)
    assert field is not None and field.value.shape[2] == 2  # only voxels 2 and 3 along x
    whole = dataclasses.replace(
        field_of(grid, _style(_flat(-1, 11, 0.5)), meta),  # every cell
        cells_lo_xyz=np.full(3, -1),
        cells_hi_xyz=np.array(data.shape[::-1]) - 1,
    )
    cam = Camera.from_view(view)
    pal = build_palettes(style, view, meta, cam)
    for compiled in COMPILED:
        got = march(grid, field, style, pal, cam, meta, compiled, eps=0.0)
        want = march(grid, whole, style, pal, cam, meta, compiled, eps=0.0)
        assert got[..., 3].max() > 0.1
        np.testing.assert_allclose(got, want, atol=1e-12)


# ------------------------------------- against the reference renderer's interpolated mode


def _blob(n=22):
    """A smooth ball: f = 200 exp(-r^2 / (2 (n/5)^2)) on n^3 unit voxels."""
    c = (n - 1) / 2
    k, j, i = np.meshgrid(*(np.arange(n, dtype=float),) * 3, indexing="ij")
    r2 = (i - c) ** 2 + (j - c) ** 2 + (k - c) ** 2
    return Volume((200 * np.exp(-r2 / (2 * (n / 5) ** 2))).astype(np.float32), (1.0,) * 3, "b", "t")


@pytest.fixture(scope="module")
def blob():
    vol = _blob()
    return vol, prepare(vol, 1, vol.data.shape[0] + 2, progress=False)


RAMP_TF = [[40, *COLOUR, 0.0], [120, 1.0, 0.9, 0.8, 0.15], [200, 1.0, 1.0, 1.0, 0.15]]
ALL_ON = {
    "silhouette": {"enabled": True, "width": 0.3, "fade": 0.3, "opacity": 0.8},
    "specular": {"enabled": True, "strength": 0.5, "shininess": 12},
    "gradient": {"enabled": True, "tone": [[0, 0.4], [1, 1]], "outline": [[0, 0.2], [1, 1]]},
}


def _both(blob, style):
    vol, prep = blob
    meta = prep.meta
    view = View.from_dict({"size": [48, 48], "eye": [1.2, 1.4, 2.4]})
    style = dataclasses.replace(style, classification="interpolated")
    cam = Camera.from_view(view)
    want = render_brick(prep.bricks[0], meta, build_palettes(style, view, meta, cam), cam)
    got, _ = render_continuous(brick_grid(vol.data, meta), style, view, meta, eps=0.0)
    return got, want.to_full()


def test_matches_the_interpolated_reference_within_its_scalar_and_magnitude_bytes(blob):
    """TF and gradient curves only (no lighting): the differences are the 8-bit Lloyd-Max
    index and magnitude byte alone. The blob's levels are up to 9.9 data units apart on the
    TF's ramp (0.15 alpha over 80 units): half a level moves a sample's alpha by up to 0.009.
    Measured: 1.8/255 at worst over the frame; the bound is 3/255."""
    got, want = _both(blob, _style(RAMP_TF, tone=OFF, gradient=ALL_ON["gradient"]))
    assert want[..., 3].max() > 0.3
    assert np.abs(got - want).max() < 3 / 255


def test_matches_the_interpolated_reference_within_its_codebook(blob):
    """Every unit on: the 240-direction codebook (10.5 deg at worst, 5 on average) turns a
    voxel's normal, so n.L, n.V and n.H move by up to 0.18 (the tone keys' slope is 0.375
    per unit of n.L, the silhouette's 0.8 / 0.3 per unit of n.V). Blended over 8 voxels and
    composited, that measures 6.6/255 at worst and 0.27/255 on average over the frame; the
    bounds are 10/255 and 0.6/255."""
    got, want = _both(blob, _style(RAMP_TF, **ALL_ON))
    diff = np.abs(got - want)
    assert want[..., 3].max() > 0.3 and want[..., :3].max() > 0.1
    assert diff.max() < 10 / 255
    assert diff.mean() < 0.6 / 255


# ---------------------------------------------------------------------- closed forms


@pytest.mark.parametrize("compiled", COMPILED)
def test_a_constant_volume_renders_the_tf_colour_with_tone_zero_and_no_silhouette(compiled):
    """No gradient anywhere: every sample is lit as "no normal", Tone(0) with Sil = Spec = 0,
    though both are enabled (the highlight's weight G2 is 1)."""
    vol = Volume(np.full((12, 8, 10), 50.0, np.float32), (1.0, 1.0, 1.0), "c", "test")
    meta = build_meta(vol, 1, 14)
    alpha = 0.1
    style = _style(_flat(0, 100, alpha), **{k: ALL_ON[k] for k in ("silhouette", "specular")})
    view = View.from_dict({"size": [20, 20]})
    grid = input_grid(vol.data, vol.spacing_zyx)
    img, pal = render_continuous(grid, style, view, meta, compiled, eps=0.0)
    tone0 = piecewise(style.sets[0].tone.keys, np.array([0.0]))[0]
    opacity = 1 - (1 - alpha) ** (style.sampling * _plane_count(pal.ds))
    inside = _interior(grid, view, margin=0)
    assert inside.sum() >= 100
    want = np.concatenate([np.array(COLOUR) * tone0 * opacity, [opacity]])
    np.testing.assert_allclose(img[inside], np.broadcast_to(want, img[inside].shape), atol=1e-12)


RAMP_SPACING = (2.0, 1.0, 0.5)  # z, y, x: anisotropic, so the normal depends on it


@pytest.mark.parametrize("compiled", COMPILED)
def test_a_linear_ramp_has_one_normal_so_every_unit_is_its_closed_form(compiled):
    """f = i + 3 j with spacing (2, 1, 0.5): grad (2, 3, 0), n = -(2, 3, 0) / 13^0.5 at every
    interior sample; tone is the keys at n.L, the silhouette is full (n.V = 0), the highlight
    is strength (n.H)^shininess, G at |grad| / scale; N equal samples composite in closed form."""
    k, j, i = np.meshgrid(np.arange(6), np.arange(12), np.arange(10), indexing="ij")
    vol = Volume((i + 3.0 * j).astype(np.float32), RAMP_SPACING, "ramp", "test")
    meta = build_meta(vol, 1, 14)
    alpha = 0.2
    style = _style(_flat(-1, 99, alpha), **ALL_ON)
    view = View.from_dict({"size": [24, 24]})
    grid = input_grid(vol.data, vol.spacing_zyx)
    img, pal = render_continuous(grid, style, view, meta, compiled, eps=0.0)
    n = -np.array([2.0, 3.0, 0.0]) / math.sqrt(13)
    light = np.array(style.light) / np.linalg.norm(style.light)  # view = world for this camera
    v = np.array([0.0, 0.0, 1.0])
    h = (light + v) / np.linalg.norm(light + v)
    rs = style.sets[0]
    m = min(math.sqrt(13) / meta.magnitude_scale, 1.0)
    g1 = piecewise(rs.gradient.tone, np.array([m]))[0, 0]
    g2 = piecewise(rs.gradient.outline, np.array([m]))[0, 0]
    tone = piecewise(rs.tone.keys, np.array([n @ light]))[0]
    sil = rs.silhouette.opacity  # |n.V| = 0 <= width
    spec = rs.specular.strength * (n @ h) ** rs.specular.shininess
    e = style.sampling

    def corr(a):
        return 1 - (1 - a) ** e

    a1, am, a_s = corr(alpha * g1), corr(alpha * g2), corr(alpha * sil * g2)
    p1 = np.concatenate([a1 * np.array(COLOUR) * tone, [a1]])
    p2 = np.concatenate([a_s * np.array(rs.silhouette.color) + am * spec, [a_s]])
    sample = p2 + (1 - a_s) * p1
    count = _plane_count(pal.ds)
    want = sample * (1 - (1 - sample[3]) ** count) / sample[3]
    inside = _interior(grid, view)
    assert inside.sum() >= 20 and n @ h > 0.2
    np.testing.assert_allclose(img[inside], np.broadcast_to(want, img[inside].shape), atol=1e-12)


@pytest.mark.parametrize("compiled", COMPILED)
def test_a_checkerboard_renders_finite_and_symmetric(compiled):
    """Central differences of a checkerboard vanish at every interior voxel (both neighbours
    have the other colour): no normal there, no NaN, and the odd-sized board's mirror
    symmetries in x and y show in the frame (lit along the view, so the lights keep them)."""
    k, j, i = np.meshgrid(*(np.arange(9),) * 3, indexing="ij")
    vol = Volume((100.0 * ((i + j + k) % 2)).astype(np.float32), (1.0,) * 3, "check", "test")
    meta = build_meta(vol, 1, 11)
    style = _style([[-1, 0.2, 0.5, 0.9, 0.05], [101, 0.9, 0.5, 0.2, 0.3]], **ALL_ON)
    style = dataclasses.replace(style, light=(0.0, 0.0, 1.0))  # L, V and H along the view
    view = View.from_dict({"size": [27, 27]})
    grid = input_grid(vol.data, vol.spacing_zyx)
    assert np.all(grid.gradient[1:-1, 1:-1, 1:-1] == 0)
    img, _ = render_continuous(grid, style, view, meta, compiled, eps=0.0)
    assert np.all(np.isfinite(img)) and img[..., 3].max() > 0.5
    np.testing.assert_allclose(img, img[:, ::-1], atol=1e-12)
    np.testing.assert_allclose(img, img[::-1, :], atol=1e-12)


def test_an_empty_style_renders_nothing(phantom):
    vol, meta = phantom
    style = presets.get("tone", meta)
    style = dataclasses.replace(
        style, sets=tuple(dataclasses.replace(rs, enabled=False) for rs in style.sets)
    )
    view = View.from_dict({"size": [16, 12]})
    img, _ = render_continuous(input_grid(vol.data, vol.spacing_zyx), style, view, meta)
    assert img.shape == (12, 16, 4) and not img.any()

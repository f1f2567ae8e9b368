"""The float64 exact renderer (cluster.reference.exact) and the quality suite's metrics.

Two checks that it is the product's model: with every source on it reproduces
the reference renderer on a prepared brick; with every source off it gives the
analytic frame of a linear ramp (constant exact normal, known sample count).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from cluster.bench.image_metrics import psnr, ssim
from cluster.reference import exact, exact_classify, exact_grid
from cluster.reference.exact import render_exact
from cluster.reference.exact_grid import Sources, brick_grid, input_grid
from cluster.reference.render import render_brick
from cluster.style import Camera, Style, View, build_palettes, piecewise, presets
from cluster.volume import Volume, direction_index, load, prepare
from cluster.volume.prepare import build_meta

pytestmark = pytest.mark.timeout(120)

# numba is a main dependency (the CPU backend): the compiled loop is always
# tested beside the numpy fallback.
COMPILED = [False, True]


@pytest.fixture(scope="module")
def phantom():
    vol = load("builtin:phantom@24")
    return vol, prepare(vol, 1, 20, progress=False)


@pytest.mark.parametrize("compiled", COMPILED)
@pytest.mark.parametrize("preset", ["tone-silhouette", "illustration"])
def test_all_sources_on_is_the_reference_renderer_of_the_brick(
    phantom, preset, compiled, monkeypatch
):
    monkeypatch.setattr(exact, "TRANSMITTANCE_EPS", 0.0)  # no early stop: the reference has none
    vol, prep = phantom
    meta = prep.meta
    view = View.from_dict({"size": [40, 36], "eye": [1.2, 1.4, 2.4]})
    style = presets.get(preset, meta)
    cam = Camera.from_view(view)
    want = render_brick(prep.bricks[0], meta, build_palettes(style, view, meta, cam), cam)
    got, _ = render_exact(
        brick_grid(vol.data, meta), style, view, meta, Sources.product(), compiled
    )
    assert want.to_full()[..., 3].max() > 0.5  # the frame shows something
    np.testing.assert_allclose(got, want.to_full(), atol=1e-5)


RAMP_SPACING = (2.0, 1.0, 0.5)  # z, y, x: anisotropic, so the normal depends on it
RAMP_ALPHA = 0.2


def _ramp():
    """f = i + 3 j on a 6 x 12 x 10 grid: gradient (2, 3, 0) per length, N = -(2, 3, 0) / 13^0.5."""
    k, j, i = np.meshgrid(np.arange(6), np.arange(12), np.arange(10), indexing="ij")
    data = (i + 3.0 * j).astype(np.float32)
    vol = Volume(data, RAMP_SPACING, "ramp", "test")
    meta = build_meta(vol, 1, 8)
    c = (0.9, 0.6, 0.3)
    style = Style.from_dict(
        {
            "sets": [
                {
                    "transfer": {
                        "space": "value",
                        "points": [[-1, *c, RAMP_ALPHA], [99, *c, RAMP_ALPHA]],
                    },
                    "tone": {"enabled": True},
                    "silhouette": {"enabled": False},
                    "specular": {"enabled": False},
                    "gradient": {"enabled": False},
                },
            ],
            "depth_cue": {"enabled": False},
        }
    )
    view = View.from_dict({"size": [24, 24]})
    return vol, meta, style, view, np.array(c)


def _interior(grid, view):
    """Pixels whose samples blend interior voxels only (x, y away from the clamped faces)."""
    o, _ = Camera.from_view(view).rays()
    t = (o[..., :2] - grid.origin_xyz[:2]) / grid.step_xyz[:2]
    n = np.array(grid.value.shape[2:0:-1])
    return np.all((t >= 1) & (t <= n - 2), axis=-1)


def _expected(style, view, meta, normal, colour):
    light = np.array(style.light) / np.linalg.norm(style.light)  # view = world for this camera
    tone = piecewise(style.sets[0].tone.keys, np.array([normal @ light]))[0]
    ds = exact.REFERENCE_SAMPLING * meta.dref
    half = 0.5  # the box's z extent is the longest side: [-0.5, 0.5]
    count = math.floor(half / ds + 1e-6) - math.ceil(-half / ds - 1e-6) + 1
    opacity = 1 - (1 - RAMP_ALPHA) ** (exact.REFERENCE_SAMPLING * count)
    return np.concatenate([colour * tone * opacity, [opacity]])


@pytest.mark.parametrize("compiled", COMPILED)
def test_all_sources_off_gives_the_analytic_ramp(compiled):
    vol, meta, style, view, colour = _ramp()
    grid = input_grid(vol.data, vol.spacing_zyx)
    img, _ = render_exact(grid, style, view, meta, Sources(), compiled)
    inside = _interior(grid, view)
    assert inside.sum() >= 20
    normal = -np.array([2.0, 3.0, 0.0]) / math.sqrt(13)
    np.testing.assert_allclose(
        img[inside],
        np.broadcast_to(_expected(style, view, meta, normal, colour), img[inside].shape),
        atol=1e-6,
    )


def test_codebook_alone_shades_with_the_nearest_direction():
    vol, meta, style, view, colour = _ramp()
    grid = input_grid(vol.data, vol.spacing_zyx)
    img, _ = render_exact(grid, style, view, meta, Sources.only("codebook"))
    normal = -np.array([2.0, 3.0, 0.0]) / math.sqrt(13)
    nearest = np.asarray(meta.directions)[direction_index(normal[None])[0]]
    assert np.degrees(np.arccos(nearest @ normal)) > 0.1  # the codebook does change it
    inside = _interior(grid, view)
    want = _expected(style, view, meta, nearest, colour)
    np.testing.assert_allclose(img[inside], np.broadcast_to(want, img[inside].shape), atol=1e-5)


def test_spacing_on_uses_the_styles_sampling():
    vol, meta, style, view, colour = _ramp()
    grid = input_grid(vol.data, vol.spacing_zyx)
    fine, _ = render_exact(grid, style, view, meta, Sources())
    coarse, pal = render_exact(grid, style, view, meta, Sources.only("spacing"))
    assert pal.ds == pytest.approx(style.sampling * meta.dref)
    inside = _interior(grid, view)
    # 13 planes at spacing 1 against 97 at 1/8: opacity 1 - 0.8^13 against 1 - 0.8^12.125
    assert coarse[inside][:, 3] == pytest.approx(1 - (1 - RAMP_ALPHA) ** 13)
    assert fine[inside][:, 3] == pytest.approx(1 - (1 - RAMP_ALPHA) ** (97 / 8))


def test_curve_is_piecewise_steps_included():
    pts = [[0, 0, 1], [0.3, 1, 0], [0.3, 0.2, 0.5], [1, 0.4, 0.4]]
    x = np.concatenate([np.linspace(-0.5, 1.5, 201), [0.3, 0.0, 1.0]])
    np.testing.assert_allclose(exact_classify.curve(pts, x), piecewise(pts, x), atol=1e-12)


def test_sources_helpers():
    assert Sources.product().without("codebook") == Sources(True, True, False, True, True)
    assert Sources.only("spacing") == Sources(spacing=True)
    assert set(exact_grid.SOURCES) == set(Sources.__dataclass_fields__)


# --------------------------------------------------------------- PSNR and SSIM


def test_psnr_of_identical_and_of_a_known_offset():
    rng = np.random.default_rng(1)
    a = rng.random((32, 40, 3))
    assert psnr(a, a) == math.inf
    assert psnr(a, a + 0.01) == pytest.approx(40.0)  # 10 log10(1 / 0.01^2)
    noisy = a + rng.normal(0, 0.05, a.shape)
    assert psnr(a, noisy) == pytest.approx(-20 * math.log10(0.05), abs=0.1)


def test_ssim_identical_constant_and_noise():
    rng = np.random.default_rng(2)
    a = rng.random((40, 40, 3))
    assert ssim(a, a) == pytest.approx(1.0)
    # Constant images: variances and covariance vanish, only the luminance term is left.
    c1 = 0.01**2
    want = (2 * 0.4 * 0.6 + c1) / (0.4**2 + 0.6**2 + c1)
    assert ssim(np.full((20, 20), 0.4), np.full((20, 20), 0.6)) == pytest.approx(want)
    s1 = ssim(a, a + rng.normal(0, 0.02, a.shape))
    s2 = ssim(a, a + rng.normal(0, 0.2, a.shape))
    assert 1 > s1 > s2 > 0
    with pytest.raises(ValueError, match="equal"):
        ssim(a, a[:-1])


def test_octahedral_code_is_within_a_degree_of_every_direction():
    from cluster.volume.codebook import random_directions

    v = random_directions(20000, seed=4)
    d = exact_classify.octahedral(v)
    err = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", d, v), -1, 1)))
    assert err.max() < 1.0 and err.mean() < 0.4  # the 240 codebook: 5 deg mean, 10.5 max
    axes = np.vstack([np.eye(3), -np.eye(3)])  # 0 falls between two codes: half a step off
    cos = np.einsum("ij,ij->i", exact_classify.octahedral(axes), axes)
    assert np.all(np.degrees(np.arccos(np.minimum(cos, 1))) < 0.5)


def test_cached_units_do_not_leak_between_variants(phantom):
    vol, prep = phantom
    meta = prep.meta
    view = View.from_dict({"size": [32, 32], "eye": [1.2, 1.4, 2.4]})
    style = presets.get("illustration", meta)
    shared = input_grid(vol.data, vol.spacing_zyx)
    variants = [Sources(), Sources.product(), Sources.only("codebook"), Sources.only("scalars")]
    for src in variants:
        got, _ = render_exact(shared, style, view, meta, src)
        fresh, _ = render_exact(input_grid(vol.data, vol.spacing_zyx), style, view, meta, src)
        np.testing.assert_array_equal(got, fresh)
    assert shared._units
    shared.forget()
    assert not shared._units

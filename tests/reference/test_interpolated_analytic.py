"""The interpolated classification (docs/contract.md#classification) against closed forms.

Small generated volumes, each prepared by the real pipeline (``prepare``; uint8
input, so index = value; one brick of ``n + 2`` texels, so the texels sit on
the voxel centres), rendered orthographically along -z with one unit of the
NPR model on, and checked against what that unit computes on the continuous
shape:

- a ball's silhouette ring has the width of the rim where ``|n . V| <= width``;
- the tone across a cylinder follows ``n . L`` along its cross-section;
- the specular highlight of a ball peaks where ``n = H``;
- where the gradient vanishes (a constant volume, a checkerboard's flats and
  saddles) the frame is finite, mirror-symmetric and free of speckle.

Each runs on the numpy reference (``cluster.reference.render_brick``), the
CPU backend and the GL renderer (the ``gl`` tier). The silhouette case keeps
the prepared normals (the 240-direction codebook, about 7 degrees apart at
worst); the others quantise the texels' central differences on a codebook
made for the scene (:func:`requantised`), so the tolerances measure the
model rather than the codebook.
"""

from __future__ import annotations

import dataclasses
import math
from types import SimpleNamespace

import numpy as np
import pytest

from cluster.reference import render_brick
from cluster.style import Camera, Style, View, build_palettes
from cluster.volume import Volume, prepare
from cluster.volume.codebook import NO_GRADIENT
from testkit.scenes import save_diff

pytestmark = pytest.mark.timeout(120)

OFF = {"enabled": False}
N = 40  # voxels a side of the ball and cylinder volumes
RADIUS = 14.0  # their radius, in voxels
SOFT = 1.5  # their edge: 255 / (1 + exp((r - RADIUS) / SOFT)), crossing 127.5 at RADIUS
SIZE = 64  # image pixels a side
ORTHO = 0.9  # world units the image spans (the volume spans 1)
PIXEL = ORTHO / SIZE  # world units per pixel
R_WORLD = RADIUS / N
R_PX = R_WORLD / PIXEL  # the radius in pixels (about 24.9)
SAMPLING = 0.5  # half-voxel slices
VIEW = {"size": [SIZE, SIZE], "ortho_height": ORTHO}  # along -z: V = +z, right x, up y

# Opaque from index 128 up (the iso-surface f = 127.5 is r = RADIUS),
# transparent below: each pixel is the first sample inside the shape.
STEP_WHITE = [[0, 1, 1, 1, 0], [127, 1, 1, 1, 0], [128, 1, 1, 1, 1], [255, 1, 1, 1, 1]]
STEP_BLACK = [[0, 0, 0, 0, 0], [127, 0, 0, 0, 0], [128, 0, 0, 0, 1], [255, 0, 0, 0, 1]]
TONE_KEYS = [[-1, 0.1, 0.2, 0.3], [1, 0.9, 0.8, 0.7]]  # linear in n . L


def one_unit(points, **units):
    """One set over index ``points`` with every unit off but ``units``."""
    base = {"tone": OFF, "silhouette": OFF, "specular": OFF, "gradient": OFF, "position": OFF}
    return {"transfer": {"space": "index", "points": points}, **base, **units}


def unit(v):
    v = np.asarray(v, np.float64)
    return v / np.linalg.norm(v)


# ---------------------------------------------------------------- backends


def draw(backend, scene, sets, view=VIEW, **top):
    """The interpolated frame of ``scene`` (float64, checked finite) and its camera."""
    doc = {"classification": "interpolated", "depth_cue": OFF, "sampling": SAMPLING, **top}
    style = Style.from_dict({**doc, "sets": sets})
    v = View.from_dict(view)
    cam = Camera.from_view(v)
    pal = build_palettes(style, v, scene.meta, cam)
    assert pal.interpolated
    img = np.asarray(backend(scene.brick, scene.meta, pal, cam), np.float64)
    assert img.shape == (v.size[1], v.size[0], 4)
    assert np.isfinite(img).all(), "the frame holds a NaN or an infinity"
    return img, cam


def screen_xy(cam):
    """Each pixel's ray, as world coordinates along the camera's right and up axes."""
    origins, _ = cam.rays()
    return origins @ cam.right, origins @ cam.up


# ---------------------------------------------------------------- scenes and codebooks


def prepared_scene(data):
    """``data`` (uint8, z y x) prepared as one brick whose texels are its voxels."""
    assert data.dtype == np.uint8
    volume = Volume(data, (1.0, 1.0, 1.0), "analytic", "test")
    prep = prepare(volume, 1, max(data.shape) + 2, progress=False)
    brick = prep.bricks[0]
    assert np.array_equal(brick.scalar[1:-1, 1:-1, 1:-1], data)  # the texels are the voxels
    return SimpleNamespace(meta=prep.meta, brick=brick)


def centred(n):
    """Voxel coordinates (z, y, x) from the volume's centre (world 0)."""
    c = (n - 1) / 2
    return np.meshgrid(*(np.arange(n) - c,) * 3, indexing="ij")


def smooth_inside(r):
    """255 inside radius RADIUS, 0 outside, a logistic edge SOFT voxels wide."""
    return np.rint(255.0 / (1.0 + np.exp((r - RADIUS) / SOFT))).astype(np.uint8)


def requantised(scene, codebook):
    """``scene`` with its normals quantised on ``codebook`` (240 unit rows) instead.

    The normals are the central differences of the texels (edge-padded, as
    the preparation pads the volume), ``n = -grad / |grad|``, each mapped to
    its nearest codebook row (the first of equals), magnitude 0 to "no
    gradient"; the magnitude byte is ``|grad|`` over its maximum. A codebook
    made for a scene resolves its normals far finer than the prepared one's
    240 directions over the whole sphere.
    """
    s = np.pad(scene.brick.scalar.astype(np.float64), 1, mode="edge")
    g = []
    for axis in (2, 1, 0):  # x, y, z
        hi = [slice(1, -1)] * 3
        lo = [slice(1, -1)] * 3
        hi[axis] = slice(2, None)
        lo[axis] = slice(None, -2)
        g.append((s[tuple(hi)] - s[tuple(lo)]) / 2.0)
    grad = np.stack(g, axis=-1)
    mag = np.linalg.norm(grad, axis=-1)
    normal = -grad / np.where(mag > 0, mag, 1.0)[..., None]
    direction = np.argmax(normal @ np.asarray(codebook).T, axis=-1)
    direction = np.where(mag > 0, direction, NO_GRADIENT).astype(np.uint8)
    magnitude = np.rint(255.0 * mag / max(mag.max(), 1e-9)).astype(np.uint8)
    brick = dataclasses.replace(scene.brick, direction=direction, magnitude=magnitude)
    meta = dataclasses.replace(scene.meta, directions=np.array(codebook, np.float64))
    return SimpleNamespace(meta=meta, brick=brick)


def circle_codebook():
    """240 directions 1.5 degrees apart on the xz great circle (a y-axis cylinder's normals)."""
    a = 2.0 * np.pi * np.arange(240) / 240
    return np.stack([np.sin(a), np.zeros_like(a), np.cos(a)], axis=1)


def cap_codebook(axis, half_angle_deg=20.0):
    """``axis`` and 239 Fibonacci directions within ``half_angle_deg`` of it, ~2 degrees apart."""
    axis = unit(axis)
    i = np.arange(240)
    cos_t = 1.0 - (1.0 - math.cos(math.radians(half_angle_deg))) * i / 239
    sin_t = np.sqrt(1.0 - cos_t**2)
    phi = np.pi * (3.0 - math.sqrt(5.0)) * i
    e1 = unit(np.cross(axis, [1.0, 0.0, 0.0] if abs(axis[0]) < 0.9 else [0.0, 1.0, 0.0]))
    e2 = np.cross(axis, e1)
    return cos_t[:, None] * axis + sin_t[:, None] * (
        np.cos(phi)[:, None] * e1 + np.sin(phi)[:, None] * e2
    )


#: Closed under the reflections of the axes and their swaps: the 26 directions
#: of a voxel's neighbours (a checkerboard's central differences point only
#: along these), then +z again as filler. The prepared codebook is not
#: mirror-symmetric (its Lloyd iterations move directions by up to 4 degrees),
#: so with it a mirrored gradient need not get the mirrored direction.
_NEIGHBOURS = np.array(
    [(i, j, k) for i in (-1, 0, 1) for j in (-1, 0, 1) for k in (-1, 0, 1) if i or j or k],
    np.float64,
)
SYMMETRIC_CODEBOOK = np.concatenate(
    [
        _NEIGHBOURS / np.linalg.norm(_NEIGHBOURS, axis=1, keepdims=True),
        np.tile([[0.0, 0.0, 1.0]], (240 - len(_NEIGHBOURS), 1)),
    ]
)


@pytest.fixture(scope="module")
def ball():
    z, y, x = centred(N)
    return prepared_scene(smooth_inside(np.sqrt(x * x + y * y + z * z)))


@pytest.fixture(scope="module")
def cylinder():
    """Axis along y through the centre (from +z a vertical band), normals on a fine circle."""
    z, y, x = centred(N)
    return requantised(prepared_scene(smooth_inside(np.sqrt(x * x + z * z))), circle_codebook())


# ---------------------------------------------------------------- a ball's silhouette


@pytest.mark.parametrize("width", [0.4, 0.7])
def test_ball_silhouette_ring_width(backend, ball, width, artifacts):
    """The dark ring of a ball seen with the silhouette alone is the rim ``|n . V| <= w``.

    Derivation: orthographic view along -z (V = +z), a ball of radius R. The
    ray at distance r <= R from the centre meets the sphere at
    ``p = (r, z = sqrt(R^2 - r^2))`` (in the plane of the ray and the axis),
    whose outward normal is ``p / R``, so ``n . V = sqrt(1 - (r / R)^2)``.
    With ``fade = 0`` the silhouette is on where ``n . V <= w``, that is for
    ``r >= R sqrt(1 - w^2)``: a ring from ``R sqrt(1 - w^2)`` to ``R``,
    ``R (1 - sqrt(1 - w^2))`` wide (an orthographic view projects r 1:1;
    R = 24.9 pixels: 2.1 pixels for w = 0.4, 7.1 for w = 0.7).

    The TF is opaque white from the iso-value at radius R and the silhouette
    opaque black, so each covered pixel is white (inside the ring) or black
    (on it). The ring is measured from areas (the covered pixels give
    ``R_out = sqrt(count / pi)``, the white ones the inner radius), which
    resolves it below a pixel: it must be the closed form within one pixel
    (measured: within 0.3). The prepared normals are the codebook's, a few
    degrees off: at w = 0.7 the inner edge moves 24 pixels per unit of
    ``n . V``, so single pixels may sit up to 2 pixels across the edge, no
    farther (no dark speck inside, no white one on the ring).
    """
    sil = {"enabled": True, "width": width, "fade": 0.0, "opacity": 1.0, "color": [0, 0, 0]}
    img, cam = draw(backend, ball, [one_unit(STEP_WHITE, silhouette=sil)])
    sx, sy = screen_xy(cam)
    r_px = np.hypot(sx, sy) / PIXEL
    covered = img[..., 3] > 0.5
    dark = covered & (img[..., :3].mean(axis=-1) < 0.5)
    white = covered & ~dark
    r_out = math.sqrt(covered.sum() / math.pi)
    r_in = math.sqrt(white.sum() / math.pi)
    want_in = R_PX * math.sqrt(1.0 - width * width)
    ring, want = r_out - r_in, R_PX - want_in
    if abs(ring - want) > 1.0:
        save_diff(artifacts, f"interpolated_ball_silhouette_{width}", img, img)
    assert abs(r_out - R_PX) <= 0.5, (r_out, R_PX)
    assert abs(ring - want) <= 1.0, f"ring {ring:.2f} px, closed form {want:.2f} px"
    assert r_px[dark].min() >= want_in - 2.0 and r_px[white].max() <= want_in + 2.0


# ---------------------------------------------------------------- tone across a cylinder


@pytest.mark.parametrize("light", [[0.6, 0.0, 1.0], [-1.0, 0.0, 0.4]])
def test_tone_across_a_cylinder_follows_n_dot_l(backend, cylinder, light):
    """Tone alone on a cylinder seen side-on is linear in ``n . L`` across it.

    The cylinder's axis is y, the view along -z. At screen x (|x| < R) the
    ray meets the surface at ``(x, z = sqrt(R^2 - x^2))`` in the xz plane,
    whose outward normal is ``n = (x / R, 0, sqrt(1 - (x / R)^2))``, so
    ``n . L = (x L_x + sqrt(R^2 - x^2) L_z) / R``. The TF colour is white and
    opaque, and with two tone keys at ``n . L = -1`` and ``1`` the pixel is
    ``k0 + (k1 - k0) (n . L + 1) / 2``. Checked on the two middle rows of a
    frame 8 rows high for ``|x| <= 0.9 R``, in units of ``n . L``: at most
    0.04 off, 0.015 on average (measured 0.021 and 0.008: the first opaque sample lies up to a
    slice inside the surface, where the normal has turned, and the uint8
    field's central differences are not exactly radial).
    """
    tone = {"enabled": True, "keys": TONE_KEYS}
    strip = {"size": [SIZE, 8], "ortho_height": 8 * PIXEL}  # the middle rows, same pixels
    sets = [one_unit(STEP_WHITE, tone=tone)]
    img, cam = draw(backend, cylinder, sets, strip, light=light, sampling=0.25)
    sx, sy = screen_xy(cam)
    rows = np.argsort(np.abs(sy[:, 0]))[:2]
    u = sx[rows] / R_WORLD
    keep = np.abs(u) <= 0.9
    lv = unit(light)
    ndl = u[keep] * lv[0] + np.sqrt(1.0 - u[keep] ** 2) * lv[2]
    k0, k1 = np.asarray(TONE_KEYS[0][1:]), np.asarray(TONE_KEYS[1][1:])
    got = img[rows][keep]
    assert (got[:, 3] > 0.999).all()
    got_ndl = (got[:, :3] - k0) / ((k1 - k0) / 2.0) - 1.0  # each channel's n . L
    err = np.abs(got_ndl - ndl[:, None]).max(axis=1)
    assert err.max() <= 0.04, f"max n.L error {err.max():.3f}"
    assert err.mean() <= 0.015, f"mean n.L error {err.mean():.4f}"


# ---------------------------------------------------------------- specular peak


@pytest.mark.parametrize("light", [[0.5, 0.4, 1.0], [-0.3, -0.6, 1.0]])
def test_specular_peak_sits_where_n_is_h(backend, ball, light):
    """The brightest pixel of a ball lit by the highlight alone is where ``n = H``.

    ``H = normalise(L + V)`` with V = +z (orthographic, view along -z). The
    outward normal of the sphere at ``p`` is ``p / R``, so ``n = H`` at
    ``p = R H``, which projects to the screen point ``R (H_x, H_y)``. The TF
    is opaque black and the highlight white (strength 1), so the pixel is
    ``max(0, n . H)^shininess``: 1 at the peak. The normals are quantised on
    a cap of 240 directions within 20 degrees of H, 2 degrees apart (the
    prepared codebook's, up to 7 degrees off, could move the peak by
    ``R sin(7) = 3`` pixels), where the
    highlight falls to ``cos(20)^40 = 0.08``. The brightest pixel of a window
    with a pixel centred on ``R H`` must be within one pixel of it (measured:
    that pixel itself, for both lights) and near 1.
    """
    h = unit(unit(light) + [0.0, 0.0, 1.0])
    scene = requantised(ball, cap_codebook(h))
    spec = {"enabled": True, "strength": 1.0, "shininess": 40, "color": [1, 1, 1]}
    # A window of 24 x 24 pixels around the peak, with a pixel centred on R H.
    cx, cy = (R_WORLD * h[:2] + 0.5 * PIXEL).tolist()
    window = {
        "size": [24, 24],
        "ortho_height": 24 * PIXEL,
        "center": [cx, cy, 0],
        "eye": [cx, cy, 3],
    }
    img, cam = draw(backend, scene, [one_unit(STEP_BLACK, specular=spec)], window, light=light)
    sx, sy = screen_xy(cam)
    bright = img[..., :3].mean(axis=-1)
    row, col = np.unravel_index(np.argmax(bright), bright.shape)
    off = (np.array([sx[row, col], sy[row, col]]) - R_WORLD * h[:2]) / PIXEL
    assert np.hypot(*off) <= 1.0, f"peak {off} pixels from R H"
    assert bright[row, col] >= 0.95


# ---------------------------------------------------------------- where the gradient vanishes

#: Every unit on, the gradient factors off (G = 1), so any sample with a normal
#: shows its silhouette and highlight however weak its gradient.
ALL_ON = {
    "transfer": {"space": "index", "points": [[0, 0.2, 0.4, 0.8, 0.02], [255, 1, 0.9, 0.7, 0.2]]},
    "tone": {"enabled": True, "keys": TONE_KEYS},
    "silhouette": {"enabled": True, "width": 0.3, "fade": 0.2, "opacity": 1.0},
    "specular": {"enabled": True, "strength": 1.0, "shininess": 8},
    "gradient": OFF,
    "position": OFF,
}
AXIS_VIEW = {"size": [48, 48], "ortho_height": 1.2}  # along -z; box edges between pixel centres
ON_AXIS = [0.0, 0.0, 1.0]  # a light along the view axis keeps the scene's mirror symmetry


def assert_mirror_symmetric(img, atol=1e-5):
    """The frame equals its mirror images left-right, top-bottom and across the diagonal."""
    for name, mirror in (
        ("left-right", img[:, ::-1]),
        ("top-bottom", img[::-1]),
        ("transposed", img.transpose(1, 0, 2)),
    ):
        err = float(np.abs(img - mirror).max())
        assert err <= atol, f"the {name} mirror image differs by {err}"


def test_a_constant_volume_renders_flat_finite_and_as_the_corners_mode(backend):
    """No gradient anywhere: every sample is unlit (Tone(0), no silhouette, no highlight).

    Every ray along -z meets the same slices of the same value, so every
    covered pixel has the same colour; and where the data are locally
    constant the two classifications agree (docs/contract.md#classification).
    """
    scene = prepared_scene(np.full((16, 16, 16), 100, np.uint8))
    assert not scene.brick.magnitude.any()
    img, cam = draw(backend, scene, [ALL_ON], AXIS_VIEW, light=ON_AXIS)
    covered = img[..., 3] > 0
    assert covered.sum() == 40 * 40  # the box spans 1 of the 1.2 world units
    values = img[covered]
    assert values[:, 3].min() > 0.3
    assert float(np.ptp(values, axis=0).max()) <= 1e-6, "covered pixels differ (speckle)"
    assert_mirror_symmetric(img)
    style = Style.from_dict({"depth_cue": OFF, "sampling": SAMPLING, "sets": [ALL_ON]})
    pal = build_palettes(style, View.from_dict(AXIS_VIEW), scene.meta, cam)
    assert not pal.interpolated
    np.testing.assert_allclose(
        img, render_brick(scene.brick, scene.meta, pal, cam).to_full(), atol=1e-5
    )


@pytest.mark.parametrize("cell", [1, 3])
def test_a_checkerboard_renders_finite_and_symmetric(backend, cell):
    """Flats, edges and saddles: a checkerboard of ``cell``-voxel cubes, 21 voxels a side.

    With ``cell = 1`` every central difference inside is zero (the neighbours
    either side are equal): only the faces' texels have gradients, and the
    blends of theirs with zeros cancel to rounding noise. With ``cell = 3``
    the texels beside a face between cells have gradients, and where 8 cells
    meet the 8 neighbours' normals cancel: saddles. The cells lie
    symmetrically about the centre (7 of 3 voxels), the normals are on a
    mirror-symmetric codebook and the light is along the view axis, so the
    frame must equal its mirror images: a sample whose blended normal is
    rounding noise lit at random would break that (a normal-length threshold
    of 1e-300 instead of 1e-4 breaks it by 0.015).
    """
    n = 21
    idx = np.arange(n) // cell
    board = (idx[:, None, None] + idx[None, :, None] + idx[None, None, :]) % 2
    scene = requantised(
        prepared_scene(np.where(board == 1, 220, 30).astype(np.uint8)), SYMMETRIC_CODEBOOK
    )
    inside = scene.brick.magnitude[2:-2, 2:-2, 2:-2]
    assert not inside.any() if cell == 1 else inside.any()
    img, _ = draw(backend, scene, [ALL_ON], AXIS_VIEW, light=ON_AXIS)
    assert img[..., 3].max() > 0.3
    assert_mirror_symmetric(img)

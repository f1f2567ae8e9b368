"""Toon bands (``tone.bands``, ``tone.band_smooth``; docs/style.md) on a lit ball.

A solid ball (uint8, prepared as one brick whose texels are its voxels),
opaque white from index 128 up, lit from screen right (``L`` = +x) and seen
along -z with only the tone unit on: a pixel at screen ``x`` inside the disc
of radius ``R`` sees the surface normal with ``n . L = x / R``. With k bands
each pixel away from the outline and from the band edges shows its band's
level exactly, and there are exactly k levels; smoothing adds intermediate
values only near the edges; bands off leave the palettes bit-identical.
Both classifications, on the numpy reference, the CPU backend and GL. Bad
values name the field in the document, on the CLI (exit 2) and at the host
(refused, its state kept).
"""

from __future__ import annotations

import numpy as np
import pytest

from cluster.cli import main
from cluster.host.state import State, StateError
from cluster.style import Camera, Style, StyleError, View, build_palettes
from cluster.style.document import banded
from testkit.scenes import soft_ball

pytestmark = pytest.mark.timeout(120)

OFF = {"enabled": False}
N = 40
RADIUS = 14.0
SIZE = 64
ORTHO = 0.9
VIEW = {"size": [SIZE, SIZE], "ortho_height": ORTHO}
STEP_WHITE = [[0, 1, 1, 1, 0], [127, 1, 1, 1, 0], [128, 1, 1, 1, 1], [255, 1, 1, 1, 1]]
TONE_KEYS = [[-1, 0.1, 0.2, 0.3], [1, 0.9, 0.8, 0.7]]
#: Pixels closer than this (in n . L) to a band edge may blend two levels:
#: the prepared codebook's directions lie up to ~7 degrees from the true normal
#: (0.12 in n . L), corners blends the palettes of neighbouring texels too.
EDGE_MARGIN = {"corners": 0.17, "interpolated": 0.12}
INSIDE = 0.85  # of the radius: "away from the outline"


@pytest.fixture(scope="module")
def ball():
    return soft_ball(N, RADIUS)


def style_of(classification, **tone):
    base = {"silhouette": OFF, "specular": OFF, "gradient": OFF, "position": OFF}
    rs = {"transfer": {"space": "index", "points": STEP_WHITE}, **base}
    rs["tone"] = {"keys": TONE_KEYS, **tone}
    doc = {"classification": classification, "depth_cue": OFF, "sampling": 0.5}
    return Style.from_dict({**doc, "light": [1, 0, 0], "sets": [rs]})


def frame(backend, scene, style):
    v = View.from_dict(VIEW)
    cam = Camera.from_view(v)
    pal = build_palettes(style, v, scene.meta, cam)
    img = np.asarray(backend(scene.brick, scene.meta, pal, cam), np.float64)
    origins, _ = cam.rays()
    sx = (origins @ cam.right).reshape(SIZE, SIZE)
    sy = (origins @ cam.up).reshape(SIZE, SIZE)
    r_world = RADIUS / N
    inside = np.hypot(sx, sy) < INSIDE * r_world
    assert (img[inside, 3] > 0.99).all()
    rgb = img[..., :3] / np.maximum(img[..., 3:], 1e-9)
    return rgb, sx / r_world, inside


def levels(k):
    """Each band's level (the keys' value at its centre), (k, 3)."""
    centres = -1 + (np.arange(k) + 0.5) * 2 / k
    lo, hi = np.array(TONE_KEYS)[:, 1:]
    return lo + (centres[:, None] + 1) / 2 * (hi - lo)


@pytest.mark.parametrize("classification", ["corners", "interpolated"])
@pytest.mark.parametrize("k", [3, 5])
def test_k_bands_show_exactly_k_levels(backend, ball, classification, k):
    rgb, ndl, inside = frame(backend, ball, style_of(classification, bands=k))
    edges = -1 + 2 * np.arange(1, k) / k
    far = inside & (np.abs(ndl[..., None] - edges).min(axis=-1) > EDGE_MARGIN[classification])
    band = np.clip(np.floor((ndl + 1) * k / 2).astype(int), 0, k - 1)
    want = levels(k)[band]
    assert np.abs(rgb[far] - want[far]).max() <= 2 / 255
    # Distinct colours, up to the renderers' 2/255: exactly the k levels.
    nearest = np.abs(rgb[far][:, None, :] - levels(k)[None]).max(axis=-1).argmin(axis=-1)
    assert len(np.unique(nearest)) == k
    # Hard edges: everything inside is one of the k levels, but for the thin
    # blends of the classification itself (corners mixes neighbouring texels,
    # interpolated a table entry's width) within the margin.
    dist = np.abs(rgb[inside][:, None, :] - levels(k)[None]).max(axis=-1).min(axis=-1)
    near = np.abs(ndl[inside][:, None] - edges).min(axis=-1) <= EDGE_MARGIN[classification]
    assert (dist[~near] <= 2 / 255).all()


@pytest.mark.parametrize("classification", ["corners", "interpolated"])
def test_smoothing_blends_only_near_edges(backend, ball, classification):
    k, smooth = 3, 0.5
    rgb, ndl, inside = frame(backend, ball, style_of(classification, bands=k, band_smooth=smooth))
    edges = -1 + 2 * np.arange(1, k) / k
    dist_edge = np.abs(ndl[inside][:, None] - edges).min(axis=-1)
    dist_level = np.abs(rgb[inside][:, None, :] - levels(k)[None]).max(axis=-1).min(axis=-1)
    ramp = smooth / k  # half of the ramp's width in n . L
    assert (dist_level[dist_edge > ramp + EDGE_MARGIN[classification]] <= 2 / 255).all()
    between = dist_level > 0.05
    assert between.sum() > 20  # the ramps show
    assert (dist_edge[between] <= ramp + EDGE_MARGIN[classification]).all()


def test_bands_off_leaves_palettes_unchanged(ball):
    v = View.from_dict(VIEW)
    for cls in ("corners", "interpolated"):
        plain = build_palettes(style_of(cls), v, ball.meta)
        for off in ({"bands": 0}, {"bands": None}, {"band_smooth": 0.4}):
            other = build_palettes(style_of(cls, **off), v, ball.meta)
            assert np.array_equal(plain.tone, other.tone)
            assert np.array_equal(plain.tone_nl, other.tone_nl)
        on = build_palettes(style_of(cls, bands=4), v, ball.meta)
        assert len(np.unique(on.tone_nl[0], axis=0)) == 4


def test_banded_curve():
    keys = ((-1.0, 0.0, 0.0, 0.0), (1.0, 1.0, 1.0, 1.0))
    pts = np.array(banded(keys, 4, 0.0))
    assert np.allclose(pts[:, 1], [1 / 8, 1 / 8, 3 / 8, 3 / 8, 5 / 8, 5 / 8, 7 / 8, 7 / 8])
    assert np.allclose(pts[:, 0], [-1, -0.5, -0.5, 0, 0, 0.5, 0.5, 1])
    smooth = np.array(banded(keys, 4, 0.5))
    assert np.allclose(smooth[:, 0], [-1, -0.625, -0.375, -0.125, 0.125, 0.375, 0.625, 1])
    # A band centre on a step of the keys takes the right-hand value, as every curve does.
    cel = ((-1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0), (0.0, 1.0, 1.0, 1.0), (1.0, 1.0, 1.0, 1.0))
    assert banded(cel, 3, 0.0)[2][1:] == (1.0, 1.0, 1.0)


@pytest.mark.parametrize(
    ("field", "value"),
    [("bands", 1), ("bands", 33), ("bands", 2.5), ("bands", "x"), ("bands", True), ("bands", False)]
    + [("band_smooth", -0.1), ("band_smooth", 1), ("band_smooth", "x")],
)
def test_bad_values_name_the_field(field, value):
    with pytest.raises(StyleError, match=rf"sets\[0\]\.tone\.{field}"):
        style_of("corners", **{field: value})


def test_round_trip():
    s = style_of("corners", bands=7, band_smooth=0.25)
    assert Style.from_dict(s.to_dict()) == s
    assert s.to_dict()["sets"][0]["tone"]["bands"] == 7


def test_bad_bands_exit_2_on_the_cli(tmp_path, capsys):
    style = tmp_path / "s.json"
    style.write_text('{"sets": [{"tone": {"bands": 33}}]}')
    argv = ["render", "builtin:phantom@24", "--brick", "16", "--quiet", "--style", str(style)]
    assert main([*argv, "-o", str(tmp_path / "x.png")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "sets[0].tone.bands" in err, err


def test_bad_bands_are_refused_by_the_host_state_kept():
    s = State(Style(), View())
    s.set_style({"sets": [{"tone": {"bands": 4}}]}, patch=True)
    v, sv = s.version, s.style_version
    for tone in ({"bands": 1}, {"band_smooth": 1}):
        with pytest.raises(StateError) as info:
            s.set_style({"sets": [{"tone": tone}]}, patch=True)
        assert f"tone.{next(iter(tone))}" in str(info.value)
    assert (s.version, s.style_version) == (v, sv)
    assert s.snapshot().style["sets"][0]["tone"]["bands"] == 4

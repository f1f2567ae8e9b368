"""Depth halos (``halo``; cluster.style.halo, docs/style.md#depth-halos) on an analytic scene.

A small opaque cube floats in front of a large opaque slab that fills the
frame, seen along -z (orthographic). Every renderer's depth is the sample
plane ``dot(p, forward)`` of the first sample above ``halo.threshold``: two
values, the cube's front face and the slab's. The halo then darkens exactly
the slab pixels within ``width`` pixels (Chebyshev) of the cube's footprint,
and nothing else; the CPU backend's depth equals the numpy reference's.
Bad values name the field (document, CLI exit 2, host state kept).
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from cluster.cli import main
from cluster.host.state import State, StateError
from cluster.node import BrickRenderer
from cluster.node.cpu import CpuBrickRenderer
from cluster.reference import render_brick
from cluster.style import Camera, Style, StyleError, View, build_palettes
from cluster.style.halo import Halo, apply_halo, frame_with_halo, halo_opacity
from cluster.volume import Volume, prepare

pytestmark = pytest.mark.timeout(120)

N = 40
SIZE = 64
OFF = {"enabled": False}
OPAQUE = [[0, 1, 1, 1, 0], [127, 1, 1, 1, 0], [128, 1, 1, 1, 1], [255, 1, 1, 1, 1]]
VIEW = {"size": [SIZE, SIZE], "ortho_height": 0.9}


@pytest.fixture(scope="module")
def scene():
    data = np.zeros((N, N, N), np.uint8)
    data[4:10] = 255  # the slab, far from the eye (+z looks toward -z)
    data[26:32, 14:26, 14:26] = 255  # the cube, near
    prep = prepare(Volume(data, (1.0, 1.0, 1.0), "halo", "test"), 1, N + 2, progress=False)
    return SimpleNamespace(meta=prep.meta, brick=prep.bricks[0])


def style_of(classification="corners", **halo):
    rs = {"transfer": {"space": "index", "points": OPAQUE}}
    rs |= {k: OFF for k in ("silhouette", "specular", "gradient", "position", "tone")}
    doc = {"classification": classification, "depth_cue": OFF, "sampling": 0.5, "sets": [rs]}
    return Style.from_dict({**doc, "halo": {"enabled": True, "strength": 1.0, **halo}})


_drawn: dict = {}


def draw(renderer, scene, style):
    """``(rgba, depth)`` of the scene, drawn once per renderer, classification and
    depth threshold (the halo's width, strength and colour change nothing a
    renderer draws, only what the host does after)."""
    key = (renderer, style.classification, style.halo.enabled, style.halo.threshold)
    if key not in _drawn:
        _drawn[key] = _draw(renderer, scene, style)
    return _drawn[key]


def _draw(renderer, scene, style):
    v = View.from_dict(VIEW)
    cam = Camera.from_view(v)
    pal = build_palettes(style, v, scene.meta, cam)
    if renderer == "reference":
        image = render_brick(scene.brick, scene.meta, pal, cam)
    else:
        with CpuBrickRenderer(scene.brick, scene.meta) as r:
            image = r.render(pal, cam)
    return image.to_full(), image.depth_full()


def chebyshev_to(mask):
    """Per pixel, the Chebyshev distance in pixels to the nearest pixel of ``mask``."""
    ys, xs = np.nonzero(mask)
    yy, xx = np.mgrid[: mask.shape[0], : mask.shape[1]]
    d = np.maximum(np.abs(yy[..., None] - ys), np.abs(xx[..., None] - xs))
    return d.min(axis=-1)


@pytest.mark.parametrize("classification", ["corners", "interpolated"])
def test_cpu_depth_equals_the_reference(scene, classification):
    style = style_of(classification)
    _, ref = draw("reference", scene, style)
    _, cpu = draw("cpu", scene, style)
    assert np.array_equal(ref, cpu)
    levels = np.unique(ref)
    assert len(levels) >= 2 and np.isfinite(ref).all()  # the cube and the slab
    # (the cube's front face is nearer: dot(p, forward) smaller)
    assert (ref < 0).sum() > 300 and (ref > 0).sum() > 2000


@pytest.mark.parametrize("renderer", ["reference", "cpu"])
@pytest.mark.parametrize("width", [2, 5])
def test_a_band_of_the_width_darkens_behind_the_outline(scene, renderer, width):
    style = style_of(width=width)
    rgba, depth = draw(renderer, scene, style)
    out = apply_halo(rgba, depth, scene.meta.radius, style.halo)
    changed = np.abs(out - rgba).max(axis=-1) > 0
    cube = depth < 0
    dist = chebyshev_to(cube)
    assert not changed[cube].any()  # the object in front keeps its colour
    assert not changed[dist > width].any()  # nothing beyond the band
    band = (dist >= 1) & (dist <= width)
    assert changed[band].all()
    assert (out[band][:, :3] < rgba[band][:, :3]).all()  # darker (the colour is black)
    # Strength 1 and a step far above depth_scale: full black at the outline.
    assert np.allclose(out[dist == 1][:, :3], 0.0, atol=1e-6)


def test_drafts_scale_the_width_and_off_changes_nothing(scene):
    style = style_of(width=6)
    rgba, depth = draw("reference", scene, style)
    full = halo_opacity(depth, scene.meta.radius, style.halo) > 0
    half = halo_opacity(depth, scene.meta.radius, style.halo, scale=0.5) > 0
    dist = chebyshev_to(depth < 0)
    assert full[dist == 6].all() and not full[dist == 7].any()
    assert half[dist == 3].all() and not half[dist == 4].any()
    off = Style.from_dict({**style.to_dict(), "halo": OFF})
    assert frame_with_halo(rgba, depth, off, scene.meta.radius, SIZE) is rgba
    assert frame_with_halo(rgba, None, style, scene.meta.radius, SIZE) is rgba
    v = View.from_dict(VIEW)
    assert build_palettes(off, v, scene.meta).hit_alpha == 0.0
    assert draw("cpu", scene, off)[1] is None
    assert draw("reference", scene, off)[1] is None


def test_round_trip_and_defaults():
    s = style_of(width=9, color=[0.2, 0.1, 0.0])
    assert Style.from_dict(s.to_dict()) == s
    assert Style().halo == Halo() and not Halo().enabled
    assert Style().to_dict()["halo"]["enabled"] is False


@pytest.mark.parametrize(
    ("field", "value"),
    [("width", -1), ("width", 0), ("width", 65), ("width", 2.5), ("strength", 1.5)]
    + [("depth_scale", 0), ("threshold", 1), ("threshold", 0), ("enabled", "yes")]
    + [("color", [1, 2])],
)
def test_bad_values_name_the_field(field, value):
    with pytest.raises(StyleError, match=rf"halo\.{field}"):
        style_of(**{field: value})


def test_bad_width_exits_2_on_the_cli(tmp_path, capsys):
    style = tmp_path / "s.json"
    style.write_text('{"halo": {"enabled": true, "width": -3}}')
    argv = ["render", "builtin:phantom@24", "--brick", "16", "--quiet", "--style", str(style)]
    assert main([*argv, "-o", str(tmp_path / "x.png")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "halo.width" in err, err


def test_bad_halo_is_refused_by_the_host_state_kept():
    s = State(Style(), View())
    s.set_style({"halo": {"enabled": True, "width": 3}}, patch=True)
    v, sv = s.version, s.style_version
    for halo in ({"width": -2}, {"strength": 2}):
        with pytest.raises(StateError) as info:
            s.set_style({"halo": halo}, patch=True)
        assert f"halo.{next(iter(halo))}" in str(info.value)
    assert (s.version, s.style_version) == (v, sv)
    assert s.snapshot().style["halo"]["width"] == 3


@pytest.mark.gl
@pytest.mark.parametrize("classification", ["corners", "interpolated"])
def test_gl_depth_equals_the_reference(request, scene, classification):
    ctx = request.getfixturevalue("gl")  # skips (testkit.need) without headless GL
    style = style_of(classification)
    v = View.from_dict(VIEW)
    cam = Camera.from_view(v)
    pal = build_palettes(style, v, scene.meta, cam)
    with BrickRenderer(scene.brick, scene.meta, ctx=ctx) as r:
        image = r.render(pal, cam)
    _, ref = draw("reference", scene, style)
    depth = image.depth_full()
    assert depth is not None and np.isfinite(depth).all()
    # (the shader's sample plane in float32: the same plane, to float32's rounding)
    assert np.abs(depth - ref).max() <= 1e-6
    rgba = image.to_full()
    out = apply_halo(rgba, depth, scene.meta.radius, style.halo)
    ref_rgba, _ = draw("reference", scene, style)
    want = apply_halo(ref_rgba, ref, scene.meta.radius, style.halo)
    assert np.abs(out - want).max() <= 2 / 255
    off = Style.from_dict({**style.to_dict(), "halo": OFF})
    with BrickRenderer(scene.brick, scene.meta, ctx=ctx) as r:
        plain = r.render(build_palettes(off, v, scene.meta, cam), cam)
    assert plain.depth is None and np.array_equal(plain.to_full(), rgba)

"""2-D transfer functions (``transfer.primitives``; docs/contract.md#2-d-transfer-functions).

A solid ball with a smooth shell (uint8, one brick whose texels are its
voxels): index 255 inside, 0 outside, a logistic ramp between, so the
gradient magnitude is high only in the shell. Seen through a thin slab
through its centre, a rectangle at high magnitude shows a ring (the shell)
and nothing inside or outside it; one at low magnitude over the high values
shows the inside disc only. Both classifications, on the numpy reference, the
CPU backend and GL (each within 2/255 of the reference); split == unsplit
(P = 1..4), drafts and jitter; 1-D transfer functions keep their palettes
bit-identical; bad primitives name the field (document, CLI exit 2, host
state kept).
"""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from cluster.cli import main
from cluster.compositing import composite_serial, visibility_order
from cluster.host.state import State, StateError
from cluster.node.core.occupancy import visible_indices
from cluster.node.cpu import CpuBrickRenderer
from cluster.protocol.quality import Quality
from cluster.reference import render_brick
from cluster.style import Camera, Style, StyleError, View, build_palettes
from cluster.style.sampling import frame_inputs
from cluster.style.transfer2d import MAG_ENTRIES, check_volume, evaluate, mag_entry
from testkit.scenes import kd_split, soft_ball

pytestmark = pytest.mark.timeout(240)

OFF = {"enabled": False}
N = 32
RADIUS = 10.0
SIZE = 48
SLAB = 0.03  # half thickness of the slab (world; a voxel is 1 / N)
VIEW = {
    "size": [SIZE, SIZE],
    "ortho_height": 0.9,
    "clip": [[0, 0, 1, SLAB], [0, 0, -1, SLAB]],
}
SHELL = {"shape": "rectangle", "value": [20, 240], "gradient": [0.5, 1], "color": [1, 0.2, 0.1]}
INSIDE = {"shape": "rectangle", "value": [200, 255], "gradient": [0, 0.1], "color": [0.1, 0.3, 1]}
TOL = 2 / 255


@pytest.fixture(scope="module")
def ball():
    return soft_ball(N, RADIUS)


def style_of(classification, *primitives, **doc):
    rs = {"silhouette": OFF, "specular": OFF, "gradient": OFF, "position": OFF, "tone": OFF}
    rs["transfer"] = {"space": "index", "primitives": list(primitives)}
    base = {"classification": classification, "depth_cue": OFF, "sampling": 0.5}
    return Style.from_dict({**base, **doc, "sets": [rs]})


def inputs(scene, style, view=VIEW):
    v = View.from_dict(view)
    cam = Camera.from_view(v)
    return build_palettes(style, v, scene.meta, cam), cam


def reference(scene, pal, cam, seed=0):
    return np.asarray(render_brick(scene.brick, scene.meta, pal, cam, seed=seed).to_full())


def radius_of_pixels(cam):
    """Each pixel's distance from the ball's centre on screen, in voxels."""
    origins, _ = cam.rays()
    sx = (origins @ cam.right).reshape(cam.height, cam.width)
    sy = (origins @ cam.up).reshape(cam.height, cam.width)
    return np.hypot(sx, sy) * N


@pytest.mark.parametrize("classification", ["corners", "interpolated"])
def test_high_magnitude_shows_the_shell_low_the_inside(backend, ball, classification):
    pal, cam = inputs(ball, style_of(classification, SHELL))
    rho = radius_of_pixels(cam)
    ring = np.asarray(backend(ball.brick, ball.meta, pal, cam), np.float64)
    assert (ring[np.abs(rho - RADIUS) < 1.0, 3] > 0.5).all()  # the shell
    assert ring[rho < RADIUS - 5, 3].max() < 0.01  # nothing inside
    assert ring[rho > RADIUS + 5, 3].max() < 0.01  # nor outside
    rgb = ring[..., :3] / np.maximum(ring[..., 3:], 1e-9)
    assert np.abs(rgb[np.abs(rho - RADIUS) < 1.0] - SHELL["color"]).max() <= TOL

    pal, cam = inputs(ball, style_of(classification, INSIDE))
    disc = np.asarray(backend(ball.brick, ball.meta, pal, cam), np.float64)
    assert (disc[rho < RADIUS - 7, 3] > 0.5).all()  # the inside
    assert disc[rho > RADIUS - 2, 3].max() < 0.01  # not the shell, nor the outside


@pytest.mark.parametrize("classification", ["corners", "interpolated"])
def test_backends_match_the_reference(backend, ball, classification):
    # overlapping primitives, a triangle among them, partial opacities
    tri = {"shape": "triangle", "vertices": [[60, 0.2], [255, 0.0], [200, 0.9]], "opacity": 0.3}
    soft = {**SHELL, "opacity": 0.15}
    pal, cam = inputs(ball, style_of(classification, soft, tri, {**INSIDE, "opacity": 0.6}))
    got = np.asarray(backend(ball.brick, ball.meta, pal, cam), np.float64)
    want = reference(ball, pal, cam)
    assert want[..., 3].max() > 0.3
    assert np.abs(got - want).max() <= TOL


def cpu(brick, meta, pal, cam, seed=0):
    with CpuBrickRenderer(brick, meta) as r:
        return r.render(pal, cam, seed=seed)


@pytest.mark.parametrize("classification", ["corners", "interpolated"])
def test_split_equals_unsplit(ball, classification):
    soft = [{**SHELL, "opacity": 0.1}, {**INSIDE, "opacity": 0.05}]
    view = {"size": [37, 39], "ortho_height": 0.9, "eye": [-1.5, 0.7, 2.0]}
    pal, cam = inputs(ball, style_of(classification, *soft), view)
    want = cpu(ball.brick, ball.meta, pal, cam, seed=3).to_full()
    assert want[..., 3].max() > 0.2
    for workers in range(1, 5):
        bricks, tree = kd_split(ball.brick, workers)
        parts = [cpu(b, ball.meta, pal, cam, seed=3) for b in bricks]
        got = composite_serial(parts, visibility_order(tree, cam)).to_full()
        assert np.abs(got - want).max() <= 1e-4, f"{workers} bricks"


@pytest.mark.parametrize("classification", ["corners", "interpolated"])
def test_drafts_and_jitter(ball, classification):
    style = style_of(classification, SHELL, INSIDE)
    q = Quality(kind="draft", ratio=0.5, spacing=2.0, seed=2)
    pal, cam = frame_inputs(style, View.from_dict(VIEW), ball.meta, q)
    assert (cam.width, cam.height) == (SIZE // 2, SIZE // 2)
    want = reference(ball, pal, cam, seed=q.seed)
    got = cpu(ball.brick, ball.meta, pal, cam, seed=q.seed).to_full()
    assert np.abs(got - want).max() <= TOL
    rho = radius_of_pixels(cam)
    assert (want[np.abs(rho - RADIUS) < 1.0, 3] > 0.5).all()
    assert (want[rho < RADIUS - 7, 3] > 0.5).all()


def test_table_and_skipping(ball):
    pal, _ = inputs(ball, style_of("corners", SHELL, {**INSIDE, "opacity": 0.5}))
    assert pal.tf2d is not None and pal.tf2d.shape == (1, 256, MAG_ENTRIES, 4)
    g = np.arange(MAG_ENTRIES) / (MAG_ENTRIES - 1)
    # index 220 lies in both rectangles' value ranges; rows by magnitude
    assert np.allclose(pal.tf2d[0, 220, g >= 0.5], [1, 0.2, 0.1, 1])
    assert np.allclose(pal.tf2d[0, 220, g <= 0.1], [0.1, 0.3, 1, 0.5])
    assert np.all(pal.tf2d[0, 220, (g > 0.1) & (g < 0.5)] == 0)
    assert np.all(pal.tf2d[0, :20, :, 3] == 0)
    # what empty-space skipping reads: the maximum alpha over the magnitudes
    assert np.array_equal(pal.tf[0, :, 3], pal.tf2d[0, :, :, 3].max(axis=1))
    assert np.array_equal(visible_indices(pal), np.arange(256) >= 20)
    assert list(mag_entry([0, 2, 3, 128, 255])) == [0, 0, 1, 32, 63]


def test_compositing_of_overlaps():
    red = {"shape": "rectangle", "value": [0, 10], "gradient": [0, 1], "color": [1, 0, 0]}
    blue = {**red, "value": [5, 10], "color": [0, 0, 1]}
    st = style_of("corners", {**red, "opacity": 0.5}, {**blue, "opacity": 0.5})
    rgba = evaluate(st.sets[0].transfer.primitives, np.array([2.0, 7.0, 12.0]), np.array([0.5]))
    assert np.allclose(rgba[0, 0], [1, 0, 0, 0.5])
    # blue over red: a = 0.5 + 0.5 * 0.5, colour (0.5 blue + 0.25 red) / 0.75
    assert np.allclose(rgba[1, 0], [1 / 3, 0, 2 / 3, 0.75])
    assert np.all(rgba[2, 0] == 0)
    tri = {"shape": "triangle", "vertices": [[0, 0], [10, 0], [0, 1]]}
    t = evaluate(style_of("corners", tri).sets[0].transfer.primitives, np.array([1.0, 9.0]), [0.5])
    assert t[0, 0, 3] == 1 and t[1, 0, 3] == 0


def test_one_d_sets_are_unchanged(ball):
    plain = {"space": "index", "points": [[0, 1, 1, 1, 0], [255, 1, 0.5, 0.2, 0.8]]}
    for cls in ("corners", "interpolated"):
        base = style_of(cls)
        one = base.patch({"sets": [{"transfer": plain}]})
        again = Style.from_dict(one.to_dict())
        assert again == one and again.sets[0].transfer.primitives == ()
        a, cam = inputs(ball, one)
        b, _ = inputs(ball, Style.from_dict({**one.to_dict()}))
        assert a.tf2d is None and np.array_equal(a.tf, b.tf)
        # a 1-D set beside a 2-D one reads its own TF on every magnitude row
        two = Style.from_dict(
            {
                **one.to_dict(),
                "sets": [*one.to_dict()["sets"], style_of(cls, SHELL).to_dict()["sets"][0]],
            }
        )
        mixed, _ = inputs(ball, two)
        assert np.array_equal(mixed.tf2d[0], np.repeat(a.tf[0][:, None], MAG_ENTRIES, axis=1))
        assert np.array_equal(mixed.tf[0], a.tf[0])


def test_round_trip():
    tri = {"shape": "triangle", "vertices": [[1, 0], [100, 0.5], [3, 1]], "opacity": 0.25}
    s = style_of("interpolated", SHELL, tri)
    assert Style.from_dict(s.to_dict()) == s
    assert s.to_dict()["sets"][0]["transfer"]["primitives"][1]["vertices"][1] == [100.0, 0.5]


P = "sets[0].transfer.primitives"
PR = re.escape(P)
BAD = [
    ({"shape": "circle"}, rf"{PR}\[0\]\.shape"),
    ({"value": [1, 2], "gradient": [0, 1]}, rf"{PR}\[0\]\.shape"),
    ({**SHELL, "value": [30, 30]}, rf"{PR}\[0\]\.value"),
    ({**SHELL, "value": [40, 30]}, rf"{PR}\[0\]\.value"),
    ({**SHELL, "value": [1, 2, 3]}, rf"{PR}\[0\]\.value"),
    ({**SHELL, "gradient": [0.5, 0.5]}, rf"{PR}\[0\]\.gradient"),
    ({**SHELL, "gradient": [0.5, 1.2]}, rf"{PR}\[0\]\.gradient"),
    ({**SHELL, "value": [-1, 30]}, rf"{PR}\[0\]\.value"),
    ({**SHELL, "value": [10, 256]}, rf"{PR}\[0\]\.value"),
    ({**SHELL, "color": [1, 2, 0]}, rf"{PR}\[0\]\.color"),
    ({**SHELL, "opacity": -0.1}, rf"{PR}\[0\]\.opacity"),
    ({**SHELL, "radius": 3}, rf"{PR}\[0\]\.radius"),
    ({"shape": "triangle", "vertices": [[0, 0], [10, 0.5], [20, 1]]}, rf"{PR}\[0\]\.vertices"),
    ({"shape": "triangle", "vertices": [[0, 0], [10, 0.5]]}, rf"{PR}\[0\]\.vertices"),
    ({"shape": "triangle", "vertices": [[0, 0], [10, 0.5], [20, 1.5]]}, rf"{PR}\[0\]\.vertices"),
    ({"shape": "triangle", "vertices": [[0, 0], [10, 0.5], [300, 1]]}, rf"{PR}\[0\]\.vertices"),
]


@pytest.mark.parametrize(("primitive", "field"), BAD)
def test_bad_primitives_name_the_field(primitive, field):
    with pytest.raises(StyleError, match=field):
        style_of("corners", primitive)


def test_too_many_primitives():
    with pytest.raises(StyleError, match=rf"{PR} must have at most 16"):
        style_of("corners", *[SHELL] * 17)


def test_value_space_range_is_the_volumes(ball):
    lo, hi = float(ball.meta.levels[0]), float(ball.meta.levels[-1])
    ok = {"shape": "rectangle", "value": [lo, hi], "gradient": [0, 1]}
    doc = {"sets": [{"transfer": {"space": "value", "primitives": [ok]}}]}
    check_volume(Style.from_dict(doc), ball.meta)
    for prim, field in (
        ({**ok, "value": [lo - 1, hi]}, "value"),
        ({"shape": "triangle", "vertices": [[lo, 0], [hi + 1, 0], [lo, 1]]}, "vertices"),
    ):
        doc = {"sets": [{"transfer": {"space": "value", "primitives": [ok, prim]}}]}
        with pytest.raises(StyleError, match=rf"{PR}\[1\]\.{field}"):
            check_volume(Style.from_dict(doc), ball.meta)


def test_out_of_range_exits_2_on_the_cli(tmp_path, capsys):
    far = {"shape": "rectangle", "value": [-1e6, 0], "gradient": [0, 1]}
    bad = {"sets": [{"transfer": {"space": "value", "primitives": [far]}}]}
    for doc, field in (
        (bad, f"{P}[0].value"),
        ({"sets": [{"transfer": {"primitives": [{}]}}]}, f"{P}[0].shape"),
    ):
        style = tmp_path / "s.json"
        style.write_text(json.dumps(doc))
        argv = ["render", "builtin:phantom@24", "--brick", "16", "--quiet", "--style", str(style)]
        assert main([*argv, "-o", str(tmp_path / "x.png")]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and field in err, err


def test_host_refuses_bad_primitives_state_kept(ball):
    s = State(Style(), View(), ball.meta)
    good = {"space": "index", "primitives": [SHELL]}
    s.set_style({"sets": [{"transfer": good}]}, patch=True)
    v, sv = s.version, s.style_version
    far = {"shape": "rectangle", "value": [-5, 1], "gradient": [0, 1]}
    for transfer, field in (
        ({"space": "value", "primitives": [far]}, f"{P}[0].value"),
        ({"space": "index", "primitives": [{**SHELL, "gradient": [1, 1]}]}, f"{P}[0].gradient"),
    ):
        with pytest.raises(StateError) as info:
            s.set_style({"sets": [{"transfer": transfer}]}, patch=True)
        assert field in str(info.value)
    assert (s.version, s.style_version) == (v, sv)
    assert s.snapshot().style["sets"][0]["transfer"]["primitives"][0]["value"] == [20.0, 240.0]

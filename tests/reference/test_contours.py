"""Curvature-controlled contours (``silhouette.thickness``; docs/contract.md#curvature-contours).

Signed-distance volumes (values ``R - r``, clamped), prepared with curvatures:
two balls of radii r and 3r and a thin cylinder along y, opaque white from
value 0 up, a black silhouette, seen along -z. The band's thickness is
measured from areas, so single pixels flipped by the codebook's normal error
average out: a disc of ``C`` covered and ``D`` dark pixels has the band
``sqrt(C / pi) - sqrt((C - D) / pi)``; the cylinder half the dark pixels
per row. Contours of T pixels measure T +- 1 on all three; the plain n.v
silhouette measures ``R (1 - sqrt(1 - width^2))``, in proportion to the
radius. Also: the curvature texels of a ball are 1 / r, split == unsplit
(P = 1..4, the bricks prepared apart), thickness off is bit-identical, and
bad values name the field (document, CLI exit 2, host state kept).
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from cluster.cli import main
from cluster.compositing import composite_serial, visibility_order
from cluster.host.state import State, StateError
from cluster.node import BrickRenderer
from cluster.node.cpu import CpuBrickRenderer
from cluster.protocol.quality import Quality
from cluster.reference import render_brick
from cluster.reference.exact import render_exact
from cluster.reference.exact_grid import Sources, input_grid
from cluster.style import Camera, Style, StyleError, View, build_palettes
from cluster.style.sampling import frame_inputs
from cluster.volume import Volume, prepare
from cluster.volume.curvature import decode_table
from testkit.scenes import NATIVE

pytestmark = pytest.mark.timeout(300)

N = 36
SIZE = 96  # pixels: one pixel is N / SIZE = 0.375 voxels
CLAMP = 3.0
PX = SIZE / N  # pixels per voxel
OFF = {"enabled": False}
WHITE = [[-3, 1, 1, 1, 0], [-0.05, 1, 1, 1, 0], [0.05, 1, 1, 1, 1], [3, 1, 1, 1, 1]]
WIDTH = 0.8  # the plain silhouette's
T = 3.0
#: (kind, radius in voxels): balls of r and 3r, and a thin cylinder.
SHAPES = {"ball_r": ("ball", 3.75), "ball_3r": ("ball", 11.25), "cylinder": ("cylinder", 4.5)}
VIEW = View.from_dict({"size": [SIZE, SIZE], "ortho_height": 1.0})


def distance_volume(kind: str, radius: float, n: int = N) -> Volume:
    c = (n - 1) / 2
    z, y, x = np.meshgrid(*(np.arange(n) - c,) * 3, indexing="ij")
    r = np.sqrt(x * x + z * z) if kind == "cylinder" else np.sqrt(x * x + y * y + z * z)
    data = np.clip(radius - r, -CLAMP, CLAMP).astype(np.float32)
    return Volume(data, (1.0, 1.0, 1.0), kind, "test")


def style_of(classification: str, **silhouette) -> Style:
    rs = {
        "transfer": {"space": "value", "points": WHITE},
        "tone": OFF,
        "specular": OFF,
        "gradient": OFF,
        "position": OFF,
        "silhouette": {"fade": 0.0, "width": WIDTH, **silhouette},
    }
    doc = {"classification": classification, "depth_cue": OFF, "sampling": 0.5}
    return Style.from_dict({**doc, "sets": [rs]})


@pytest.fixture(scope="module")
def shapes():
    out = {}
    for name, (kind, radius) in SHAPES.items():
        prep = prepare(distance_volume(kind, radius), 1, N + 2, progress=False, curvature=True)
        out[name] = SimpleNamespace(meta=prep.meta, brick=prep.bricks[0], kind=kind, r=radius)
    return out


def frame(backend: str, shape, style: Style, view: View = VIEW) -> np.ndarray:
    cam = Camera.from_view(view)
    pal = build_palettes(style, view, shape.meta, cam)
    if backend == "reference":
        return render_brick(shape.brick, shape.meta, pal, cam).to_full()
    with CpuBrickRenderer(shape.brick, shape.meta) as r:
        return r.render(pal, cam).to_full()


def band(
    img: np.ndarray, kind: str, size: int = SIZE, dark_below: float = 0.5
) -> tuple[float, float]:
    """(band thickness, radius), in pixels, from the covered and the dark areas."""
    a = img[..., 3]
    lum = (img[..., :3] + (1.0 - a[..., None])).mean(axis=-1)  # over white
    cover = a > 0.5
    dark = cover & (lum < dark_below)
    if kind == "ball":
        c, d = float(cover.sum()), float(dark.sum())
        return float(np.sqrt(c / np.pi) - np.sqrt((c - d) / np.pi)), float(np.sqrt(c / np.pi))
    rows = slice(size // 4, 3 * size // 4)  # away from the volume's faces
    return float(dark[rows].sum(axis=1).mean() / 2), float(cover[rows].sum(axis=1).mean() / 2)


def test_ball_texels_hold_one_over_r(shapes):
    ball = shapes["ball_3r"]
    c = ball.brick.curvature
    assert c is not None and c.shape == ball.brick.scalar.shape + (3,)
    dec = decode_table()
    mid = (N + 2) // 2
    for off in range(-2, 2):  # (the clamp at -3 bends the field beyond)
        i = int(mid + ball.r) + off  # texel i sits at voxel i - 1, i.e. i - 1 - (N - 1) / 2
        r = i - 1 - (N - 1) / 2
        k1, k2 = dec[c[mid, mid, i, 0]], dec[c[mid, mid, i, 1]]
        assert k1 == pytest.approx(1 / r, rel=0.06) and k2 == pytest.approx(1 / r, rel=0.06)
    flat = distance_volume("ball", 100.0, 12)  # nothing bends in a clamped region
    prep = prepare(flat, 1, 14, progress=False, curvature=True)
    assert (prep.bricks[0].curvature[..., :2] == 128).all()


@pytest.mark.parametrize("classification", ["interpolated", "corners"])
def test_contours_keep_their_width_where_plain_silhouettes_scale(shapes, classification):
    plain, contour = {}, {}
    for name, shape in shapes.items():
        plain[name], radius = band(frame("cpu", shape, style_of(classification)), shape.kind)
        assert radius == pytest.approx(shape.r * PX, abs=1.5)
        lines = frame("cpu", shape, style_of(classification, thickness=T))
        contour[name], _ = band(lines, shape.kind)
        assert abs(contour[name] - T) <= 1.0, (name, contour[name])
        # the plain n.v silhouette: R (1 - sqrt(1 - w^2)) pixels, in proportion to R
        expect = shape.r * PX * (1 - np.sqrt(1 - WIDTH**2))
        assert plain[name] == pytest.approx(expect, rel=0.3), (name, plain[name])
    ratio = plain["ball_3r"] / plain["ball_r"]
    assert ratio == pytest.approx(3.0, rel=0.15)
    assert contour["ball_3r"] / contour["ball_r"] == pytest.approx(1.0, abs=0.35)


def test_the_exact_reference_draws_them_alike(shapes):
    """Exact values, normals and curvatures at the input's voxels: its surfaces are
    softer (the TF of each voxel's exact value, blended), so its lines are greyer
    and "dark" is below 0.6 here."""
    plain, contour = {}, {}
    for name, shape in shapes.items():
        vol = distance_volume(shape.kind, shape.r)
        grid = input_grid(vol.data, vol.spacing_zyx)
        for out, sil in ((plain, {}), (contour, {"thickness": T})):
            st = style_of("interpolated", **sil)
            img, _ = render_exact(grid, st, VIEW, shape.meta, Sources())
            out[name], _ = band(np.asarray(img), shape.kind, dark_below=0.6)
        assert abs(contour[name] - T) <= 1.0, (name, contour[name])
    assert plain["ball_3r"] / plain["ball_r"] == pytest.approx(3.0, rel=0.15)


SMALL = View.from_dict({"eye": [0.4, 0.3, 3], "size": [48, 48], "ortho_height": 1.0})
_REFERENCE: dict[tuple[str, str], np.ndarray] = {}


def small_reference(shapes, name: str, classification: str) -> np.ndarray:
    """The reference frame of the backend comparisons (once per shape and classification)."""
    key = (name, classification)
    if key not in _REFERENCE:
        st = style_of(classification, thickness=2.0, fade=0.5)
        _REFERENCE[key] = frame("reference", shapes[name], st, SMALL)
        assert (_REFERENCE[key][..., :3] < 0.5).sum() > 20  # some line is drawn
    return _REFERENCE[key]


@pytest.mark.parametrize("classification", ["corners", "interpolated"])
@pytest.mark.parametrize("name", ["ball_3r", "cylinder"])
def test_cpu_matches_the_reference(shapes, name, classification):
    want = small_reference(shapes, name, classification)
    got = frame("cpu", shapes[name], style_of(classification, thickness=2.0, fade=0.5), SMALL)
    assert float(np.abs(got - want).max()) <= 2 / 255


@pytest.mark.parametrize("classification", ["corners", "interpolated"])
def test_gl_matches_the_reference(gl, shapes, classification):
    cam = Camera.from_view(SMALL)
    for name in ("ball_3r", "cylinder"):
        want = small_reference(shapes, name, classification)
        st = style_of(classification, thickness=2.0, fade=0.5)
        pal = build_palettes(st, SMALL, shapes[name].meta, cam)
        with BrickRenderer(shapes[name].brick, shapes[name].meta, ctx=gl) as r:
            got = r.render(pal, cam).to_full()
        assert float(np.abs(got - want).max()) <= 2 / 255, name


def test_a_volume_without_curvatures_is_refused():
    prep = prepare(distance_volume("ball", 5.0, 12), 1, 14, progress=False)
    assert not prep.meta.curvature and prep.bricks[0].curvature is None
    st = style_of("corners", thickness=2.0)
    cam = Camera.from_view(SMALL)
    pal = build_palettes(st, SMALL, prep.meta, cam)
    with CpuBrickRenderer(prep.bricks[0], prep.meta) as r, pytest.raises(ValueError) as info:
        r.render(pal, cam)
    assert "--curvature" in str(info.value)
    state = State(Style(), View(), meta=prep.meta)
    with pytest.raises(StateError) as refused:
        state.set_style(st.to_dict())
    message = str(refused.value)
    assert "sets[0].silhouette.thickness" in message and "prep" in message
    assert "--curvature" in message and state.version == 0


def test_thickness_off_is_bit_identical(shapes):
    ball = shapes["ball_r"]
    view = View.from_dict({"size": [32, 32], "ortho_height": 1.0})
    for classification in ("corners", "interpolated"):
        doc = style_of(classification).to_dict()
        assert doc["sets"][0]["silhouette"]["thickness"] is None
        absent = style_of(classification).to_dict()
        del absent["sets"][0]["silhouette"]["thickness"]
        assert Style.from_dict(absent) == Style.from_dict(doc)
        pal = build_palettes(Style.from_dict(doc), view, ball.meta, Camera.from_view(view))
        assert not pal.sil_thickness.any()
        for backend in ("reference", "cpu"):
            want = frame(backend, ball, style_of(classification), view)
            on = frame(backend, ball, style_of(classification, thickness=2.0), view)
            assert not np.array_equal(on, want)  # (the same volume, lines drawn otherwise)


@pytest.mark.parametrize("classification", ["corners", "interpolated"])
def test_split_equals_unsplit(classification):
    vol = distance_volume("ball", 6.0, 19)
    view = View.from_dict(
        {"eye": [1.1, 0.8, 2.0], "size": [41, 37], "projection": "perspective", "fov_y": 25}
    )
    cam = Camera.from_view(view)
    doc = style_of(classification, thickness=2.0, opacity=0.7).to_dict()
    # soft enough that no ray reaches the opacity where the CPU kernel stops it
    doc["sets"][0]["transfer"]["points"] = [[v, 1, 1, 1, 0.25 * a] for v, *_, a in WHITE]
    st = Style.from_dict(doc)
    whole = None
    for workers in range(1, 5):
        prep = prepare(vol, workers, NATIVE, progress=False, curvature=True)
        pal = build_palettes(st, view, prep.meta, cam)
        order = visibility_order(prep.meta.tree, cam)
        parts = [render_brick(b, prep.meta, pal, cam) for b in prep.bricks]
        got = composite_serial(parts, order).to_full()
        cpu_parts = []
        for b in prep.bricks:
            with CpuBrickRenderer(b, prep.meta) as r:
                cpu_parts.append(r.render(pal, cam))
        got_cpu = composite_serial(cpu_parts, order).to_full()
        if whole is None:
            whole, whole_cpu = got, got_cpu
            assert whole[..., 3].max() > 0.5 and (whole[..., :3] < 0.2).any()
            continue
        assert float(np.abs(got - whole).max()) <= 1e-4, workers
        assert float(np.abs(got_cpu - whole_cpu).max()) <= 1e-4, workers


BAD = [(-1.0, "must be in (0, 64], got -1"), (0, "must be in (0, 64], got 0"), ("2", "number")]


@pytest.mark.parametrize("value, message", BAD)
def test_bad_thickness_names_the_field(value, message):
    doc = style_of("corners").to_dict()
    doc["sets"][0]["silhouette"]["thickness"] = value
    with pytest.raises(StyleError, match=r"sets\[0\]\.silhouette\.thickness") as info:
        Style.from_dict(doc)
    assert message in str(info.value)


def test_prep_with_curvatures_then_render_draws_contours(tmp_path, capsys):
    style = tmp_path / "s.json"
    style.write_text('{"sets": [{"silhouette": {"thickness": 2}}]}')
    common = ["--workers", "1", "--brick", "16", "--quiet"]
    plain, curved = tmp_path / "plain.h5", tmp_path / "curved.h5"
    assert main(["prep", "builtin:phantom@24", "-o", str(plain), *common]) == 0
    assert main(["prep", "builtin:phantom@24", "-o", str(curved), *common, "--curvature"]) == 0
    render = ["render", "--style", str(style), "--backend", "cpu", "--size", "32x32", "--quiet"]
    assert main([*render[:1], str(curved), "-o", str(tmp_path / "a.png"), *render[1:]]) == 0
    assert (tmp_path / "a.png").is_file()
    capsys.readouterr()
    assert main([*render[:1], str(plain), "-o", str(tmp_path / "b.png"), *render[1:]]) == 2
    err = capsys.readouterr().err.strip()
    assert "sets[0].silhouette.thickness" in err and "--curvature" in err, err
    assert not (tmp_path / "b.png").exists()


def test_bad_thickness_on_the_cli_exits_2(tmp_path, capsys):
    import json

    doc = style_of("corners").to_dict()
    doc["sets"][0]["silhouette"]["thickness"] = -2
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(doc))
    out = tmp_path / "out.png"
    argv = ["render", "builtin:phantom@24", "--brick", "16", "--quiet", "--style", str(path)]
    assert main([*argv, "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "sets[0].silhouette.thickness" in err, err
    assert not out.exists()


def test_bad_thickness_at_the_host_keeps_its_state():
    s = State(Style(), View())
    s.set_style({"sets": [{"silhouette": {"thickness": 2}}]}, patch=True)
    v, sv = s.version, s.style_version
    with pytest.raises(StateError, match=r"sets\[0\]\.silhouette\.thickness"):
        s.set_style({"sets": [{"silhouette": {"thickness": -3}}]}, patch=True)
    assert (s.version, s.style_version) == (v, sv)
    assert s.snapshot().style["sets"][0]["silhouette"]["thickness"] == 2


def test_a_draft_keeps_the_stills_line_width_on_screen(shapes):
    ball = shapes["ball_3r"]
    st = style_of("interpolated", thickness=T)
    still, _ = frame_inputs(st, VIEW, ball.meta, Quality())
    draft, cam = frame_inputs(st, VIEW, ball.meta, Quality(kind="draft", ratio=0.5, spacing=2))
    assert cam.height == SIZE // 2
    assert np.allclose(draft.pixel_world, still.pixel_world)
    with CpuBrickRenderer(ball.brick, ball.meta) as r:
        img = r.render(draft, cam).to_full()
    # T still pixels are T / 2 draft pixels
    assert abs(band(img, "ball", SIZE // 2)[0] - T / 2) <= 1.0

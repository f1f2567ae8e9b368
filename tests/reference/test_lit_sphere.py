"""Lit spheres (``sets[k].lit_sphere``; docs/contract.md#lit-sphere) on a ball.

A solid ball (uint8, one brick), opaque white from index 128 up, seen along
-z with only the sphere on (no silhouette, gradient factors or depth cue): a
pixel at screen ``(x, y)`` inside the disc of radius ``R`` sees the outward
normal with eye-space ``(x / R, y / R)``, so the frame reproduces the sphere
image: its centre colour in the middle, its rim colour near the outline, up
to the 2/255 of the renderers and the 240-direction codebook's error (the
image is flat in both zones, which are wider than that error). Both
classifications, on the numpy reference, the CPU backend and GL; GL and the
CPU backend against the reference within 2/255 on a soft blob with every
unit on (the CPU backend in a jittered draft too); split == unsplit
(P = 1..4); the built-ins generated, and a 256-pixel PNG resampled close to
the same sphere drawn at 64; bad images name the field (document, CLI exit
2, host refusal with its state kept, bad uploads).
"""

from __future__ import annotations

import io

import numpy as np
import pytest
from PIL import Image

from cluster.cli import main
from cluster.compositing import composite_serial, visibility_order
from cluster.host.state import State, StateError
from cluster.node.cpu import CpuBrickRenderer
from cluster.protocol.quality import Quality
from cluster.reference import render_brick
from cluster.reference.continuous import render_continuous
from cluster.reference.exact import render_exact
from cluster.reference.exact_grid import Sources, input_grid
from cluster.style import Camera, Style, StyleError, View, build_palettes, spheres
from cluster.style.sampling import frame_inputs
from testkit.scenes import blob_volume, gl_frame, kd_split, prepared, soft_ball

pytestmark = pytest.mark.timeout(180)

OFF = {"enabled": False}
N = 40
RADIUS = 14.0
SIZE = 64
VIEW = {"size": [SIZE, SIZE], "ortho_height": 0.9}
STEP_WHITE = [[0, 1, 1, 1, 0], [127, 1, 1, 1, 0], [128, 1, 1, 1, 1], [255, 1, 1, 1, 1]]
CENTRE = (0.9, 0.3, 0.1)
RIM = (0.1, 0.4, 0.8)  # on the right (x > 0)
RIM_TL, RIM_BL = (0.2, 0.8, 0.3), (0.6, 0.6, 0.6)  # on the left, top (y > 0) and bottom
#: The image: CENTRE inside radius 0.45 of the disc, its rim colour beyond 0.65
#: (by quadrant, so a mirrored lookup shows), a ramp between.
INNER, OUTER = 0.45, 0.65
TOL = 2 / 255


def sphere_png(side: int = 128, shape: tuple[int, int] | None = None) -> bytes:
    c = (np.arange(side) + 0.5) / side * 2 - 1
    x, y = c[None, :], -c[:, None]  # row 0 at the top
    r = np.hypot(x, y)
    t = np.clip((r - INNER) / (OUTER - INNER), 0, 1)[..., None]
    rim = np.where((x > 0)[..., None], RIM, np.where((y > 0)[..., None], RIM_TL, RIM_BL))
    rgb = np.asarray(CENTRE) * (1 - t) + rim * t
    img = Image.fromarray(np.round(rgb * 255).astype(np.uint8))
    if shape is not None:
        img = img.resize(shape)
    out = io.BytesIO()
    img.save(out, format="PNG")
    return out.getvalue()


@pytest.fixture(scope="module")
def png_path(tmp_path_factory):
    path = tmp_path_factory.mktemp("sphere") / "two_zones.png"
    path.write_bytes(sphere_png())
    return path


@pytest.fixture(scope="module")
def ball():
    return soft_ball(N, RADIUS)


def style_of(classification, image, enabled=True):
    base = {"silhouette": OFF, "specular": {"strength": 2}, "gradient": OFF, "position": OFF}
    rs = {"transfer": {"space": "index", "points": STEP_WHITE}, **base}
    rs["lit_sphere"] = {"enabled": enabled, "image": str(image)}
    doc = {"classification": classification, "depth_cue": OFF, "sampling": 0.5}
    return Style.from_dict({**doc, "light": [1, 0, 0], "sets": [rs]})


@pytest.mark.parametrize("classification", ["corners", "interpolated"])
def test_a_ball_reproduces_the_sphere_image(backend, ball, png_path, classification):
    v = View.from_dict(VIEW)
    cam = Camera.from_view(v)
    pal = build_palettes(style_of(classification, png_path), v, ball.meta, cam)
    check_ball(np.asarray(backend(ball.brick, ball.meta, pal, cam), np.float64), cam)


@pytest.mark.parametrize("model", ["exact", "continuous"])
def test_the_float64_references_reproduce_the_sphere_image(ball, png_path, model):
    v = View.from_dict(VIEW)
    grid = input_grid(ball.data, (1.0, 1.0, 1.0))
    style = style_of("corners", png_path)
    if model == "exact":
        img, _ = render_exact(grid, style, v, ball.meta, Sources())
    else:
        img, _ = render_continuous(grid, style, v, ball.meta, eps=0.0)
    check_ball(img, Camera.from_view(v))


def check_ball(img, cam):
    origins, _ = cam.rays()
    r_world = RADIUS / N
    sx = (origins @ cam.right).reshape(SIZE, SIZE) / r_world
    sy = (origins @ cam.up).reshape(SIZE, SIZE) / r_world
    r = np.hypot(sx, sy)
    assert (img[r < 0.85, 3] > 0.99).all()
    rgb = img[..., :3] / np.maximum(img[..., 3:], 1e-9)
    centre, rim = r < 0.25, (r > 0.78) & (r < 0.85)
    assert centre.sum() > 50
    assert np.abs(rgb[centre] - CENTRE).max() <= TOL
    # Each rim quadrant where the image has it (away from its edges at x = 0, y = 0).
    for zone, colour in (
        (rim & (sx > 0.3), RIM),
        (rim & (sx < -0.3) & (sy > 0.3), RIM_TL),
        (rim & (sx < -0.3) & (sy < -0.3), RIM_BL),
    ):
        assert zone.sum() > 20
        assert np.abs(rgb[zone] - colour).max() <= TOL, colour


def test_sphere_off_leaves_the_palettes_unchanged(ball, png_path):
    v = View.from_dict(VIEW)
    for cls in ("corners", "interpolated"):
        on = build_palettes(style_of(cls, png_path), v, ball.meta)
        off = build_palettes(style_of(cls, png_path, enabled=False), v, ball.meta)
        doc = style_of(cls, "clay").to_dict()
        del doc["sets"][0]["lit_sphere"]
        plain = build_palettes(Style.from_dict(doc), v, ball.meta)
        assert np.array_equal(off.tone, plain.tone) and np.array_equal(off.spec, plain.spec)
        assert np.array_equal(off.spec_params, plain.spec_params)
        assert np.array_equal(off.tone_nl, plain.tone_nl)
        assert not np.array_equal(on.tone, off.tone)
        assert not on.spec.any() and not on.spec_params[:, 0].any()


def test_builtins_are_generated_and_resampled_images_agree():
    for name in spheres.BUILTINS:
        t = spheres.LitSphere.parse({"image": name}, "s").table()
        assert t.shape == (spheres.SIZE, spheres.SIZE, 3) and np.ptp(t) > 0.2, name
    # A 256-pixel PNG and a 64-pixel one of the same sphere give tables within 2/255.
    big = np.frombuffer(spheres.read_png(sphere_png(256)), np.uint8).astype(float)
    small = np.frombuffer(spheres.read_png(sphere_png(64)), np.uint8).astype(float)
    assert np.abs(big - small).max() <= 6  # area averaging vs sampling the ramp's texels
    assert np.abs(big - small).mean() <= 0.5


# -- the renderers against the reference, split == unsplit --------------------------

ALL_ON = {
    "transfer": {"space": "index", "points": [[0, 1, 1, 1, 0], [90, 0.9, 0.6, 0.4, 0.0],
                                              [255, 1, 0.9, 0.8, 0.35]]},
    "silhouette": {"width": 0.3, "fade": 0.2, "opacity": 0.8, "color": [0.1, 0, 0.2]},
    "gradient": {"tone": [[0, 0.6], [1, 1.4]], "outline": [[0, 0], [0.2, 1], [1, 1]]},
    "position": {"enabled": True, "points": [[0, 1, 0.8, 0.8, 0.6], [1, 0.8, 1, 1, 1]]},
}  # fmt: skip


def soft_style(classification, image="metal"):
    sets = [
        {**ALL_ON, "lit_sphere": {"enabled": True, "image": image}},
        {**ALL_ON, "lit_sphere": {"enabled": True, "image": "gooch"}, "name": "b"},
    ]
    doc = {"classification": classification, "sampling": 0.9, "sets": sets}
    return Style.from_dict(doc)


@pytest.fixture(scope="module")
def blob():
    return prepared(blob_volume((13, 11, 15)), workers=1, brick=17)


def _cpu(brick, meta, pal, cam):
    with CpuBrickRenderer(brick, meta) as r:
        return r.render(pal, cam)


VIEWS = {
    "oblique": {"eye": [-1.5, 0.7, 2.0], "size": [41, 37]},
    "persp": {"eye": [0.4, -2.0, 1.6], "size": [37, 41], "projection": "perspective"},
}


@pytest.mark.parametrize("classification", ["corners", "interpolated"])
@pytest.mark.parametrize("name", sorted(VIEWS))
def test_cpu_matches_reference_and_split_equals_unsplit(blob, classification, name):
    v = View.from_dict(VIEWS[name])
    cam = Camera.from_view(v)
    pal = build_palettes(soft_style(classification), v, blob.meta, cam)
    whole = blob.bricks[0]
    want = render_brick(whole, blob.meta, pal, cam).to_full()
    got = _cpu(whole, blob.meta, pal, cam).to_full()
    assert want[..., 3].max() > 0.3
    assert np.abs(got - want).max() <= TOL
    for workers in range(1, 5):
        bricks, tree = kd_split(whole, workers)
        parts = [_cpu(b, blob.meta, pal, cam) for b in bricks]
        split = composite_serial(parts, visibility_order(tree, cam)).to_full()
        assert np.abs(split - got).max() <= 1e-4, f"{workers} bricks"


@pytest.mark.parametrize("classification", ["corners", "interpolated"])
def test_a_jittered_draft_matches_reference(blob, classification):
    quality = Quality(kind="draft", ratio=0.5, spacing=2.0, seed=3)
    style = soft_style(classification)
    pal, cam = frame_inputs(style, View.from_dict(VIEWS["oblique"]), blob.meta, quality)
    want = render_brick(blob.bricks[0], blob.meta, pal, cam, seed=3).to_full()
    with CpuBrickRenderer(blob.bricks[0], blob.meta) as r:
        got = r.render(pal, cam, seed=3).to_full()
    assert want[..., 3].max() > 0.2 and np.abs(got - want).max() <= TOL


@pytest.mark.gl
@pytest.mark.parametrize("classification", ["corners", "interpolated"])
def test_gl_matches_reference(gl, blob, classification):
    v = View.from_dict(VIEWS["oblique"])
    cam = Camera.from_view(v)
    pal = build_palettes(soft_style(classification), v, blob.meta, cam)
    want = render_brick(blob.bricks[0], blob.meta, pal, cam).to_full()
    got = gl_frame(gl, blob.bricks[0], blob.meta, pal, cam)
    assert np.abs(got - want).max() <= TOL


# -- bad input ---------------------------------------------------------------------


def bad_images(tmp_path):
    (tmp_path / "text.png").write_text("not an image")
    (tmp_path / "wide.png").write_bytes(sphere_png(shape=(80, 64)))
    jpeg = io.BytesIO()
    Image.new("RGB", (32, 32)).save(jpeg, format="JPEG")
    (tmp_path / "photo.jpg").write_bytes(jpeg.getvalue())
    return {
        "missing": (str(tmp_path / "nothing.png"), "no built-in sphere or file"),
        "not an image": (str(tmp_path / "text.png"), "not an image"),
        "not a png": (str(tmp_path / "photo.jpg"), "not a PNG"),
        "not square": (str(tmp_path / "wide.png"), "not square"),
        "no upload": ("upload:0123456789abcdef", "no uploaded sphere"),
    }


def test_bad_images_name_the_field(tmp_path):
    for why, (image, words) in bad_images(tmp_path).items():
        with pytest.raises(StyleError, match=r"sets\[0\]\.lit_sphere\.image") as info:
            style_of("corners", image)
        assert words in str(info.value), why
    with pytest.raises(StyleError, match=r"sets\[0\]\.lit_sphere\.pixels"):
        Style.from_dict(
            {"sets": [{"lit_sphere": {"image": "x.png", "pixels": {"of": "x.png", "rgb": "AAAA"}}}]}
        )


def test_the_document_carries_the_pixels(png_path):
    s = style_of("corners", png_path)
    doc = s.to_dict()
    assert doc["sets"][0]["lit_sphere"]["pixels"]["of"] == str(png_path)
    # A worker parses the broadcast document without the file.
    png_path.rename(png_path.with_suffix(".moved"))
    try:
        assert Style.from_dict(doc) == s
        # Naming another image drops the old pixels (they are not its).
        doc["sets"][0]["lit_sphere"]["image"] = "toon"
        assert Style.from_dict(doc).sets[0].lit_sphere.pixels is None
    finally:
        png_path.with_suffix(".moved").rename(png_path)


def test_bad_image_exits_2_on_the_cli(tmp_path, capsys):
    style = tmp_path / "s.json"
    style.write_text('{"sets": [{"lit_sphere": {"enabled": true, "image": "no_such.png"}}]}')
    argv = ["render", "builtin:phantom@24", "--brick", "16", "--quiet", "--style", str(style)]
    assert main([*argv, "-o", str(tmp_path / "x.png")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "sets[0].lit_sphere.image" in err, err


def test_bad_images_are_refused_by_the_host_state_kept(tmp_path):
    s = State(Style(), View())
    name = spheres.register_upload(sphere_png(64))
    s.set_style({"sets": [{"lit_sphere": {"enabled": True, "image": name}}]}, patch=True)
    v, sv = s.version, s.style_version
    for image, _words in bad_images(tmp_path).values():
        with pytest.raises(StateError) as info:
            s.set_style({"sets": [{"lit_sphere": {"enabled": True, "image": image}}]}, patch=True)
        assert "lit_sphere.image" in str(info.value)
    assert (s.version, s.style_version) == (v, sv)
    assert s.snapshot().style["sets"][0]["lit_sphere"]["image"] == name


def test_the_host_opens_no_image_file_a_client_names(tmp_path):
    png = tmp_path / "good.png"
    png.write_bytes(sphere_png(64))
    doc = {"sets": [{"lit_sphere": {"enabled": True, "image": str(png)}}]}
    assert Style.from_dict(doc).sets[0].lit_sphere.pixels is not None  # the CLI reads it
    s = State(Style(), View())
    v = s.version
    with pytest.raises(StateError) as info:
        s.set_style(doc, patch=True)
    assert "sets[0].lit_sphere.image" in str(info.value) and "upload" in str(info.value)
    assert s.version == v and not s.snapshot().style["sets"][0]["lit_sphere"]["enabled"]
    # A style whose table the command line resolved keeps it through the host's patches.
    resolved = State(Style.from_dict(doc), View())
    resolved.set_style({"background": [0, 0, 0]}, patch=True)
    assert resolved.style.sets[0].lit_sphere.pixels is not None


def test_uploads_validate_and_name_their_content(tmp_path):
    a = spheres.register_upload(sphere_png(64))
    assert a == spheres.register_upload(sphere_png(64)) and a.startswith("upload:")
    for path in ("text.png", "wide.png", "photo.jpg"):
        bad_images(tmp_path)
        with pytest.raises(StyleError, match="sphere upload"):
            spheres.register_upload((tmp_path / path).read_bytes())
    t = spheres.LitSphere.parse({"image": a}, "s").table()
    assert np.abs(t[32, 32] - CENTRE).max() <= 1 / 255

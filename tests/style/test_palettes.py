"""Camera and palette building against hand-computed values."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from cluster.style import Camera, Style, View, build_palettes, piecewise
from cluster.style.palettes import piecewise_many

pytestmark = pytest.mark.timeout(30)


def unit(v):
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v)


def make_meta(first_dirs=(), levels=None, seed=0):
    """Stand-in VolumeMeta: any 240 unit vectors, with chosen ones first."""
    rng = np.random.default_rng(seed)
    d = rng.normal(size=(240, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    for i, v in enumerate(first_dirs):
        d[i] = unit(v)
    return SimpleNamespace(
        levels=np.arange(256, dtype=np.float64) if levels is None else levels,
        directions=d,
        dref=1 / 64,
        radius=0.75,
        world_size_xyz=(1.0, 1.0, 1.0),
    )


# ------------------------------------------------------------------- camera


def test_camera_basis_and_view_matrix():
    view = View.from_dict({"eye": [2, 1, 3], "center": [0.1, 0, 0], "up": [0, 1, 0]})
    cam = Camera.from_view(view)
    f = unit(np.subtract(view.center, view.eye))
    assert np.allclose(cam.forward, f)
    basis = np.stack([cam.right, cam.up, cam.forward])
    assert np.allclose(basis @ basis.T, np.eye(3))
    assert np.allclose(np.cross(cam.right, cam.up), -cam.forward)  # right-handed eye space
    assert cam.up @ [0, 1, 0] > 0
    m = cam.view_matrix
    eye_h = np.append(view.eye, 1)
    centre_h = np.append(view.center, 1)
    assert np.allclose(m @ eye_h, [0, 0, 0, 1])
    dist = np.linalg.norm(np.subtract(view.center, view.eye))
    assert np.allclose(m @ centre_h, [0, 0, -dist, 1])


def test_orthographic_pixel_centres_and_rays():
    view = View.from_dict({"size": [4, 2], "ortho_height": 2.0})
    cam = Camera.from_view(view)
    nx, ny = cam.pixel_ndc()
    assert np.allclose(nx[0], [-0.75, -0.25, 0.25, 0.75])
    assert np.allclose(ny[:, 0], [0.5, -0.5])  # row 0 at the top
    o, d = cam.rays()
    assert o.shape == (2, 4, 3) and np.allclose(d, [0, 0, -1])
    # Visible half-width h * W / H / 2 = 2; pixel (0, 0) centre at x = -0.75 * 2.
    assert np.allclose(o[0, 0], [-1.5, 0.5, 3.0])
    assert np.allclose(o[1, 3], [1.5, -0.5, 3.0])


def test_perspective_rays():
    view = View.from_dict({"projection": "perspective", "fov_y": 60, "size": [3, 3]})
    cam = Camera.from_view(view)
    o, d = cam.rays()
    assert np.allclose(o, view.eye)
    assert np.allclose(np.linalg.norm(d, axis=-1), 1)
    assert np.allclose(d[1, 1], [0, 0, -1])
    # Top-middle pixel: ndc y = 2/3, angle atan(2/3 * tan(30 deg)) above the axis.
    angle = np.degrees(np.arctan2(d[0, 1, 1], -d[0, 1, 2]))
    assert angle == pytest.approx(np.degrees(np.arctan(2 / 3 * np.tan(np.radians(30)))))
    assert d[0, 0, 0] < 0 and d[0, 0, 1] > 0  # top-left looks left and up


# ------------------------------------------------------------- piecewise


def test_piecewise_many_matches_np_interp_and_steps():
    rng = np.random.default_rng(1)
    curves = []
    for n in (1, 2, 5, 9):
        xs = np.sort(rng.uniform(-1, 1, n))
        curves.append(tuple((float(x), *map(float, rng.uniform(0, 1, 2))) for x in xs))
    x = np.linspace(-1.5, 1.5, 301)
    got = piecewise_many(curves, x)
    for c, g in zip(curves, got, strict=True):
        a = np.asarray(c)
        for ch in range(2):
            assert np.allclose(g[:, ch], np.interp(x, a[:, 0], a[:, 1 + ch]))
        assert np.allclose(g, piecewise(c, x))
    step = ((0.0, 0.0), (0.5, 0.2), (0.5, 0.9), (1.0, 1.0))
    y = piecewise_many([step], np.array([0.25, 0.4999, 0.5, 0.75, 2.0]))[0, :, 0]
    assert np.allclose(y, [0.1, 0.2, 0.9, 0.95, 1.0], atol=1e-3)


# ---------------------------------------------------------------- palettes

KEYS = [[-1, 0.1, 0.2, 0.3], [0, 0.5, 0.5, 0.5], [1, 0.9, 0.8, 0.7]]


def _tone_by_hand(d):
    k = np.asarray(KEYS, dtype=np.float64)
    return np.array([np.interp(d, k[:, 0], k[:, c]) for c in (1, 2, 3)])


def test_tone_at_known_n_dot_l():
    light_view = [-0.4, 0.5, 1.0]
    view = View.from_dict({"eye": [3, 0, 0], "up": [0, 1, 0]})  # view space != world
    cam = Camera.from_view(view)
    lw = unit(light_view) @ cam.rotation  # view -> world by hand
    perp = unit(np.cross(lw, [0.3, 0.2, 0.9]))
    tilted = unit(0.6 * lw + 0.8 * perp)  # N.L = 0.6
    meta = make_meta([lw, -lw, perp, tilted])
    style = Style.from_dict({"sets": [{"tone": {"keys": KEYS}}]})
    p = build_palettes(style, view, meta)
    assert p.tone.shape == (1, 256, 3) and p.tone.dtype == np.float32
    assert np.allclose(p.tone[0, 0], [0.9, 0.8, 0.7], atol=1e-6)
    assert np.allclose(p.tone[0, 1], [0.1, 0.2, 0.3], atol=1e-6)
    assert np.allclose(p.tone[0, 2], [0.5, 0.5, 0.5], atol=1e-6)
    assert np.allclose(p.tone[0, 3], _tone_by_hand(0.6), atol=1e-6)
    assert np.allclose(p.tone[0, 240:], [0.5, 0.5, 0.5], atol=1e-6)  # Tone(0)
    nl = meta.directions @ lw
    by_hand = np.stack([_tone_by_hand(v) for v in nl])
    assert np.allclose(p.tone[0, :240], by_hand, atol=1e-6)


def _dirs_with_n_dot(vec, values):
    vec = unit(vec)
    w = unit(np.cross(vec, [0.1, 0.7, 0.2]))
    return [s * vec + np.sqrt(1 - s * s) * w for s in values]


def test_silhouette_width_and_fade_ramp():
    s_values = [0.0, 0.1, -0.1, 0.2, 0.3, -0.35, 0.4, 0.5, 1.0]
    meta = make_meta(_dirs_with_n_dot([0, 0, 1], s_values))  # ortho: V = -forward = +z
    style = Style.from_dict({"sets": [{"silhouette": {"width": 0.2, "fade": 0.2, "opacity": 0.8}}]})
    p = build_palettes(style, View(), meta)
    expect = [0.8, 0.8, 0.8, 0.8, 0.4, 0.2, 0.0, 0.0, 0.0]
    assert np.allclose(p.sil[0, : len(expect)], expect, atol=1e-5)
    assert np.all(p.sil[0, 240:] == 0)
    hard = Style.from_dict({"sets": [{"silhouette": {"width": 0.2, "fade": 0.0}}]})
    p = build_palettes(hard, View(), meta)
    assert np.allclose(p.sil[0, :9], [1, 1, 1, 1, 0, 0, 0, 0, 0], atol=1e-5)


def test_specular_formula_and_halfway_vector():
    view = View.from_dict({"projection": "perspective", "eye": [1, 2, 3]})
    v = unit([1, 2, 3])  # perspective: volume centre (origin) toward the eye
    cam = Camera.from_view(view)
    light = unit([-0.4, 0.5, 1.0]) @ cam.rotation
    h = unit(light + v)
    meta = make_meta([h, *_dirs_with_n_dot(h, [0.5, -0.5])])
    style = Style.from_dict(
        {"sets": [{"specular": {"strength": 0.7, "shininess": 3, "color": [1, 0.5, 0.25]}}]}
    )
    p = build_palettes(style, view, meta)
    col = np.array([1, 0.5, 0.25])
    assert np.allclose(p.spec[0, 0], 0.7 * col, atol=1e-6)
    assert np.allclose(p.spec[0, 1], 0.7 * 0.5**3 * col, atol=1e-6)
    assert np.allclose(p.spec[0, 2], 0, atol=1e-7)
    assert np.all(p.spec[0, 240:] == 0)


def test_v_is_from_centre_to_eye_in_perspective_and_minus_forward_in_ortho():
    eye = [1.0, 0.0, 3.0]
    base = {"eye": eye, "center": [1, 0, 0]}
    persp = unit(eye)
    meta = make_meta([persp, [0, 0, 1]])
    style = Style.from_dict({"sets": [{"silhouette": {"width": 0.0, "fade": 0.5}}]})
    p = build_palettes(style, View.from_dict(base), meta)  # ortho: V = +z
    assert p.sil[0, 1] == pytest.approx(0.0)
    assert p.sil[0, 0] == pytest.approx(max(0, 1 - persp @ [0, 0, 1] / 0.5))
    p = build_palettes(style, View.from_dict({**base, "projection": "perspective"}), meta)
    assert p.sil[0, 0] == pytest.approx(0.0)
    assert p.sil[0, 1] == pytest.approx(max(0, 1 - abs(persp[2]) / 0.5), abs=1e-6)


def test_neutral_palettes_when_features_are_disabled():
    off = {"enabled": False}
    style = Style.from_dict(
        {
            "depth_cue": off,
            "sets": [
                {"tone": off, "silhouette": off, "specular": off, "gradient": off, "position": off}
            ],
        }
    )
    p = build_palettes(style, View(), make_meta())
    assert np.all(p.tone == 1) and np.all(p.sil == 0) and np.all(p.spec == 0)
    assert np.all(p.g1 == 1) and np.all(p.g2 == 1) and np.all(p.pos == 1)
    assert np.all(p.depth_near == 1) and np.all(p.depth_far == 1)


def test_gradient_maps_and_depth_colours():
    style = Style.from_dict(
        {"sets": [{"gradient": {"tone": [[0, 0.5], [1, 2]], "outline": [[0.2, 0], [0.4, 1]]}}]}
    )
    p = build_palettes(style, View(), make_meta())
    m = np.arange(256) / 255
    assert np.allclose(p.g1[0], 0.5 + 1.5 * m, atol=1e-6)
    assert np.allclose(p.g2[0], np.clip((m - 0.2) / 0.2, 0, 1), atol=1e-6)
    assert np.allclose(p.depth_near, [1, 0.95, 0.85]) and np.allclose(p.depth_far, [0.55, 0.65, 1])


def test_transfer_function_through_levels_and_index_space():
    levels = np.arange(256, dtype=np.float64) ** 2  # nonlinear reconstruction levels
    meta = make_meta(levels=levels)
    value = {"space": "value", "points": [[0, 1, 0, 0, 0], [65025, 1, 1, 1, 1]]}
    index = {"space": "index", "points": [[0, 1, 0, 0, 0], [255, 1, 1, 1, 1]]}
    p = build_palettes(
        Style.from_dict({"sets": [{"transfer": value}, {"transfer": index}]}), View(), meta
    )
    i = np.arange(256)
    assert p.tf.shape == (2, 256, 4)
    assert np.allclose(p.tf[0, :, 3], levels / 65025, atol=1e-6)
    assert np.allclose(p.tf[1, :, 3], i / 255, atol=1e-6)
    assert np.allclose(p.tf[0, :, 0], 1)


def test_position_axis_view_space_is_rotated_to_world():
    view = View.from_dict({"eye": [3, 0, 0], "up": [0, 1, 0]})  # forward -x, right -z
    sets = [
        {"position": {"enabled": True, "space": "view", "axis": [0, 0, -1]}},
        {"position": {"enabled": True, "space": "view", "axis": [1, 0, 0]}},
        {"position": {"enabled": True, "space": "view", "axis": [0, 1, 0]}},
        {"position": {"enabled": True, "space": "object", "axis": [0, 0, 3]}},
        {"position": {"enabled": True, "points": [[0, 0, 0, 0, 0], [1, 1, 1, 1, 1]]}},
    ]
    p = build_palettes(Style.from_dict({"sets": sets}), view, make_meta())
    assert np.allclose(p.pos_axis, [[-1, 0, 0], [0, 0, -1], [0, 1, 0], [0, 0, 1], [-1, 0, 0]])
    assert np.allclose(p.pos[4, :, 3], np.arange(256) / 255, atol=1e-6)
    assert np.allclose(p.pos[0, 0], [1, 1, 1, 0.2]) and np.allclose(p.pos[0, 255], 1)


def test_disabled_sets_are_omitted_and_scalars():
    style = Style.from_dict(
        {"sampling": 0.5, "sets": [{"name": "a"}, {"name": "b", "enabled": False}, {"name": "c"}]}
    )
    meta = make_meta()
    p = build_palettes(style, View(), meta)
    assert p.count == 2 and p.names == ("a", "c")
    assert p.ds == pytest.approx(0.5 / 64) and p.corr_exponent == pytest.approx(0.5)
    assert p.radius == 0.75 and np.allclose(p.view_dir, [0, 0, -1])
    none = style.patch({"sets": [{"enabled": False}]})
    p = build_palettes(none, View(), meta)
    assert p.count == 1 and np.all(p.tf[..., 3] == 0) and p.names == ()


def test_repeated_builds_are_equal_and_caches_do_not_leak():
    meta = make_meta()
    style = Style()
    a = build_palettes(style, View(), meta)
    b = build_palettes(style, View.from_dict({"eye": [3, 0, 0]}), meta)
    assert np.array_equal(a.tf, b.tf) and not np.array_equal(a.tone, b.tone)
    meta2 = make_meta(levels=np.arange(256.0) * 2)
    c = build_palettes(
        style.patch({"sets": [{"transfer": {"points": [[0, 1, 1, 1, 0], [510, 1, 1, 1, 1]]}}]}),
        View(),
        meta2,
    )
    d = build_palettes(
        style.patch({"sets": [{"transfer": {"points": [[0, 1, 1, 1, 0], [510, 1, 1, 1, 1]]}}]}),
        View(),
        meta,
    )
    assert not np.allclose(c.tf, d.tf)

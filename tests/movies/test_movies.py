"""Movies: keyframe interpolation (camera by slerp about the centre, numbers and
colours linearly) and ``npr-cluster render --orbit/--animation -o out.mp4|webm|gif``
decoded back and compared with the offline render of the same view."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from cluster.cli import main
from cluster.errors import UserError
from cluster.movies import read_movie
from cluster.movies.keyframes import parse_animation, slerp_view, time_keys
from cluster.style import Style, View

VOLUME = ["builtin:phantom@24", "--brick", "26", "--quiet"]
SIZE = (64, 48)
VIDEO_MEAN, VIDEO_MAX = 3.0, 48
"""H.264 / VP9 at CRF 10 / 15 in 4:2:0: chroma is shared by 2x2 pixels, so the
silhouette edges move by tens of levels in single pixels; measured on the
first orbit frame: mean 1.0 / 0.85, max 29 / 31."""
GIF_MEAN, GIF_MAX = 2.0, 24
"""GIF: a 256-colour palette per frame (Pillow); measured mean 0.33, max 10."""


def _angle(a, b) -> float:
    a, b = np.asarray(a, float), np.asarray(b, float)
    return math.acos(np.clip(a @ b / np.linalg.norm(a) / np.linalg.norm(b), -1, 1))


# ------------------------------------------------------------ interpolation (no GL)


def test_slerp_turns_about_the_centre():
    a = {"eye": [0.0, 0.0, 3.0], "center": [0.0, 0.0, 0.0], "up": [0.0, 1.0, 0.0]}
    b = {"eye": [3.0, 0.0, 0.0], "center": [0.0, 0.0, 0.0], "up": [0.0, 1.0, 0.0]}
    for u in (0.0, 0.25, 0.5, 0.75, 1.0):
        v = slerp_view(a, b, u)
        offset = np.asarray(v["eye"]) - np.asarray(v["center"])
        # On the arc (a chord would pass at 3 / sqrt(2) at the middle).
        assert np.linalg.norm(offset) == pytest.approx(3.0)
        assert _angle(offset, a["eye"]) == pytest.approx(u * math.pi / 2, abs=1e-9)
        np.testing.assert_allclose(v["up"], [0, 1, 0], atol=1e-9)
    np.testing.assert_allclose(slerp_view(a, b, 1.0)["eye"], b["eye"], atol=1e-9)


def test_slerp_moves_centre_distance_and_up():
    a = {"eye": [1.0, 0.0, 4.0], "center": [1.0, 0.0, 0.0], "up": [0.0, 1.0, 0.0]}
    b = {"eye": [0.0, 0.0, 2.0], "center": [0.0, 0.0, 0.0], "up": [1.0, 0.0, 0.0]}
    v = slerp_view(a, b, 0.5)
    np.testing.assert_allclose(v["center"], [0.5, 0, 0])
    offset = np.asarray(v["eye"]) - np.asarray(v["center"])
    assert np.linalg.norm(offset) == pytest.approx(3.0)  # distances 4 and 2
    assert _angle(v["up"], [0, 1, 0]) == pytest.approx(math.pi / 4)  # up rolled halfway


def test_keys_patch_and_interpolate_numbers_and_colours():
    base_view = View.from_dict({"size": list(SIZE)})
    doc = [
        {"t": 0, "style": {"background": [0.0, 0.0, 0.0]}},
        {"t": 2, "view": {"ortho_height": 2.0}, "style": {"background": [1.0, 0.5, 0.0]}},
    ]
    anim = parse_animation(doc, base_view, Style())
    view, style = anim.at(1.0)
    assert style["background"] == [0.5, 0.25, 0.0]
    assert view["ortho_height"] == pytest.approx((1.2 + 2.0) / 2)
    assert view["size"] == list(SIZE)
    assert anim.frame_count(4) == 9
    frames = list(anim.frames(4))
    assert frames[-1][1].background == (1.0, 0.5, 0.0)


@pytest.mark.parametrize(
    "doc, needle",
    [
        ([], "non-empty list"),
        ([{"t": 1}, {"t": 0.5}], "key 1: 't' must increase"),
        ([{"t": "0"}], "key 0: 't' must be a number"),
        ([{"t": 0, "view": {"fov": 3}}], "key 0: view"),
        ([{"t": 0, "style": {"sampling": -1}}], "key 0: style"),
        ([{"t": 0, "camera": {}}], "unknown field 'camera'"),
        ([{"t": 0}, {"t": 1, "view": {"size": [8, 8]}}], "one image size"),
    ],
)
def test_bad_animations_name_the_key(doc, needle):
    with pytest.raises(UserError, match=needle):
        parse_animation(doc, View(), Style())


def test_time_keys_interpolate_and_round_to_the_nearest_step():
    doc = [
        {"t": 0, "view": {"eye": [0.0, 0.0, 3.0]}},  # the base step (2)
        {"t": 1, "view": {"time": 4}},
        {"t": 2, "view": {"eye": [3.0, 0.0, 0.0]}},  # keeps key 1's step
        {"t": 3, "view": {"time": 1.0}},  # integer-valued: a step
    ]
    anim = parse_animation(doc, View(), Style(), time=2)
    assert anim.keys_time and [k.step for k in anim.keys] == [2, 4, 4, 1]
    # 2 -> 4 over a second at 4 fps: 2, 2.5, 3, 3.5, 4; halves round up.
    assert anim.steps(4)[:5] == [2, 3, 3, 4, 4]
    assert anim.steps(4)[5:9] == [4, 4, 4, 4]
    # 4 -> 1 backwards: 3.25, 2.5, 1.75, then key 3's 1.
    assert anim.steps(4)[9:] == [3, 3, 2, 1]
    # The step is no camera field: the eye still turns between keys 1 and 2.
    assert anim.at(1.5)[0]["eye"] != anim.at(1.0)[0]["eye"]
    assert "time" not in anim.at(1.5)[0]


def test_without_time_keys_every_frame_shows_the_base_step():
    anim = parse_animation([{"t": 0}, {"t": 1, "view": {"ortho_height": 2.0}}], View(), Style())
    assert not anim.keys_time and anim.steps(2) == [0, 0, 0]
    assert parse_animation([{"t": 0}, {"t": 1}], View(), Style(), time=3).steps(2) == [3, 3, 3]


@pytest.mark.parametrize("value", [-1, 1.5, "2", True, None, math.inf], ids=lambda v: repr(v))
def test_bad_time_keys_name_the_key_and_field(value):
    doc = [{"t": 0}, {"t": 1, "view": {"time": value}}]
    needle = r"key 1: view 'time' must be a step index \(an integer >= 0\)"
    with pytest.raises(UserError, match=needle):
        parse_animation(doc, View(), Style())
    with pytest.raises(UserError, match=needle):
        time_keys(doc)
    assert time_keys([{"t": 0}, {"t": 1, "view": {"time": 3}}]) == {1: 3}


# ------------------------------------------------------------ encoded movies (GL)


def _offline(views_styles):
    from cluster.offline import OfflineRenderer
    from cluster.protocol.pixels import to_rgb8
    from cluster.volume import resolve

    path = resolve(VOLUME[0], 1, 26, progress=False)
    out = []
    with OfflineRenderer(path) as offline:
        for view, style in views_styles:
            image, pal = offline.render(style, view)
            out.append(to_rgb8(image, pal.background))
    return out


def _style():
    from cluster.commands.render import DEFAULT_STYLE
    from cluster.style import load_style
    from cluster.volume import open_prepared, resolve

    with open_prepared(resolve(VOLUME[0], 1, 26, progress=False)) as pf:
        return load_style(DEFAULT_STYLE, pf.meta)


def _check(frame, expected, mean, most):
    diff = np.abs(frame.astype(int) - expected.astype(int))
    assert expected.std() > 5, "the view shows nothing"
    assert diff.mean() <= mean and diff.max() <= most, (diff.mean(), diff.max())


@pytest.mark.gl
@pytest.mark.parametrize("suffix", [".mp4", ".webm", ".gif"])
def test_orbit_movie(tmp_path, npr_cache, suffix):
    out = tmp_path / f"turn{suffix}"
    size = f"{SIZE[0]}x{SIZE[1]}"
    assert main(["render", *VOLUME, "--size", size, "--orbit", "5", "-o", str(out)]) == 0
    frames = read_movie(out)
    assert frames.shape == (5, SIZE[1], SIZE[0], 3)
    view = View.from_dict({"size": list(SIZE)})
    first, second = _offline([(view, _style()), (view.patch({"eye": _turned(view)}), _style())])
    mean, most = (GIF_MEAN, GIF_MAX) if suffix == ".gif" else (VIDEO_MEAN, VIDEO_MAX)
    _check(frames[0], first, mean, most)
    _check(frames[1], second, mean, most)  # frame order kept


def _turned(view):
    from cluster.commands.render import orbit_views

    return list(list(orbit_views(view, 5))[1].eye)


@pytest.mark.gl
def test_animation_movie(tmp_path, npr_cache):
    keys = [
        {"t": 0, "view": {"size": list(SIZE)}, "style": {"background": [1.0, 1.0, 1.0]}},
        {"t": 0.5, "view": {"eye": [3.0, 0.0, 0.0]}, "style": {"background": [0.2, 0.3, 0.4]}},
    ]
    anim = tmp_path / "a.json"
    anim.write_text(json.dumps(keys))
    out = tmp_path / "fly.mp4"
    code = main(["render", *VOLUME, "--animation", str(anim), "--fps", "4", "-o", str(out)])
    assert code == 0
    frames = read_movie(out)
    assert frames.shape == (3, SIZE[1], SIZE[0], 3)  # t = 0, 0.25, 0.5
    base = _style()
    parsed = parse_animation(keys, View(), base)
    expected = _offline(list(parsed.frames(4)))
    for frame, exp in zip(frames, expected, strict=True):
        _check(frame, exp, VIDEO_MEAN, VIDEO_MAX)
    # The last frame shows key 1's background in its corner.
    np.testing.assert_allclose(frames[-1][0, 0], [51, 76, 102], atol=4)


def test_movie_arguments_exit_2(tmp_path, capsys):
    cases = [
        (["-o", str(tmp_path / "x.mp4")], "needs --orbit N or --animation"),
        (["--orbit", "2", "--size", "33x32", "-o", str(tmp_path / "x.mp4")], "even width"),
        (["--orbit", "2", "--fps", "0", "-o", str(tmp_path / "x.gif")], "--fps"),
        (["--orbit", "2", "-o", str(tmp_path / "x.avi")], ".mp4, .webm or .gif"),
        (["--animation", str(tmp_path / "none.json"), "-o", str(tmp_path / "x.gif")], "not found"),
    ]
    for extra, needle in cases:
        assert main(["render", *VOLUME, *extra]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and needle in err, err

"""Style/view documents: defaults, validation messages, merge patch, JSON round trip."""

from __future__ import annotations

import json
import math

import pytest

from cluster.errors import UserError
from cluster.style import Style, StyleError, View, ViewError, merge_patch
from cluster.style.document import DEFAULT_PASSES, MAX_PASSES
from cluster.style.presets import load_style, load_view

pytestmark = pytest.mark.timeout(30)


def test_defaults_match_spec():
    s = Style()
    assert s.background == (1.0, 1.0, 1.0)
    assert s.light == (-0.4, 0.5, 1.0)
    assert s.sampling == 1.0
    assert s.passes == DEFAULT_PASSES
    assert s.depth_cue.enabled and s.depth_cue.near == (1.0, 0.95, 0.85)
    assert s.depth_cue.far == (0.55, 0.65, 1.0)
    assert len(s.sets) == 1
    rs = s.sets[0]
    assert rs.enabled and rs.transfer.space == "index"
    assert rs.tone.keys == ((-1.0, 0.25, 0.3, 0.6), (1.0, 1.0, 0.85, 0.5))
    assert (rs.silhouette.width, rs.silhouette.fade, rs.silhouette.opacity) == (0.2, 0.2, 1.0)
    assert rs.silhouette.color == (0.0, 0.0, 0.0)
    assert (rs.specular.strength, rs.specular.shininess) == (0.4, 24.0)
    assert rs.gradient.tone == ((0.0, 1.0), (1.0, 1.0))
    assert rs.gradient.outline == ((0.0, 0.0), (0.15, 1.0), (1.0, 1.0))
    assert not rs.position.enabled and rs.position.space == "view"
    assert rs.position.axis == (0.0, 0.0, -1.0)
    assert Style.from_dict({}) == s
    v = View()
    assert (v.eye, v.center, v.up) == ((0, 0, 3), (0, 0, 0), (0, 1, 0))
    assert v.projection == "orthographic" and v.ortho_height == 1.2 and v.fov_y == 30
    assert v.size == (512, 512) and v.clip == ()
    assert View.from_dict({}) == v


def test_every_error_is_a_user_error():
    assert issubclass(StyleError, UserError) and issubclass(ViewError, UserError)


def _set(**kw):
    return {"sets": [kw]}


STYLE_BAD = [
    (_set(silhouette={"width": 1.7}), "sets[0].silhouette.width must be in [0, 1], got 1.7"),
    ({"colour": [1, 1, 1]}, "unknown field colour"),
    (_set(tone={"enabeld": True}), "unknown field sets[0].tone.enabeld"),
    ({"sampling": True}, "sampling must be a number, got true"),
    ({"sampling": "1"}, "sampling must be a number, got '1'"),
    ({"sampling": math.nan}, "sampling must be a finite number, got nan"),
    ({"sampling": math.inf}, "sampling must be a finite number, got inf"),
    ({"sampling": 0.0}, "sampling must be in [0.1, 8], got 0.0"),
    ({"passes": 0}, "passes must be in [1, 64], got 0"),
    ({"passes": 65}, "passes must be in [1, 64], got 65"),
    ({"passes": 2.5}, "passes must be an integer, got 2.5"),
    ({"passes": True}, "passes must be an integer, got true"),
    ({"passes": "4"}, "passes must be an integer, got '4'"),
    ({"background": [1, 1]}, "background must have 3 items, got 2"),
    ({"background": [1, 1, 2]}, "background[2] must be in [0, 1], got 2"),
    ({"light": [0, 0, 0]}, "light must not be the zero vector"),
    ({"sets": []}, "sets must not be empty"),
    ({"sets": [{}] * 9}, "sets must have at most 8 items, got 9"),
    ({"sets": {}}, "sets must be an array"),
    (_set(enabled=1), "sets[0].enabled must be true or false, got 1"),
    (_set(name=3), "sets[0].name must be a string"),
    (_set(transfer={"space": "value"}), "sets[0].transfer.points is required"),
    (_set(transfer={"space": "log", "points": [[0, 0, 0, 0, 0]]}), "sets[0].transfer.space"),
    (_set(transfer={"points": []}), "sets[0].transfer.points must not be empty"),
    (
        _set(transfer={"points": [[5, 0, 0, 0, 0], [1, 0, 0, 0, 0]]}),
        "sets[0].transfer.points must be sorted",
    ),
    (_set(transfer={"points": [[5, 0, 0, 0]]}), "sets[0].transfer.points[0] must have 5 numbers"),
    (
        _set(transfer={"space": "index", "points": [[300, 0, 0, 0, 0]]}),
        "sets[0].transfer.points[0][0] must be in [0, 255], got 300",
    ),
    (_set(transfer={"points": [[0, 0, 0, 0, 1.5]]}), "sets[0].transfer.points[0][4]"),
    (_set(transfer={"points": [5]}), "sets[0].transfer.points[0] must be an array"),
    (_set(tone={"keys": [[-2, 0, 0, 0]]}), "sets[0].tone.keys[0][0] must be in [-1, 1], got -2"),
    (_set(tone={"keys": [[0, 0, 0]]}), "sets[0].tone.keys[0] must have 4 numbers"),
    (_set(specular={"shininess": 0}), "sets[0].specular.shininess must be in [1, 512], got 0"),
    (_set(specular={"strength": -1}), "sets[0].specular.strength"),
    (_set(gradient={"outline": [[0, 0], [2, 1]]}), "sets[0].gradient.outline[1][0]"),
    (_set(gradient={"tone": [[0.5, 1], [0.2, 1]]}), "sets[0].gradient.tone must be sorted"),
    (_set(position={"space": "screen"}), "sets[0].position.space must be 'view' or 'object'"),
    (_set(position={"axis": [0, 0, 0]}), "sets[0].position.axis must not be the zero vector"),
    (_set(position={"axis": [0, 1]}), "sets[0].position.axis must have 3 items"),
    (_set(position={"points": [[1.5, 1, 1, 1, 1]]}), "sets[0].position.points[0][0]"),
    ({"depth_cue": {"near": [0, 0, -0.1]}}, "depth_cue.near[2] must be in [0, 1]"),
    ({"depth_cue": []}, "depth_cue must be an object"),
    ([], "document must be an object"),
]


@pytest.mark.parametrize(("doc", "message"), STYLE_BAD)
def test_style_rejections_name_the_field(doc, message):
    with pytest.raises(StyleError) as info:
        Style.from_dict(doc)
    assert message in str(info.value)


VIEW_BAD = [
    ({"eye": [0, 0, 0]}, "eye must differ from center"),
    ({"up": [0, 0, 1]}, "up must not be parallel to the view direction"),
    ({"up": [0, 0, 0]}, "up must not be the zero vector"),
    ({"size": [0, 10]}, "size[0] must be in [1, 4096], got 0"),
    ({"size": [10, -5]}, "size[1] must be in [1, 4096], got -5"),
    ({"size": [5000, 10]}, "size[0] must be in [1, 4096], got 5000"),
    ({"size": [10.5, 10]}, "size[0] must be an integer, got 10.5"),
    ({"size": [True, 10]}, "size[0] must be an integer, got true"),
    ({"size": [10]}, "size must have 2 items, got 1"),
    ({"projection": "fisheye"}, "projection must be 'orthographic' or 'perspective'"),
    ({"fov_y": 0}, "fov_y must be in [1, 170], got 0"),
    ({"ortho_height": 0}, "ortho_height must be in (0, 100], got 0"),
    ({"eye": [0, 0, math.nan]}, "eye[2] must be a finite number"),
    ({"center": [0, 0, "x"]}, "center[2] must be a number"),
    ({"zoom": 2}, "unknown field zoom"),
    ({"clip": [[0, 0, 0, 0.1]]}, "clip[0] normal must be non-zero"),
    ({"clip": [[1, 0, 0, 0], [0, 0, 0, 1]]}, "clip[1] normal must be non-zero"),
    ({"clip": [[1, 0, 0]]}, "clip[0] must have 4 items, got 3"),
    ({"clip": [[1, 0, 0, 0, 0]]}, "clip[0] must have 4 items, got 5"),
    ({"clip": [[1, 0, "x", 0]]}, "clip[0][2] must be a number"),
    ({"clip": [[1, 0, 0, math.nan]]}, "clip[0][3] must be a finite number"),
    ({"clip": [[1, True, 0, 0]]}, "clip[0][1] must be a number"),
    ({"clip": [[1, 0, 0, 1e9]]}, "clip[0][3] must be in"),
    ({"clip": [[1, 0, 0, 0]] * 7}, "clip must have at most 6 items, got 7"),
    ({"clip": {"n": [1, 0, 0]}}, "clip must be an array"),
    ({"clip": [7]}, "clip[0] must be an array"),
]


@pytest.mark.parametrize(("doc", "message"), VIEW_BAD)
def test_view_rejections_name_the_field(doc, message):
    with pytest.raises(ViewError) as info:
        View.from_dict(doc)
    assert message in str(info.value)


def test_size_accepts_integral_floats():
    assert View.from_dict({"size": [64.0, 32]}).size == (64, 32)


def test_transfer_space_rules():
    # Points without space are data values; no points means the index-space default.
    s = Style.from_dict(_set(transfer={"points": [[1000, 1, 1, 1, 0.5]]}))
    assert s.sets[0].transfer.space == "value"
    s = Style.from_dict(_set(transfer={"space": "index"}))
    assert s.sets[0].transfer == Style().sets[0].transfer
    # Equal abscissae make a step and are accepted.
    Style.from_dict(_set(transfer={"points": [[1, 0, 0, 0, 0], [1, 1, 1, 1, 1]]}))


def test_names_default_by_index_and_axis_is_normalised():
    s = Style.from_dict({"sets": [{}, {"name": "bone", "position": {"axis": [0, 2, 0]}}]})
    assert [x.name for x in s.sets] == ["set1", "bone"]
    assert s.sets[1].position.axis == (0.0, 1.0, 0.0)


# RFC 7386 Appendix A, every example.
RFC_EXAMPLES = [
    ({"a": "b"}, {"a": "c"}, {"a": "c"}),
    ({"a": "b"}, {"b": "c"}, {"a": "b", "b": "c"}),
    ({"a": "b"}, {"a": None}, {}),
    ({"a": "b", "b": "c"}, {"a": None}, {"b": "c"}),
    ({"a": ["b"]}, {"a": "c"}, {"a": "c"}),
    ({"a": "c"}, {"a": ["b"]}, {"a": ["b"]}),
    ({"a": {"b": "c"}}, {"a": {"b": "d", "c": None}}, {"a": {"b": "d"}}),
    ({"a": [{"b": "c"}]}, {"a": [1]}, {"a": [1]}),
    (["a", "b"], ["c", "d"], ["c", "d"]),
    ({"a": "b"}, ["c"], ["c"]),
    ({"a": "foo"}, None, None),
    ({"a": "foo"}, "bar", "bar"),
    ({"e": None}, {"a": 1}, {"e": None, "a": 1}),
    ([1, 2], {"a": "b", "c": None}, {"a": "b"}),
    ({}, {"a": {"bb": {"ccc": None}}}, {"a": {"bb": {}}}),
]


@pytest.mark.parametrize(("target", "patch", "result"), RFC_EXAMPLES)
def test_merge_patch_rfc7386(target, patch, result):
    before = json.dumps(target)
    assert merge_patch(target, patch) == result
    assert json.dumps(target) == before  # the target is left alone


def test_style_patch_returns_new_validated_object():
    s = Style()
    t = s.patch({"sets": [{"silhouette": {"width": 0.5}}], "depth_cue": {"enabled": False}})
    assert t.sets[0].silhouette.width == 0.5 and not t.depth_cue.enabled
    assert s == Style()  # untouched
    u = t.patch({"depth_cue": {"enabled": None}})  # null resets to the default
    assert u.depth_cue.enabled
    with pytest.raises(StyleError, match=r"sets\[0\]\.silhouette\.width"):
        t.patch({"sets": [{"silhouette": {"width": 1.7}}]})
    assert t.sets[0].silhouette.width == 0.5
    with pytest.raises(StyleError, match="patch must be an object"):
        s.patch([1])


def test_passes_round_trip_and_patch():
    s = Style.from_dict({"passes": 1})
    assert s.passes == 1 and s.to_dict()["passes"] == 1
    assert Style.from_dict(s.to_dict()) == s
    assert s.patch({"passes": MAX_PASSES}).passes == MAX_PASSES
    assert s.patch({"passes": 8.0}).passes == 8  # a JSON integer written as 8.0
    assert s.patch({"passes": None}).passes == DEFAULT_PASSES  # RFC 7386 delete = default
    with pytest.raises(StyleError, match=r"passes must be in \[1, 64\], got 100"):
        s.patch({"passes": 100})
    assert s.passes == 1  # a rejected patch leaves the original alone


def test_clip_planes_parse_round_trip_and_patch():
    planes = [[1, 0, 0, 0.1], [0, -1, 2, -0.25]]
    v = View.from_dict({"clip": planes})
    assert v.clip == ((1.0, 0.0, 0.0, 0.1), (0.0, -1.0, 2.0, -0.25))
    assert v.to_dict()["clip"] == planes
    assert View.from_dict(json.loads(json.dumps(v.to_dict()))) == v
    assert len(View.from_dict({"clip": [[0, 0, 1, 0]] * 6}).clip) == 6
    # A merge patch replaces the list wholesale; [] clips nothing again.
    w = v.patch({"clip": [[0, 0, 1, 0]]})
    assert w.clip == ((0.0, 0.0, 1.0, 0.0),) and w.eye == v.eye
    assert w.patch({"clip": []}).clip == ()
    assert w.patch({"clip": None}).clip == ()  # null deletes the field: the default
    with pytest.raises(ViewError, match=r"clip\[0\] normal must be non-zero"):
        v.patch({"clip": [[0, 0, 0, 1]]})


def test_view_patch():
    v = View().patch({"eye": [3, 0, 0], "size": [64, 32]})
    assert v.eye == (3, 0, 0) and v.size == (64, 32) and v.width == 64 and v.height == 32
    with pytest.raises(ViewError, match="eye must differ from center"):
        v.patch({"eye": [0, 0, 0]})
    with pytest.raises(ViewError, match="up must not be parallel"):
        View().patch({"eye": [0, 5, 0]})


def test_json_round_trip(tmp_path):
    doc = {
        "background": [0, 0, 0],
        "sampling": 0.5,
        "sets": [
            {"name": "skin", "transfer": {"points": [[100, 1, 0.8, 0.6, 0.02]]}},
            {
                "name": "bone",
                "enabled": False,
                "position": {"enabled": True, "space": "object", "axis": [0, 1, 0]},
            },
        ],
    }
    s = Style.from_dict(doc)
    assert Style.from_dict(json.loads(json.dumps(s.to_dict()))) == s
    path = tmp_path / "s.json"
    s.to_json(path)
    assert Style.from_json(path) == s
    v = View.from_dict({"projection": "perspective", "fov_y": 45, "size": [64, 48]})
    v.to_json(tmp_path / "v.json")
    assert View.from_json(tmp_path / "v.json") == v
    assert load_view(tmp_path / "v.json") == v and load_view(None) == View()
    assert load_style(path, None) == s and load_style(None, None) == Style()


def test_json_file_errors(tmp_path):
    with pytest.raises(StyleError, match="not found"):
        Style.from_json(tmp_path / "missing.json")
    bad = tmp_path / "bad.json"
    bad.write_text("{oops")
    with pytest.raises(StyleError, match="not valid JSON"):
        Style.from_json(bad)
    bad.write_text(json.dumps({"sets": [{"silhouette": {"width": 2}}]}))
    with pytest.raises(StyleError, match=r"bad\.json.*sets\[0\]\.silhouette\.width"):
        Style.from_json(bad)
    with pytest.raises(ViewError, match="not found"):
        View.from_json(tmp_path / "missing.json")

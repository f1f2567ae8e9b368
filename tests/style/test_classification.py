"""The style's ``classification`` field end to end (docs/contract.md#classification).

The document validates it (``"corners"`` or ``"interpolated"``; anything else is
a StyleError naming the field), keeps it through ``to_dict``/``from_dict``,
JSON files and merge patches, hands it to the palettes (``Palettes.interpolated``
and the interpolated mode's own inputs), and a bad name is refused at the edges:
``npr-cluster render --style`` exits 2 with one line, the host answers
``bad_style`` and keeps its state.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from cluster.cli import main
from cluster.client import Client, ClientError
from cluster.host.policy import Policy
from cluster.host.state import State
from cluster.protocol import messages as P
from cluster.service.synthetic import SyntheticWorkers, sketch
from cluster.style import Style, StyleError, View, build_palettes
from cluster.style.document import CLASSIFICATIONS, DEFAULT_CLASSIFICATION
from cluster.style.palettes import N_DIRECTIONS, piecewise, tone_nl_x
from testkit.hosting import running_host

pytestmark = pytest.mark.timeout(60)

BAD = [
    ("bilinear", "'bilinear'"),
    ("Corners", "'Corners'"),  # names are case-sensitive
    ("", "''"),
    (1, "1"),
    (0.5, "0.5"),
    (True, "true"),
    (None, None),  # null in a document (not a patch) is a wrong type too
    (["corners"], None),
    ({"mode": "corners"}, None),
]


# ---------------------------------------------------------------- the document


def test_default_and_both_names():
    assert CLASSIFICATIONS == ("corners", "interpolated")
    assert Style().classification == DEFAULT_CLASSIFICATION in CLASSIFICATIONS
    assert Style.from_dict({}).classification == DEFAULT_CLASSIFICATION
    for name in CLASSIFICATIONS:
        assert Style.from_dict({"classification": name}).classification == name


@pytest.mark.parametrize(("value", "shown"), BAD)
def test_anything_else_is_a_style_error_naming_the_field(value, shown):
    with pytest.raises(StyleError) as info:
        Style.from_dict({"classification": value})
    message = str(info.value)
    assert message.startswith("classification must be 'corners' or 'interpolated', got")
    assert "\n" not in message
    if shown is not None:
        assert message.endswith(f"got {shown}"), message


@pytest.mark.parametrize("name", CLASSIFICATIONS)
def test_round_trips_through_dict_json_and_patch(name, tmp_path):
    style = Style.from_dict({"classification": name, "passes": 2})
    assert style.to_dict()["classification"] == name
    assert Style.from_dict(style.to_dict()) == style
    path = tmp_path / "s.json"
    style.to_json(path)
    assert Style.from_json(path) == style
    other = next(n for n in CLASSIFICATIONS if n != name)
    patched = style.patch({"classification": other})
    assert patched.classification == other and patched.passes == 2  # the rest kept
    assert style.patch({"classification": None}).classification == DEFAULT_CLASSIFICATION
    assert style.patch({"sampling": 2.0}).classification == name  # other patches keep it


def test_a_bad_patch_is_refused_and_leaves_the_style():
    style = Style.from_dict({"classification": "interpolated"})
    with pytest.raises(StyleError, match=r"^classification must be .*, got 'nearest'$"):
        style.patch({"classification": "nearest"})
    assert style.classification == "interpolated"


def test_a_bad_name_in_a_json_file_names_the_file_and_the_field(tmp_path):
    path = tmp_path / "bad.json"
    path.write_text('{"classification": 2}')
    with pytest.raises(StyleError, match=r"bad\.json.*classification must be .*, got 2"):
        Style.from_json(path)


# ---------------------------------------------------------------- the palettes


def stand_in_meta(seed=0):
    """Stand-in VolumeMeta: 240 random unit normals, identity levels."""
    d = np.random.default_rng(seed).normal(size=(N_DIRECTIONS, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return SimpleNamespace(
        levels=np.arange(256, dtype=np.float64),
        directions=d,
        dref=1 / 32,
        radius=0.75,
        world_size_xyz=(1.0, 1.0, 1.0),
    )


FEATURES = {
    "tone": {
        "enabled": True,
        "keys": [[-1, 0.1, 0.2, 0.3], [0.2, 0.5, 0.5, 0.5], [1, 1, 0.9, 0.8]],
    },
    "silhouette": {"enabled": True, "width": 0.3, "fade": 0.1, "opacity": 0.7},
    "specular": {"enabled": True, "strength": 0.8, "shininess": 12, "color": [1, 0.5, 0.25]},
}


def test_the_field_reaches_the_palettes():
    meta = stand_in_meta()
    view = View.from_dict({"eye": [1.0, 2.0, 2.5], "size": [8, 8]})
    doc = {
        "light": [0.3, 0.4, 1.0],
        "sets": [FEATURES, {**FEATURES, "silhouette": {"enabled": False}, "specular": {}}],
    }
    corners = build_palettes(Style.from_dict(doc), view, meta)
    interp = build_palettes(Style.from_dict({**doc, "classification": "interpolated"}), view, meta)
    assert corners.interpolated is False and interp.interpolated is True
    # The corners mode's tables do not depend on the field.
    for key in ("tf", "tone", "sil", "spec", "g1", "g2", "pos", "pos_axis", "sil_color"):
        np.testing.assert_array_equal(getattr(corners, key), getattr(interp, key), err_msg=key)
    # The interpolated mode's inputs, against the documents.
    keys = np.asarray(FEATURES["tone"]["keys"])
    want = piecewise(keys, tone_nl_x())
    np.testing.assert_allclose(interp.tone_nl[0], want, atol=1e-6)
    np.testing.assert_allclose(interp.tone_nl[1], want, atol=1e-6)
    np.testing.assert_allclose(interp.sil_params, [[0.3, 0.1, 0.7], [0.2, 0.2, 0.0]], atol=1e-6)
    np.testing.assert_allclose(interp.spec_params, [[0.8, 12], [0.4, 24]], atol=1e-6)
    np.testing.assert_allclose(interp.spec_color[0], [1, 0.5, 0.25])
    light, v, h = interp.lights.astype(np.float64)
    for u in (light, v, h):
        assert np.linalg.norm(u) == pytest.approx(1.0, abs=1e-6)
    np.testing.assert_allclose(h, (light + v) / np.linalg.norm(light + v), atol=1e-6)
    np.testing.assert_allclose(v, -corners.view_dir, atol=1e-6)  # V points to the eye
    np.testing.assert_allclose(interp.normals[:N_DIRECTIONS], meta.directions, atol=1e-6)
    assert not interp.normals[N_DIRECTIONS:].any()  # "no gradient" has no normal


# ---------------------------------------------------------------- the command line


def test_render_cli_refuses_a_bad_name_in_one_line_before_any_work(tmp_path, capsys, monkeypatch):
    cache = tmp_path / "cache"
    cache.mkdir()
    monkeypatch.setenv("NPR_CLUSTER_CACHE", str(cache))
    style = tmp_path / "S.json"
    style.write_text('{"classification": "trilinear", "passes": 1}')
    out = tmp_path / "x.png"
    argv = ["render", "builtin:phantom@16", "--brick", "16", "--size", "16x16", "--quiet"]
    code = main([*argv, "--style", str(style), "-o", str(out)])
    err = capsys.readouterr().err.strip()
    assert code == 2, err
    assert len(err.splitlines()) == 1, err
    assert "classification must be 'corners' or 'interpolated', got 'trilinear'" in err
    assert "S.json" in err
    assert not out.exists() and list(cache.iterdir()) == []  # nothing prepared or written


# ---------------------------------------------------------------- the service


def test_the_host_answers_bad_style_and_keeps_its_state():
    seen = []

    def draw(view, style, command):
        seen.append(style.classification)
        return sketch(view, style, command)

    state = State(Style(passes=1), View.from_dict({"size": [8, 6]}))
    with (
        running_host(SyntheticWorkers(2, draw), state, Policy(0)) as host,
        Client(host.address, timeout=5) as c,
    ):
        before = c.hello()
        for bad in ("bilinear", 3, None, ["interpolated"]):
            with pytest.raises(ClientError) as info:
                c.set_style({"classification": bad})
            assert info.value.code == P.E_BAD_STYLE and info.value.field == "style"
            assert "classification must be 'corners' or 'interpolated'" in str(info.value)
        with pytest.raises(ClientError) as info:
            c.patch_style({"classification": "nearest"})
        assert info.value.code == P.E_BAD_STYLE and "classification" in str(info.value)
        after = c.hello()
        assert after["version"] == before["version"] == 0  # nothing was applied
        assert after["style"] == before["style"]
        assert after["style"]["classification"] == DEFAULT_CLASSIFICATION

        # A good name is applied and reaches the workers with the next frame.
        reply = c.patch_style({"classification": "interpolated"})
        assert reply["version"] == 1 and reply["style"]["classification"] == "interpolated"
        _, header = c.frame("raw")
        assert header["version"] == 1
        command = host.workers.commands[-1]
        assert command["style"]["classification"] == "interpolated"
        assert seen[-1] == "interpolated"

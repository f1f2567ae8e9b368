"""``npr-cluster render --session FILE``: the session's style and view, its volume by
default; a bad or foreign session is one line and exit 2."""

from __future__ import annotations

import json

import numpy as np
import pytest
from PIL import Image

from cluster.cli import main
from cluster.style import Style, View
from cluster.style.session import Session, VolumeId
from cluster.volume import open_prepared, resolve

VOLUME = "builtin:phantom@24"
ARGS = ["--brick", "16", "--backend", "cpu", "--quiet"]


@pytest.fixture(scope="module")
def session_file(tmp_path_factory):
    with open_prepared(resolve(VOLUME, 1, 16, progress=False)) as pf:
        volume = VolumeId.of(pf.meta)
    view = View(eye=(1.0, 1.5, 2.0), size=(40, 30), clip=((1.0, 0.0, 0.0, 0.1),))
    style = Style.from_dict({"passes": 2, "background": [0.1, 0.2, 0.3]})
    path = tmp_path_factory.mktemp("session") / "s.json"
    Session(view, style, volume).to_json(path)
    return path


def test_render_session_equals_render_of_its_style_and_view(session_file, tmp_path):
    doc = json.loads(session_file.read_text())
    (tmp_path / "style.json").write_text(json.dumps(doc["style"]))
    (tmp_path / "view.json").write_text(json.dumps(doc["view"]))
    a, b = tmp_path / "a.png", tmp_path / "b.png"
    assert main(["render", "--session", str(session_file), "-o", str(a), *ARGS]) == 0
    argv = [VOLUME, "--style", str(tmp_path / "style.json"), "--view", str(tmp_path / "view.json")]
    assert main(["render", *argv, "-o", str(b), *ARGS]) == 0
    first, second = np.asarray(Image.open(a)), np.asarray(Image.open(b))
    assert first.shape == (30, 40, 3) and (first == second).all()
    c = tmp_path / "c.png"
    argv = ["render", "--session", str(session_file), "--size", "20x16", "-o", str(c)]
    assert main([*argv, *ARGS]) == 0
    assert np.asarray(Image.open(c)).shape == (16, 20, 3)


@pytest.mark.parametrize(
    ("volume", "doc", "extra", "needle"),
    [
        (None, "{ nope", [], "is not valid JSON"),
        (None, '{"format": "npr-cluster-state", "version": 1}', [], "format must be"),
        (None, '{"format": "npr-cluster-session", "version": 1}', [], "names no volume"),
        (VOLUME, '{"format": "npr-cluster-session", "version": 1, "time": -2}', [], "time must"),
        (VOLUME, "GOOD", ["--style", "preset:tone"], "leave out --style and --view"),
        ("builtin:phantom@32", "GOOD", [], "is for volume 'builtin:phantom@24' (24x24x24)"),
    ],
)
def test_bad_sessions_exit_2_with_one_line(
    session_file, tmp_path, capsys, volume, doc, extra, needle
):
    path = session_file if doc == "GOOD" else tmp_path / "bad.json"
    if doc != "GOOD":
        path.write_text(doc)
    argv = ["render", *([volume] if volume else []), "--session", str(path), *extra]
    code = main([*argv, "-o", str(tmp_path / "x.png"), *ARGS])
    err = capsys.readouterr().err.strip()
    assert code == 2 and needle in err and "\n" not in err, err
    assert not (tmp_path / "x.png").exists()

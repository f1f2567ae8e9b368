"""cluster.style.navigation equals the web page's camera.js (run under node) on
random views and pointer moves, and behaves as its conventions say."""

from __future__ import annotations

import json
import math
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

import cluster
from cluster.style import navigation as nav

JS_DIR = Path(cluster.__file__).parent / "web" / "static" / "js"


def _cases(n=40):
    rng = np.random.default_rng(7)
    cases = []
    for i in range(n):
        eye = rng.normal(size=3) * 2
        center = rng.normal(size=3) * 0.3
        up = rng.normal(size=3)
        view = {
            "eye": [float(v) for v in eye],
            "center": [float(v) for v in center],
            "up": [float(v) for v in up],
            "projection": "perspective" if i % 2 else "orthographic",
            "ortho_height": float(rng.uniform(0.3, 3)),
            "fov_y": float(rng.uniform(10, 60)),
            "size": [64, 48],
        }
        dx, dy = (float(v) for v in rng.normal(size=2) * 30)
        if i == 0:
            dx = dy = 0.0
        cases.append({"view": view, "dx": dx, "dy": dy, "size": float(rng.integers(32, 900))})
    return cases


def _node_results(tmp_path, cases):
    node = shutil.which("node")
    assert node, "node is needed to check the page's camera maths (Debian package nodejs)"
    src = JS_DIR
    for name in ("camera", "util"):
        text = (src / f"{name}.js").read_text().replace('"./util.js"', '"./util.mjs"')
        (tmp_path / f"{name}.mjs").write_text(text)
    (tmp_path / "cases.json").write_text(json.dumps(cases))
    (tmp_path / "run.mjs").write_text(
        'import { orbit, pan, zoom } from "./camera.mjs";\n'
        'import { readFileSync } from "node:fs";\n'
        'const cases = JSON.parse(readFileSync(process.argv[2], "utf8"));\n'
        "const out = cases.map((c) => ({\n"
        "  orbit: orbit(c.view, c.dx, c.dy, c.size),\n"
        "  pan: pan(c.view, c.dx, c.dy, c.size),\n"
        "  zoom: zoom(c.view, c.dy * 10),\n"
        "}));\n"
        "console.log(JSON.stringify(out));\n"
    )
    done = subprocess.run(
        [node, str(tmp_path / "run.mjs"), str(tmp_path / "cases.json")],
        capture_output=True,
        text=True,
        timeout=60,
        check=True,
    )
    return json.loads(done.stdout)


def test_python_equals_camera_js(tmp_path):
    cases = _cases()
    expected = _node_results(tmp_path, cases)
    for c, js in zip(cases, expected, strict=True):
        got = {
            "orbit": nav.orbit(c["view"], c["dx"], c["dy"], c["size"]),
            "pan": nav.pan(c["view"], c["dx"], c["dy"], c["size"]),
            "zoom": nav.zoom(c["view"], c["dy"] * 10),
        }
        for op in ("orbit", "pan", "zoom"):
            for key, value in js[op].items():
                np.testing.assert_allclose(
                    got[op][key] if not isinstance(value, str) else 0,
                    value if not isinstance(value, str) else 0,
                    atol=2e-6,  # both round to 6 decimals; a last-digit tie may differ
                    err_msg=f"{op} {key} of {c}",
                )
                if isinstance(value, str):
                    assert got[op][key] == value


def test_conventions():
    view = {"eye": [0.0, 0.0, 3.0], "center": [0.0, 0.0, 0.0], "up": [0.0, 1.0, 0.0]}
    # Dragging right across the whole image height turns the eye half way round.
    turned = nav.orbit(view, 100, 0, 100)
    np.testing.assert_allclose(turned["eye"], [0, 0, -3], atol=1e-5)
    quarter = nav.orbit(view, 50, 0, 100)
    np.testing.assert_allclose(quarter["eye"], [-3, 0, 0], atol=1e-5)  # eye moves left
    # Pan: the scene follows the pointer (eye and centre move the other way).
    moved = nav.pan({**view, "ortho_height": 2.0}, 10, 0, 100)
    np.testing.assert_allclose(moved["center"], [-0.2, 0, 0])
    np.testing.assert_allclose(moved["eye"], [-0.2, 0, 3])
    # Zoom: a positive wheel delta zooms out; perspective moves the eye, clamped.
    assert nav.zoom(view, 100)["ortho_height"] == pytest.approx(1.2 * math.exp(0.15), abs=1e-6)
    far = nav.zoom({**view, "projection": "perspective"}, 500)
    assert np.linalg.norm(far["eye"]) == pytest.approx(3 * math.exp(0.75), abs=1e-5)
    assert nav.orbit(view, 0, 0, 100) == view

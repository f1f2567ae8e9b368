"""GL renderer against the numpy reference on random styles and views.

The hand-picked cases in test_node_render.py turn every feature on; these
seeded random cases catch what hand-picked ones miss (a random transfer
function once exposed a sample-ownership tolerance that differed between the
two renderers by 4e-2 on a few pixels). 1..8 sets, orthographic and
perspective, random eyes all around the brick.
"""

from __future__ import annotations

import numpy as np
import pytest

from cluster.reference import render_brick
from cluster.style import Camera, Style, View, build_palettes
from testkit.scenes import save_diff

pytestmark = [pytest.mark.gl, pytest.mark.timeout(180)]

TOL = 2.0 / 255.0


def _points(rng, n, width):
    xs = np.sort(rng.choice(256, size=n, replace=False))
    return [[int(x), *np.round(rng.random(width), 3).tolist()] for x in xs]


def random_set(rng) -> dict:
    s = {
        "transfer": {"space": "index", "points": _points(rng, int(rng.integers(2, 6)), 4)},
        "tone": {
            "enabled": bool(rng.random() < 0.7),
            "keys": [[-1, *rng.random(3).round(3).tolist()], [1, *rng.random(3).round(3).tolist()]],
        },
        "silhouette": {
            "enabled": bool(rng.random() < 0.5),
            "width": round(float(rng.uniform(0, 0.5)), 3),
            "fade": round(float(rng.uniform(0, 0.4)), 3),
            "opacity": round(float(rng.uniform(0.3, 1)), 3),
            "color": rng.random(3).round(3).tolist(),
        },
        "specular": {
            "enabled": bool(rng.random() < 0.5),
            "strength": round(float(rng.uniform(0, 1)), 3),
            "shininess": round(float(rng.uniform(2, 40)), 2),
        },
        "position": {
            "enabled": bool(rng.random() < 0.4),
            "space": str(rng.choice(["object", "view"])),
            "axis": rng.normal(size=3).round(3).tolist(),
            "points": [[0, 1, 1, 1, round(float(rng.random()), 3)], [1, 1, 1, 1, 1]],
        },
    }
    if np.linalg.norm(s["position"]["axis"]) < 0.1:
        s["position"]["axis"] = [0, 1, 0]
    return s


def random_case(seed: int) -> tuple[Style, View]:
    rng = np.random.default_rng(seed)
    n_sets = [1, 2, 4, 8][seed % 4]
    st = Style.from_dict(
        {
            "sampling": round(float(rng.uniform(0.5, 1.5)), 3),
            "depth_cue": {"enabled": bool(rng.random() < 0.5)},
            "light": rng.normal(size=3).round(3).tolist(),
            "sets": [random_set(rng) for _ in range(n_sets)],
        }
    )
    direction = rng.normal(size=3)
    direction /= np.linalg.norm(direction)
    doc = {"eye": (direction * rng.uniform(1.8, 3.0)).round(4).tolist(), "size": [32, 28]}
    if seed % 3 == 0:
        doc.update(projection="perspective", fov_y=float(rng.uniform(20, 45)))
    return st, View.from_dict(doc)


@pytest.mark.parametrize("seed", range(24))
def test_random_styles_match_reference(ctx, blob, seed, artifacts):
    from cluster.node import BrickRenderer

    st, vw = random_case(seed)
    cam = Camera.from_view(vw)
    pal = build_palettes(st, vw, blob.meta, cam)
    want = render_brick(blob.bricks[0], blob.meta, pal, cam).to_full()
    with BrickRenderer(blob.bricks[0], blob.meta, ctx) as r:
        got = r.render(pal, cam).to_full()
    err = float(np.abs(got - want).max())
    if err > TOL:
        save_diff(artifacts, f"node_random_{seed}", got, want)
    assert err <= TOL, f"seed {seed} ({len(st.sets)} sets): max abs error {err:.4f}"

"""Drafts and refined stills through the real service (mpiexec, GL workers, P = 2).

- A draft frame (asked for at a level) equals the numpy reference renderer's
  frame at the reduced size, same seed and spacing, within 2/255: the
  quality entry reaches the workers, they render, composite and gather at the
  reduced size, and the host sends that size.
- After a drag (view patches posted without waiting), the last frame a
  subscriber gets is the final refined still of the last view, and it equals
  ``npr-cluster render`` of that view and style (its OfflineRenderer, the
  same Refinement) within 1/255, and the PNG the command writes too.
"""

from __future__ import annotations

import numpy as np
import pytest

from testkit.services import feature_style, render_offline

pytestmark = [pytest.mark.mpi, pytest.mark.gl, pytest.mark.slow, pytest.mark.timeout(300)]

VOLUME = "builtin:phantom@24"
BRICK = 16
WORKERS = 2
SIZE = (48, 40)
VIEW = {"eye": [1.7, 1.2, 2.1], "size": list(SIZE)}


@pytest.fixture(scope="module")
def served(p2_service):
    """The folder's service (conftest.py: this VOLUME, BRICK and WORKERS, --interactive-fps 15)."""
    from cluster.client import Client
    from cluster.volume import resolve

    svc = p2_service
    path = resolve(VOLUME, WORKERS, BRICK, progress=False)
    with Client(svc.address, timeout=60) as client:
        hello = client.hello()
        style = feature_style(hello["volume"]["value_range"])
        style["passes"] = 3
        client.set_style(style)
        yield {"client": client, "path": path, "style": client.hello()["style"], "svc": svc}


def reference_draft(path, view_doc, style_doc, quality):
    """The draft as the numpy reference renders it: every brick, serial composite, RGB8."""
    from cluster.compositing import composite_serial, visibility_order
    from cluster.protocol.pixels import to_rgb8
    from cluster.reference import render_brick
    from cluster.style import Style, View
    from cluster.style.sampling import frame_inputs
    from cluster.volume import open_prepared

    with open_prepared(path) as pf:
        meta = pf.meta
        bricks = [pf.brick(i) for i in range(meta.workers)]
    pal, cam = frame_inputs(Style.from_dict(style_doc), View.from_dict(view_doc), meta, quality)
    images = [render_brick(b, meta, pal, cam, seed=quality.seed) for b in bricks]
    full = composite_serial(images, visibility_order(meta.tree, cam)).to_full()
    return to_rgb8(full, pal.background)


@pytest.mark.parametrize("ratio, spacing", [(0.5, 1.0), (0.5, 2.0), (0.25, 4.0)])
def test_draft_frames_equal_the_reference_at_the_reduced_size(served, ratio, spacing):
    from cluster.protocol import messages as P
    from cluster.protocol.quality import Quality
    from cluster.style.sampling import reduced_size

    client = served["client"]
    reply = client.set_view(VIEW)
    render = {"quality": "draft", "ratio": ratio, "spacing": spacing}
    image, header = client.request(P.FRAME, encoding="raw", render=render)
    r = header["render"]
    assert (r["quality"], r["ratio"], r["spacing"]) == ("draft", ratio, spacing)
    assert r["size"] == list(SIZE) and header["version"] == reply["version"]
    w, h = reduced_size(*SIZE, ratio)
    assert image.shape == (h, w, 3)
    quality = Quality("draft", ratio=ratio, spacing=spacing, seed=r["seed"])
    expected = reference_draft(served["path"], reply["view"], served["style"], quality)
    diff = np.abs(image.astype(int) - expected.astype(int))
    assert expected.std() > 5, "the test view shows nothing"
    assert diff.max() <= 2, f"draft {ratio}/{spacing}: max diff {diff.max()}"


def test_still_after_a_drag_equals_the_offline_render(served, tmp_path):
    import json

    from PIL import Image

    from cluster.cli import main
    from cluster.client import Client
    from cluster.protocol import messages as P

    with Client(served["svc"].address, timeout=60) as sub:
        sub.subscribe("raw")
        sub.next_frame()
        client = served["client"]
        client.set_view(VIEW)
        for i in range(10):  # a drag: patches posted back to back, replies not awaited
            eye = [1.7 - 0.1 * i, 1.2, 2.1 + 0.05 * i]
            client.post(P.SET_VIEW, view={"eye": eye}, patch=True)
        hello = client.hello()  # answered after every patch above (one pipeline)
        final_version, final_view = hello["version"], hello["view"]
        seen = []
        while True:
            image, header = sub.next_frame()
            r = header["render"]
            seen.append((header["version"], 0 if r["quality"] == "draft" else r["pass"]))
            if header["version"] == final_version and r["final"]:
                break
        assert seen == sorted(set(seen)), f"frames out of order: {seen}"
        assert image.shape == (SIZE[1], SIZE[0], 3) and header["render"]["passes"] == 3
        expected = render_offline(served["path"], final_view, served["style"])
        diff = np.abs(image.astype(int) - expected.astype(int))
        assert expected.std() > 5
        assert diff.max() <= 1, f"refined still vs npr-cluster render: max diff {diff.max()}"
        # And the command itself, from the documents the service holds.
        (tmp_path / "v.json").write_text(json.dumps(final_view))
        (tmp_path / "s.json").write_text(json.dumps(served["style"]))
        out = tmp_path / "still.png"
        argv = ["render", str(served["path"]), "--workers", str(WORKERS), "--quiet"]
        argv += ["--style", str(tmp_path / "s.json"), "--view", str(tmp_path / "v.json")]
        assert main([*argv, "-o", str(out)]) == 0
        written = np.asarray(Image.open(out).convert("RGB")).astype(int)
        assert np.abs(image.astype(int) - written).max() <= 1

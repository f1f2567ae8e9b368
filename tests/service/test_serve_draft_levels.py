"""``serve --draft-levels`` on a file prepared with ``prep --levels 2`` (mpiexec, P = 2).

Each draft arrives drawn at the level its sample spacing and pixel size pick
(ratio 1/4, spacing 2: level 1; 1/8 and 4: level 2), equal to the numpy
reference renderer on that
level's bricks at the reduced size within 2/255; a still is level 0's, equal
to ``npr-cluster render`` of the file within 1/255 (the pyramid never reaches
stills or refinement).
"""

from __future__ import annotations

import numpy as np
import pytest

from cluster.cli import main
from cluster.client import Client
from cluster.compositing import composite_serial, visibility_order
from cluster.node.levels import pixel_footprint
from cluster.protocol import messages as P
from cluster.protocol.pixels import to_rgb8
from cluster.protocol.quality import Quality
from cluster.reference import render_brick
from cluster.style import Style, View
from cluster.style.sampling import frame_inputs
from cluster.volume import open_prepared
from cluster.volume.pyramid import draft_level, level_brick, level_meta, texel_size
from testkit.services import feature_style, render_offline, running

pytestmark = [pytest.mark.mpi, pytest.mark.slow, pytest.mark.timeout(300)]

SIZE = (96, 80)
#: A still pixel of 1.2 voxels of the 32^3 phantom (a draft pixel at 1/4: 4.8 of them).
VIEW = {"eye": [1.7, 1.2, 2.1], "size": list(SIZE), "ortho_height": 3.0}


def reference_draft(path, view_doc, style_doc, quality):
    """The draft as the numpy reference renders it on the level the quality picks."""
    with open_prepared(path) as pf:
        meta = pf.meta
        bricks = [pf.brick(i, levels=True) for i in range(meta.workers)]
    pal, cam = frame_inputs(Style.from_dict(style_doc), View.from_dict(view_doc), meta, quality)
    k = draft_level(pal.ds, pixel_footprint(cam), texel_size(meta), meta.pyramid)
    images = [
        render_brick(level_brick(b, k), level_meta(meta, k), pal, cam, seed=quality.seed)
        for b in bricks
    ]
    full = composite_serial(images, visibility_order(meta.tree, cam)).to_full()
    return to_rgb8(full, pal.background), k


def test_drafts_sample_the_levels_and_stills_level_0(tmp_path, npr_cache):
    path = tmp_path / "pyramid.h5"
    argv = ["prep", "builtin:phantom@32", "-o", str(path), "--workers", "2", "--quiet"]
    assert main([*argv, "--brick", "native", "--levels", "2"]) == 0
    extra = ["--draft-levels", "--backend", "cpu", "--interactive-fps", "15"]
    with (
        running(2, str(path), 16, extra=extra) as svc,
        Client(svc.address, timeout=60) as client,
    ):
        hello = client.hello()
        client.set_style(feature_style(hello["volume"]["value_range"]))
        style = client.hello()["style"]
        reply = client.set_view(VIEW)
        for ratio, spacing, level in ((0.25, 2.0, 1), (0.125, 4.0, 2)):
            render = {"quality": "draft", "ratio": ratio, "spacing": spacing}
            image, header = client.request(P.FRAME, encoding="raw", render=render)
            quality = Quality("draft", ratio=ratio, spacing=spacing, seed=header["render"]["seed"])
            expected, k = reference_draft(path, reply["view"], style, quality)
            assert k == level
            assert expected.std() > 5, "the test view shows nothing"
            diff = np.abs(image.astype(int) - expected.astype(int)).max()
            assert diff <= 2, f"draft {ratio}/{spacing} (level {k}): max diff {diff}"
        image, header = client.frame("raw")
        assert header["render"]["quality"] == "still"
        expected = render_offline(str(path), reply["view"], style)
        diff = np.abs(image.astype(int) - expected.astype(int)).max()
        assert diff <= 1, f"still: max diff {diff}"
        assert svc.stop() == 0, svc.output

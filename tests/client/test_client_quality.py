"""Frame quality as the clients read it: the header's render map, scaling a
draft to its true size (the gateway's use of them: tests/web/test_web_unit.py)."""

from __future__ import annotations

import numpy as np
import pytest

from cluster.protocol.quality import StreamFrame, quality_of, scale_to


def header(render=None, width=128, height=96, **extra):
    h = {"type": "frame", "version": 3, "width": width, "height": height, **extra}
    if render is not None:
        h["render"] = render
    return h


DRAFT = {"quality": "draft", "ratio": 0.25, "spacing": 2, "seed": 5, "pass": 1, "passes": 1}
DRAFT["final"] = False
DRAFT["size"] = [512, 384]


def test_draft_header():
    q = quality_of(header(DRAFT))
    assert q.is_draft and not q.is_final
    assert (q.ratio, q.spacing, q.seed) == (0.25, 2.0, 5)
    assert q.true_size == (512, 384) and q.size == (128, 96)
    assert q.label() == "draft 1/4 · s2"


@pytest.mark.parametrize("k, final", [(1, False), (3, False), (4, True)])
def test_still_passes(k, final):
    render = {"quality": "still", "ratio": 1, "spacing": 1, "seed": k, "pass": k, "passes": 4}
    render.update(final=final, size=[128, 96])
    q = quality_of(header(render))
    assert not q.is_draft and q.is_final == final
    assert q.label() == f"still {k}/4" and q.true_size == q.size == (128, 96)


def test_header_without_render_map_is_a_final_still_at_its_size():
    q = quality_of(header(None, width=40, height=30))
    assert q.kind == "still" and q.is_final and q.label() == "still 1/1"
    assert q.true_size == q.size == (40, 30)


def test_junk_in_the_render_map_does_not_raise():
    q = quality_of(header({"quality": 7, "pass": "x", "passes": -3, "size": [1]}))
    assert q.kind == "still" and q.pass_index == q.passes == 1 and q.true_size == (128, 96)


def test_full_scales_a_draft_to_its_true_size():
    # A left-to-right ramp survives bilinear upscaling (monotone along x).
    small = np.zeros((96, 128, 3), np.uint8)
    small[..., 0] = np.linspace(0, 255, 128).astype(np.uint8)[None, :]
    frame = StreamFrame(small, header(DRAFT), quality_of(header(DRAFT)))
    big = frame.full()
    assert big.shape == (384, 512, 3)
    row = big[200, :, 0].astype(int)
    assert np.all(np.diff(row) >= 0) and row[0] <= 2 and row[-1] >= 253
    # Block means of the upscaled image come back to the small one.
    means = big.reshape(96, 4, 128, 4, 3).mean(axis=(1, 3))
    assert np.abs(means - small).max() <= 2
    assert scale_to(small, (128, 96)) is small  # a still is returned as is

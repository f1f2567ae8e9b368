"""Fixtures of the reference tests: the same scene drawn by every renderer."""

from __future__ import annotations

import pytest

from cluster.node.cpu import CpuBrickRenderer
from cluster.reference import render_brick
from testkit.scenes import gl_frame


def _reference(brick, meta, pal, cam):
    return render_brick(brick, meta, pal, cam).to_full()


def _cpu(brick, meta, pal, cam):
    with CpuBrickRenderer(brick, meta) as r:
        return r.render(pal, cam).to_full()


@pytest.fixture(params=["reference", "cpu", pytest.param("gl", marks=pytest.mark.gl)])
def backend(request):
    """``draw(brick, meta, palettes, camera)`` -> full premultiplied RGBA frame."""
    if request.param == "gl":
        ctx = request.getfixturevalue("gl")  # skips (testkit.need) without headless GL
        return lambda brick, meta, pal, cam: gl_frame(ctx, brick, meta, pal, cam)
    return {"reference": _reference, "cpu": _cpu}[request.param]

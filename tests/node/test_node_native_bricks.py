"""Every renderer on native bricks: non-cubic, non-power-of-two, anisotropic spacing.

``prep --brick native`` gives each brick its leaf's voxel extent plus ghosts
(here 15 x 13 x 19 texels z, y, x for one brick, and three different shapes
for three). The numba CPU and the GL renderer must give the numpy reference's
frame on them, with both classifications, and the split bricks must composite
to the unsplit frame as cubic bricks do.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from test_node_cpu import cpu
from test_node_render import ALL, CASES, TOL, one_set, style, view

from cluster.compositing import composite_serial, visibility_order
from cluster.node import BrickRenderer
from cluster.reference import render_brick
from cluster.style import Camera, build_palettes
from testkit.scenes import NATIVE, blob_volume, prepared, save_diff

pytestmark = pytest.mark.timeout(300)

SHAPE = (13, 11, 17)  # (z, y, x)
SPACING = (1.3, 1.0, 0.8)
SPLIT_TOL = 1e-4  # as the cubic split tests: the same texels, coordinates rounded apart
NAMES = ("plain", "perspective_all", "three_sets_all")


@pytest.fixture(scope="module")
def one():
    return prepared(blob_volume(SHAPE, SPACING), workers=1, brick=NATIVE)


@pytest.fixture(scope="module")
def three():
    return prepared(blob_volume(SHAPE, SPACING), workers=3, brick=NATIVE)


def test_the_bricks_are_non_cubic_and_not_powers_of_two(one, three):
    assert one.bricks[0].scalar.shape == (15, 13, 19)
    shapes = {b.scalar.shape for b in three.bricks}
    assert len(shapes) >= 2
    for shape in shapes | {one.bricks[0].scalar.shape}:
        assert len(set(shape)) > 1 and any(n & (n - 1) for n in shape)


def _frames(make, prep, st, vw, i=0):
    brick = prep.bricks[i]
    cam = Camera.from_view(vw)
    pal = build_palettes(st, vw, prep.meta, cam)
    want = render_brick(brick, prep.meta, pal, cam).to_full()
    with make(brick, prep.meta) as r:
        got = r.render(pal, cam).to_full()
    return got, want


def _check(make, prep, st, vw, name, artifacts, i=0):
    got, want = _frames(make, prep, st, vw, i)
    err = float(np.abs(got - want).max())
    if err > TOL:
        save_diff(artifacts, f"native_{name}", got, want)
    assert want[..., 3].max() > 0.2, "the case must show something"
    assert err <= TOL, f"{name}: max abs error {err:.4f} > {TOL:.4f}"


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("interp", [False, True])
def test_cpu_matches_reference_on_native_bricks(one, three, name, interp, artifacts):
    st, vw = CASES[name]
    if interp:
        st = dataclasses.replace(st, classification="interpolated")
    _check(cpu, one, st, vw, f"cpu_{name}_{interp}", artifacts)
    for i in range(3):
        _check(cpu, three, st, vw, f"cpu3_{name}_{interp}_{i}", artifacts, i)


@pytest.mark.gl
@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("interp", [False, True])
def test_gl_matches_reference_on_native_bricks(gl, one, three, name, interp, artifacts):
    st, vw = CASES[name]
    if interp:
        st = dataclasses.replace(st, classification="interpolated")

    def make(brick, meta):
        return BrickRenderer(brick, meta, gl)

    _check(make, one, st, vw, f"gl_{name}_{interp}", artifacts)
    for i in range(3):
        _check(make, three, st, vw, f"gl3_{name}_{interp}_{i}", artifacts, i)


def test_native_split_composites_to_the_unsplit_frame(one, three):
    st = style([one_set(**ALL)], depth=True)
    vw = view(eye=(1.1, 0.8, 2.0), projection="perspective")
    cam = Camera.from_view(vw)
    pal = build_palettes(st, vw, one.meta, cam)
    with cpu(one.bricks[0], one.meta) as r:
        whole = r.render(pal, cam).to_full()
    pal3 = build_palettes(st, vw, three.meta, cam)
    parts = []
    for b in three.bricks:
        with cpu(b, three.meta) as r:
            parts.append(r.render(pal3, cam))
    got = composite_serial(parts, visibility_order(three.meta.tree, cam)).to_full()
    assert whole[..., 3].max() > 0.2
    assert float(np.abs(got - whole).max()) <= SPLIT_TOL

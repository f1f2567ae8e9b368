"""k-d split: bricks tile the volume (voxels and world boxes), tree matches the boxes."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from cluster.errors import UserError
from cluster.volume import World, kd_split
from cluster.volume.kdtree import world_box

SHAPE = (13, 20, 17)  # z, y, x
SPACING = (1.5, 1.0, 1.2)


def _leaves(node, out):
    if "brick" in node:
        out.append(node["brick"])
    else:
        _leaves(node["left"], out)
        _leaves(node["right"], out)
    return out


@pytest.mark.parametrize("workers", range(1, 10))
def test_bricks_tile_voxels_without_gap_or_overlap(workers):
    tree, boxes = kd_split(SHAPE, SPACING, workers)
    assert len(boxes) == workers
    assert sorted(_leaves(tree, [])) == list(range(workers))
    owner = np.full(SHAPE, -1)
    for i, (lo, hi) in enumerate(boxes):
        region = owner[lo[0] : hi[0], lo[1] : hi[1], lo[2] : hi[2]]
        assert region.size > 0
        assert np.all(region == -1), "overlap"
        region[...] = i
    assert np.all(owner >= 0), "gap"


@pytest.mark.parametrize("workers", range(1, 10))
def test_world_boxes_tile_the_world_box(workers):
    world = World(SHAPE, SPACING)
    _, boxes = kd_split(SHAPE, SPACING, workers)
    wboxes = [world_box(world, lo, hi) for lo, hi in boxes]
    vol = sum(float(np.prod(hi - lo)) for lo, hi in wboxes)
    assert vol == pytest.approx(float(np.prod(world.world_size_xyz)))
    half = world.world_size_xyz / 2
    for lo, hi in wboxes:
        assert np.all(lo >= -half - 1e-12) and np.all(hi <= half + 1e-12)
    # Interiors are disjoint: boxes may share faces only.
    for (alo, ahi), (blo, bhi) in itertools.combinations(wboxes, 2):
        overlap = np.minimum(ahi, bhi) - np.maximum(alo, blo)
        assert np.any(overlap <= 1e-12)
    # Random points fall in exactly one box (half-open, upper volume face included).
    pts = np.random.default_rng(workers).uniform(-half, half, size=(2000, 3))
    hits = np.zeros(len(pts), int)
    for lo, hi in wboxes:
        top = np.isclose(hi, half)
        inside = (pts >= lo) & ((pts < hi) | (top & (pts <= hi)))
        hits += inside.all(axis=1)
    assert np.all(hits == 1)


def _check_node(node, world, boxes, lo, hi, workers):
    """Every node cuts its box's longest physical axis (the first on a tie) at a plane
    that bounds its children's boxes; the lower side has floor(P/2) workers."""
    if "brick" in node:
        wlo, whi = world_box(world, *boxes[node["brick"]])
        np.testing.assert_allclose(wlo, lo)
        np.testing.assert_allclose(whi, hi)
        assert workers == 1
        return
    a, pos = node["axis"], node["pos"]
    ext = (hi - lo) * 1.0
    longest = np.flatnonzero(np.isclose(ext, ext.max()))
    assert a == longest[0], f"cut axis {a} but the longest of {ext} is axis {longest[0]}"
    left_hi, right_lo = hi.copy(), lo.copy()
    left_hi[a] = pos
    right_lo[a] = pos
    n_left = len(_leaves(node["left"], []))
    assert n_left == workers // 2
    _check_node(node["left"], world, boxes, lo, left_hi, n_left)
    _check_node(node["right"], world, boxes, right_lo, hi, workers - n_left)


@pytest.mark.parametrize("workers", [2, 3, 5, 7, 8, 9])
def test_tree_planes_bound_the_bricks(workers):
    world = World(SHAPE, SPACING)
    tree, boxes = kd_split(SHAPE, SPACING, workers)
    half = world.world_size_xyz / 2
    _check_node(tree, world, boxes, -half, half.copy(), workers)


def test_first_cut_is_longest_physical_axis_and_proportional():
    # Physical extents: x 17*1.2=20.4, y 20, z 19.5 -> x is cut first.
    tree, boxes = kd_split(SHAPE, SPACING, 3)
    assert tree["axis"] == 0
    assert boxes[0][1][2] == round(17 / 3)  # left gets 1 of 3 workers
    tree, _ = kd_split((40, 10, 10), (1.0, 1.0, 1.0), 2)
    assert tree["axis"] == 2


def test_world_transform():
    w = World((10, 20, 40), (2.0, 1.0, 1.0))
    np.testing.assert_allclose(w.world_size_xyz, [1.0, 0.5, 0.5])
    assert w.dref == pytest.approx(1 / 40)
    assert w.radius == pytest.approx(np.sqrt(1.5) / 2)
    assert w.boundary(0, 0) == pytest.approx(-0.5) and w.boundary(0, 40) == pytest.approx(0.5)
    assert w.to_voxel(0, w.boundary(0, 3)) == pytest.approx(2.5)


def test_too_many_workers_and_bad_count():
    with pytest.raises(UserError, match="too many"):
        kd_split((2, 2, 2), (1, 1, 1), 9)
    with pytest.raises(UserError, match="workers"):
        kd_split((4, 4, 4), (1, 1, 1), 0)

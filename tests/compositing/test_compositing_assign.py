"""Several bricks per worker: each worker a whole k-d subtree, contiguous in every view."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from cluster.compositing import SparseImage, assign_bricks, composite_serial, visibility_order
from cluster.compositing.order import leaves
from cluster.volume import kd_split

SHAPES = [((24, 24, 24), (1.0, 1.0, 1.0)), ((40, 17, 29), (0.7, 1.0, 2.5))]


def cameras(rng: np.random.Generator, count: int) -> list[SimpleNamespace]:
    """Orthographic and perspective cameras, from outside and inside the volume, obliques."""
    cams = []
    for i in range(count):
        eye = rng.normal(size=3) * (0.3 if i % 4 == 3 else 2.5)  # every 4th: inside the box
        forward = rng.normal(size=3) if i % 2 else -eye
        forward = forward / np.linalg.norm(forward)
        projection = "orthographic" if i % 3 == 0 else "perspective"
        cams.append(SimpleNamespace(eye=eye, forward=forward, projection=projection))
    return cams


def subtrees_of(tree: dict) -> list[list[int]]:
    """The leaf lists of every subtree of ``tree``."""
    out = [leaves(tree)]
    if "brick" not in tree:
        out += subtrees_of(tree["left"]) + subtrees_of(tree["right"])
    return out


@pytest.mark.parametrize(("shape", "spacing"), SHAPES)
@pytest.mark.parametrize("bricks", [1, 2, 3, 5, 6, 8, 12, 16])
def test_each_worker_holds_one_subtree_contiguous_for_every_view(shape, spacing, bricks):
    tree, _ = kd_split(shape, spacing, bricks)
    whole = subtrees_of(tree)
    cams = cameras(np.random.default_rng(bricks), 40)
    for workers in range(1, bricks + 1):
        plan = assign_bricks(tree, workers)
        assert len(plan.bricks) == workers and all(plan.bricks)
        assert sorted(k for held in plan.bricks for k in held) == list(range(bricks))
        for held, subtree in zip(plan.bricks, plan.subtrees, strict=True):
            assert held in whole and leaves(subtree) == held
        assert sorted(leaves(plan.tree)) == list(range(workers))
        for cam in cams:
            order = visibility_order(tree, cam)
            runs = [plan.bricks[w] for w in visibility_order(plan.tree, cam)]
            # The workers' order, each expanded to its own local order, is the global order.
            local = [
                visibility_order(plan.subtrees[w], cam) for w in visibility_order(plan.tree, cam)
            ]
            assert [k for run in local for k in run] == order, (workers, cam)
            assert [sorted(r) for r in runs] == [sorted(r) for r in local]


@pytest.mark.parametrize("bricks", [4, 8, 16])
def test_one_brick_per_worker_is_the_prepared_tree(bricks):
    tree, _ = kd_split((24, 24, 24), (1.0, 1.0, 1.0), bricks)
    plan = assign_bricks(tree, bricks)
    assert plan.bricks == [[w] for w in range(bricks)]
    assert plan.tree == tree


@pytest.mark.parametrize(
    ("bricks", "workers", "loads"),
    [
        (8, 2, [4, 4]),
        (8, 4, [2, 2, 2, 2]),
        (16, 4, [4] * 4),
        (8, 3, [2, 2, 4]),
        (6, 4, [1, 2, 1, 2]),
    ],
)
def test_loads_follow_the_leaf_counts(bricks, workers, loads):
    tree, _ = kd_split((24, 24, 24), (1.0, 1.0, 1.0), bricks)
    assert [len(b) for b in assign_bricks(tree, workers).bricks] == loads


def test_local_then_global_compositing_equals_serial():
    """A worker's local composite, then the workers' order: the all-bricks composite."""
    rng = np.random.default_rng(7)
    tree, _ = kd_split((24, 24, 24), (1.0, 1.0, 1.0), 8)
    images = []
    for _ in range(8):
        x0, y0 = rng.integers(0, 20, size=2)
        data = rng.random((12, 16, 4), dtype=np.float32) * 0.8
        data[..., :3] *= data[..., 3:]  # premultiplied
        images.append(SparseImage((32, 40), (int(x0), int(y0), 16, 12), data))
    for cam in cameras(rng, 12):
        expected = composite_serial(images, visibility_order(tree, cam)).to_full()
        for workers in (2, 3, 4):
            plan = assign_bricks(tree, workers)
            per_worker = [composite_serial(images, visibility_order(s, cam)) for s in plan.subtrees]
            got = composite_serial(per_worker, visibility_order(plan.tree, cam)).to_full()
            np.testing.assert_allclose(got, expected, atol=1e-6)


def test_more_workers_than_bricks_is_refused():
    tree, _ = kd_split((24, 24, 24), (1.0, 1.0, 1.0), 2)
    with pytest.raises(ValueError, match="3 workers but the k-d tree has only 2 bricks"):
        assign_bricks(tree, 3)
    with pytest.raises(ValueError, match="workers must be an integer >= 1"):
        assign_bricks(tree, 0)


@pytest.mark.parametrize(("shape", "spacing"), SHAPES)
def test_a_tree_cut_for_p_workers_gives_each_an_even_share(shape, spacing):
    """``prep --bricks B --workers P``: served on P workers, loads differ by at most one brick."""
    for bricks in range(1, 25):
        assert kd_split(shape, spacing, bricks, bricks) == kd_split(shape, spacing, bricks)
        for workers in range(1, bricks + 1):
            tree, boxes = kd_split(shape, spacing, bricks, workers)
            assert len(boxes) == bricks == len(leaves(tree))
            loads = [len(b) for b in assign_bricks(tree, workers).bricks]
            assert max(loads) - min(loads) <= 1, (bricks, workers, loads)
            assert sorted(leaves(tree)) == list(range(bricks))

"""Depth through compositing (docs/compositing.md#depth): ``over`` keeps the nearer
depth, crops and bounds keep it, and the real strategies under MPI give the
unsplit frame's depth exactly for P = 1..4 bricks (tests/mpi/halo_check.py, one
launch), with the halo applied after the gather alike.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from test_compositing_mpi import run_check

from cluster.compositing import SparseImage, composite_serial, over

CHECK = Path(__file__).resolve().parents[1] / "mpi" / "halo_check.py"


def image(rect, value, depth, shape=(8, 10)):
    x0, y0, w, h = rect
    data = np.full((h, w, 4), value, np.float32)
    return SparseImage(shape, rect, data, np.full((h, w), depth, np.float32))


def test_over_keeps_the_nearer_depth_over_the_union():
    front = image((1, 1, 4, 3), 0.5, 2.0)
    back = image((3, 2, 5, 5), 0.25, 1.0)
    out = over(front, back)
    depth = out.depth_full()
    assert depth is not None
    want = np.full((8, 10), np.inf, np.float32)
    want[2:7, 3:8] = 1.0
    want[1:4, 1:5] = np.minimum(want[1:4, 1:5], 2.0)
    assert np.array_equal(depth, want)
    same = over(image((1, 1, 4, 3), 0.5, 3.0), image((1, 1, 4, 3), 0.5, 0.5))
    assert np.array_equal(same.depth, np.full((3, 4), 0.5, np.float32))
    # the order decides the colour, never the depth
    assert np.array_equal(over(back, front).depth_full(), depth)
    assert np.array_equal(composite_serial([front, back], [1, 0]).depth_full(), depth)


def test_crop_bounding_and_empty_keep_the_depth():
    img = image((2, 2, 6, 4), 0.0, 1.5)
    assert img.bounding().is_empty and img.bounding().has_depth  # all clear
    lit = SparseImage((8, 10), (2, 2, 6, 4), np.full((4, 6, 4), 0.5, np.float32), img.depth)
    part = lit.crop((0, 0, 4, 4))
    assert part.rect == (2, 2, 2, 2) and part.depth.shape == (2, 2)
    assert SparseImage.empty((8, 10), depth=True).depth_full().min() == np.inf
    assert SparseImage.empty((8, 10)).depth_full() is None
    plain = SparseImage((8, 10), (2, 2, 6, 4), np.full((4, 6, 4), 0.5, np.float32))
    with pytest.raises(ValueError, match="depth"):
        over(lit, plain)
    with pytest.raises(ValueError, match="depth shape"):
        SparseImage((8, 10), (2, 2, 6, 4), lit.data, np.zeros((3, 3), np.float32))


@pytest.mark.mpi
@pytest.mark.timeout(200)
def test_split_equals_unsplit_through_the_strategies_p1_to_4():
    results = run_check(4, script=CHECK)
    assert {(r["workers"], r["strategy"]) for r in results} == {
        (p, s) for p in range(1, 5) for s in ("binary-swap", "direct-send", "gather")
    }
    for r in results:
        case = f"P={r['workers']} {r['strategy']}"
        assert r["depth_equal"], case
        assert r["rgba"] <= 1 / 255 and r["halo"] <= 1 / 255, case
        assert r["hits"] > 3000 and r["darkened"] > 500, case

"""Which blocks of a brick a frame's transfer functions can show (pure numpy).

::

    brick scalars --block_range--> per-block min / max index (once)
    TF alpha > 0 --visible_indices--> 256 bools --block_occupancy--> occupied blocks
        --empty_distance--> per-block distance to an occupied one (empty-space jumps)
        --occupied_texel_box--> texel box of the occupied blocks (the walk box)

Both brick renderers take their empty-space skipping from here, so they skip
exactly the same blocks.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from cluster.style.palettes import Palettes
from cluster.volume.resample import block_summary


def block_range(scalar: np.ndarray, block: int) -> tuple[np.ndarray, np.ndarray]:
    """Min and max of ``scalar`` over each ``block^3`` block, widened by one texel.

    Block ``b`` along an axis summarises texels ``[block b, block b + block]``
    (inclusive): every trilinear sample whose lower neighbour lies in the
    block reads only texels it covers. Same layout as ``Brick.block_min``
    (prep's :func:`cluster.volume.resample.block_summary` does the work).
    """
    lo, hi = block_summary(np.asarray(scalar), block)
    return lo.astype(np.uint8), hi.astype(np.uint8)


def visible_indices(pal: Palettes) -> np.ndarray:
    """``(256,)`` bool: scalar indices where some set's TF alpha is above 0."""
    return np.asarray((np.asarray(pal.tf)[:, :, 3] > 0).any(axis=0))


def block_occupancy(
    visible: np.ndarray, block_min: np.ndarray, block_max: np.ndarray
) -> np.ndarray:
    """``bool`` per block: some index in ``[block_min, block_max]`` is visible.

    A prefix sum over the visible mask answers each block's range in O(1), so
    this costs a few array passes per frame even for 32^3 blocks.
    """
    csum = np.concatenate([[0], np.cumsum(visible.astype(np.int32))])
    lo = block_min.astype(np.intp)
    hi = block_max.astype(np.intp)
    return (csum[hi + 1] - csum[lo]) > 0


def empty_distance(occupied: np.ndarray) -> np.ndarray:
    """``uint8`` per block: 0 if occupied, else its chessboard distance to one.

    A block at distance ``d`` sits in the middle of an empty cube of
    ``2 d - 1`` blocks a side, so a ray can jump out of that whole cube at
    once instead of block by block.
    """
    if occupied.all():
        return np.zeros(occupied.shape, np.uint8)
    if not occupied.any():
        return np.full(occupied.shape, 255, np.uint8)
    dist = ndimage.distance_transform_cdt(~occupied, metric="chessboard")
    return np.minimum(dist, 255).astype(np.uint8)


def occupied_texel_box(occupied: np.ndarray, block: int) -> tuple[np.ndarray, np.ndarray] | None:
    """Texel-coordinate box ``(lo_xyz, hi_xyz)`` of the occupied blocks, or None.

    Block ``b`` holds the samples whose ``floor(t)`` lies in
    ``[block b, block (b + 1))``, so that is its texel-coordinate extent.
    """
    if not occupied.any():
        return None
    ks, js, is_ = (np.flatnonzero(occupied.any(axis=axes)) for axes in ((1, 2), (0, 2), (0, 1)))
    lo = np.array([is_[0], js[0], ks[0]], np.float64) * block
    hi = (np.array([is_[-1], js[-1], ks[-1]], np.float64) + 1) * block
    return lo, hi


class EmptyDistance:
    """The empty-block distance field of the last occupancy, rebuilt when it changes.

    Occupancy follows the transfer functions, not the view, so an orbit
    reuses one field; ``update`` returns the new field only when it changed.
    """

    def __init__(self) -> None:
        self.occupied: np.ndarray | None = None

    def update(self, occupied: np.ndarray) -> np.ndarray | None:
        if occupied is self.occupied:  # BrickFrames hands back its cached array
            return None
        if self.occupied is not None and np.array_equal(occupied, self.occupied):
            return None
        self.occupied = occupied
        return empty_distance(occupied)

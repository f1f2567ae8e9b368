"""Per-frame packing of palettes for the GL renderer (pure numpy, no GL).

The shader reads every palette through one float RGBA table of 256-entry rows
(``glsl/palettes.glsl``): five rows per enabled set and one last row holding
the maximum TF alpha over all sets, used for the combined early-out.
"""

from __future__ import annotations

from typing import Any

import numpy as np

ROWS_PER_SET = 5
ROW_TF, ROW_TONE_SIL, ROW_SPEC, ROW_GRAD, ROW_POS = range(ROWS_PER_SET)


def pack_palettes(pal: Any) -> np.ndarray:
    """Rows of the palette table, ``(ROWS_PER_SET * K + 1, 256, 4)`` float32."""
    tf = np.asarray(pal.tf, np.float32)
    k = tf.shape[0]
    if not 1 <= k <= 8:
        raise ValueError(f"palettes must hold 1..8 sets, got {k}")
    out = np.zeros((ROWS_PER_SET * k + 1, 256, 4), np.float32)
    sets = out[: ROWS_PER_SET * k].reshape(k, ROWS_PER_SET, 256, 4)
    sets[:, ROW_TF] = tf
    sets[:, ROW_TONE_SIL, :, :3] = pal.tone
    sets[:, ROW_TONE_SIL, :, 3] = pal.sil
    sets[:, ROW_SPEC, :, :3] = pal.spec
    sets[:, ROW_GRAD, :, 0] = pal.g1
    sets[:, ROW_GRAD, :, 1] = pal.g2
    sets[:, ROW_POS] = pal.pos
    out[-1, :, 3] = tf[:, :, 3].max(axis=0)
    return out


def visible_indices(pal: Any) -> np.ndarray:
    """``(256,)`` bool: scalar indices where some set's TF alpha is above 0."""
    return (np.asarray(pal.tf)[:, :, 3] > 0).any(axis=0)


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


def pack_voxels(brick: Any) -> np.ndarray:
    """Scalar, direction and magnitude interleaved as RGBA8 texels, ``(B, B, B, 4)``."""
    shape = np.shape(brick.scalar)
    out = np.zeros((*shape, 4), np.uint8)
    out[..., 0] = brick.scalar
    out[..., 1] = brick.direction
    out[..., 2] = brick.magnitude
    return out

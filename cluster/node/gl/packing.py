"""Per-brick and per-frame data of the GL renderer, as textures take it (pure numpy, no GL).

The shader reads every palette through one float RGBA table of 256-entry rows
(``glsl/palettes.glsl``): five rows per enabled set and one last row holding
the maximum TF alpha over all sets, used for the combined early-out. Voxels
travel as one RGBA8 texel each.
"""

from __future__ import annotations

import numpy as np

from cluster.style.palettes import Palettes
from cluster.volume.types import Brick

ROWS_PER_SET = 5
ROW_TF, ROW_TONE_SIL, ROW_SPEC, ROW_GRAD, ROW_POS = range(ROWS_PER_SET)


def pack_palettes(pal: Palettes) -> np.ndarray:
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


def pack_voxels(brick: Brick) -> np.ndarray:
    """Scalar, direction and magnitude interleaved as RGBA8 texels, ``(B, B, B, 4)``."""
    shape = np.shape(brick.scalar)
    out = np.zeros((*shape, 4), np.uint8)
    out[..., 0] = brick.scalar
    out[..., 1] = brick.direction
    out[..., 2] = brick.magnitude
    return out

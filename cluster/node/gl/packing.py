"""Per-brick and per-frame data of the GL renderer, as textures take it (pure numpy, no GL).

The shader reads every palette through one float RGBA table of 256-entry rows
(``glsl/palettes.glsl``): five rows per enabled set and one last row holding
the maximum TF alpha over all sets, used for the combined early-out. Voxels
travel as one RGBA8 texel each.

The interpolated classification (docs/contract.md#classification) uses the
same table, each set's tone row holding ``Palettes.tone_nl`` (tone keys over
``n . L``) instead of the per-direction tone, and two more voxel textures that
the hardware filters trilinearly: the scalar index, and the magnitude-weighted
normal with the magnitude byte (:func:`pack_interpolated_voxels`).
"""

from __future__ import annotations

import numpy as np

from cluster.style.palettes import N_DIRECTIONS, Palettes
from cluster.volume.types import Brick

ROWS_PER_SET = 5
ROW_TF, ROW_TONE_SIL, ROW_SPEC, ROW_GRAD, ROW_POS = range(ROWS_PER_SET)


def _table(pal: Palettes) -> tuple[np.ndarray, np.ndarray]:
    """The zeroed table, its per-set view ``(K, ROWS_PER_SET, 256, 4)``, TF, G, Pos rows set."""
    tf = np.asarray(pal.tf, np.float32)
    k = tf.shape[0]
    if not 1 <= k <= 8:
        raise ValueError(f"palettes must hold 1..8 sets, got {k}")
    out = np.zeros((ROWS_PER_SET * k + 1, 256, 4), np.float32)
    sets = out[: ROWS_PER_SET * k].reshape(k, ROWS_PER_SET, 256, 4)
    sets[:, ROW_TF] = tf
    sets[:, ROW_GRAD, :, 0] = pal.g1
    sets[:, ROW_GRAD, :, 1] = pal.g2
    sets[:, ROW_POS] = pal.pos
    out[-1, :, 3] = tf[:, :, 3].max(axis=0)
    return out, sets


def pack_palettes(pal: Palettes) -> np.ndarray:
    """Rows of the palette table, ``(ROWS_PER_SET * K + 1, 256, 4)`` float32."""
    out, sets = _table(pal)
    sets[:, ROW_TONE_SIL, :, :3] = pal.tone
    sets[:, ROW_TONE_SIL, :, 3] = pal.sil
    sets[:, ROW_SPEC, :, :3] = pal.spec
    return out


def pack_interpolated_palettes(pal: Palettes) -> np.ndarray:
    """The table of the interpolated classification, same shape as :func:`pack_palettes`.

    The tone row holds ``tone_nl`` (entry ``i`` at ``n . L = -1 + 2 i / 255``);
    silhouette and specular are computed in the shader, so their columns are 0.
    """
    out, sets = _table(pal)
    sets[:, ROW_TONE_SIL, :, :3] = pal.tone_nl
    return out


def pack_voxels(brick: Brick) -> np.ndarray:
    """Scalar, direction and magnitude interleaved as RGBA8 texels, ``(B, B, B, 4)``."""
    shape = np.shape(brick.scalar)
    out = np.zeros((*shape, 4), np.uint8)
    out[..., 0] = brick.scalar
    out[..., 1] = brick.direction
    out[..., 2] = brick.magnitude
    return out


def pack_interpolated_voxels(brick: Brick, directions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The interpolated classification's texels, float16 for the hardware's filter.

    Returns the scalar index ``(B, B, B)`` and ``(B, B, B, 4)`` holding
    ``(m / 255) * N_d`` (x, y, z; ``N_d`` the codebook's unit normal
    ``directions[d]``, 0 for ``d >= 240``) and ``m``, the magnitude byte. Half
    floats keep the integers 0..255 exactly and a normal component to a
    relative 2^-11 at any magnitude; filtered, each channel is the trilinear
    blend the contract asks for.
    """
    table = np.zeros((256, 3), np.float32)
    table[:N_DIRECTIONS] = np.asarray(directions, np.float32)[:N_DIRECTIONS]
    m = np.asarray(brick.magnitude, np.float32)
    grad = np.empty((*m.shape, 4), np.float16)
    grad[..., :3] = table[np.asarray(brick.direction)] * (m / 255.0)[..., None]
    grad[..., 3] = m
    return np.asarray(brick.scalar, np.float16), grad

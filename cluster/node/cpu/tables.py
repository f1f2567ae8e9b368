"""The CPU kernels' inputs, packed per frame (pure numpy).

::

    Palettes  --pack_tables--> one 64-byte row per (set, index), the Pos table,
                               per-set values, the sets' alpha bits per index
    occupancy --super_boxes--> world boxes of the occupied super-blocks
                               (the kernels' per-pixel depth bounds)
"""

from __future__ import annotations

from typing import Any

import numpy as np

from cluster.node.core.frames import BrickBounds
from cluster.node.cpu import layout as L


def pack_tables(pal: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, bool]:
    """Per-frame tables of the kernel: ``(pal, pos, any_alpha, setv, depth_on)``.

    ``pal`` is ``(K, 256, 16)`` float32, one cache line per (set, index) in
    the column groups of :data:`~cluster.node.cpu.layout.COLS`; ``pos`` is ``(K, 256, 8)``:
    each entry's rgba and the step to the next one (a linear blend is one
    multiply-add); ``setv`` holds per set the position axis scaled to the
    table's coordinate, whether Pos varies (a constant one is read once, not
    interpolated per sample), that constant and the silhouette colour;
    ``any_alpha`` is ``(256,)`` uint8, bit ``k`` set where set ``k``'s TF alpha
    is above 0 (a sample skips the sets none of its 8 corners can show).
    """
    tf = np.asarray(pal.tf, np.float32)
    k = tf.shape[0]
    if not 1 <= k <= 8:
        raise ValueError(f"palettes must hold 1..8 sets, got {k}")
    table = np.zeros((k, 256, L.COLS), np.float32)
    table[:, :, L.C_TF : L.C_TF + 4] = tf
    table[:, :, L.C_TONE : L.C_TONE + 3] = pal.tone
    table[:, :, L.C_SIL] = pal.sil
    table[:, :, L.C_SPEC : L.C_SPEC + 3] = pal.spec
    table[:, :, L.C_G1] = pal.g1
    table[:, :, L.C_G2] = pal.g2
    entries = np.asarray(pal.pos, np.float32)
    pos = np.zeros((k, 256, L.POS_COLS), np.float32)
    pos[:, :, :4] = entries
    pos[:, :255, 4:] = entries[:, 1:] - entries[:, :-1]
    setv = np.zeros((k, L.N_SETV), np.float64)
    axis = np.asarray(pal.pos_axis, np.float64).reshape(k, 3)
    setv[:, L.S_AXIS : L.S_AXIS + 3] = axis * (255.0 / (2.0 * float(pal.radius)))
    setv[:, L.S_POS_ON] = [float(np.any(entries[i] != entries[i, :1])) for i in range(k)]
    setv[:, L.S_POS : L.S_POS + 4] = entries[:, 0]
    setv[:, L.S_SIL : L.S_SIL + 3] = np.asarray(pal.sil_color, np.float64).reshape(k, 3)
    # bit k of any_alpha[i]: set k's TF alpha at index i is above 0
    any_alpha = np.zeros(256, np.uint8)
    for i in range(k):
        any_alpha |= (tf[i, :, 3] > 0).astype(np.uint8) << np.uint8(i)
    depth_on = bool(np.any(np.asarray(pal.depth_near) != np.asarray(pal.depth_far)))
    return table, pos, any_alpha, setv, depth_on


def super_boxes(occupied: np.ndarray, bounds: BrickBounds, block: int) -> np.ndarray:
    """World boxes ``(n, 6)`` of the occupied super-blocks (``SUPER`` blocks a side).

    Each is a texel wider than its blocks on every side, so it holds every
    sample the kernel reads in those blocks (a sample's block is its cell's
    lower corner, clamped to the grid).
    """
    s = L.SUPER
    nz, ny, nx = occupied.shape
    pad = np.zeros((-(-nz // s) * s, -(-ny // s) * s, -(-nx // s) * s), bool)
    pad[:nz, :ny, :nx] = occupied
    sz, sy, sx = (d // s for d in pad.shape)
    pooled = pad.reshape(sz, s, sy, s, sx, s).any(axis=(1, 3, 5))
    zyx = np.argwhere(pooled)
    if zyx.size == 0:
        return np.zeros((0, 6), np.float64)
    xyz = zyx[:, ::-1].astype(np.float64)
    lo_t = xyz * (s * block) - 1.0
    hi_t = np.minimum((xyz + 1.0) * (s * block), np.array([nx, ny, nz], np.float64) * block) + 1.0
    step = np.abs(bounds.step)
    a = bounds.origin + lo_t * bounds.step
    b = bounds.origin + hi_t * bounds.step
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    # The owned box may reach past the grid's first or last texel: widen the
    # boxes on the grid's faces to it (those samples clamp to the edge blocks).
    first = zyx[:, ::-1] == 0
    last = zyx[:, ::-1] == np.array([sx, sy, sz]) - 1
    lo = np.where(first, np.minimum(lo, bounds.own_lo - step), lo)
    hi = np.where(last, np.maximum(hi, bounds.own_hi + step), hi)
    return np.ascontiguousarray(np.hstack([lo, hi]), np.float64)

"""The CPU kernels' inputs, packed per frame (pure numpy).

::

    Palettes  --pack_tables--> one 64-byte row per (set, index), the Pos table,
                               per-set values, the sets' alpha bits per index
                               (interpolated classification: per index range)
                               and the interpolated mode's flat table
    occupancy --super_boxes--> world boxes of the occupied super-blocks
                               (the kernels' per-pixel depth bounds)
"""

from __future__ import annotations

from typing import Any

import numpy as np

from cluster.node.core.frames import BrickBounds
from cluster.node.cpu import layout as L

Tables = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, bool]


def pack_tables(pal: Any) -> Tables:
    """Per-frame tables of the kernel: ``(pal, pos, any_alpha, setv, itp, depth_on)``.

    ``pal`` is ``(K, 256, 16)`` float32, one cache line per (set, index) in
    the column groups of :data:`~cluster.node.cpu.layout.COLS`; ``pos`` is ``(K, 256, 8)``:
    each entry's rgba and the step to the next one (a linear blend is one
    multiply-add); ``setv`` holds per set the position axis scaled to the
    table's coordinate, whether Pos varies (a constant one is read once, not
    interpolated per sample), that constant and the silhouette colour;
    ``any_alpha`` is ``(256,)`` uint8, bit ``k`` set where set ``k``'s TF alpha
    is above 0 (a sample skips the sets none of its 8 corners can show).
    In the interpolated classification ``pal``, ``any_alpha`` and ``itp`` are
    :func:`interpolated_tables`'s; otherwise ``itp`` is empty. A 2-D transfer
    function's table (``Palettes.tf2d``) follows at the end of ``itp``
    (:func:`tf2d_offset`).
    """
    tf = np.asarray(pal.tf, np.float32)
    k = tf.shape[0]
    if not 1 <= k <= 8:
        raise ValueError(f"palettes must hold 1..8 sets, got {k}")
    if pal.interpolated:
        table, any_alpha, itp = interpolated_tables(pal)
    else:
        table, any_alpha, itp = _corner_tables(pal), _alpha_bits(tf), np.zeros(0, np.float32)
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
    depth_on = bool(np.any(np.asarray(pal.depth_near) != np.asarray(pal.depth_far)))
    if pal.tf2d is not None:
        itp = np.concatenate([itp, np.asarray(pal.tf2d, np.float32).reshape(-1)])
    return table, pos, any_alpha, setv, itp, depth_on


def tf2d_offset(pal: Any, itp: np.ndarray) -> int:
    """``ipar[I_TF2D]``: 0 without a 2-D TF, else 1 + where its table starts in ``itp``."""
    if pal.tf2d is None:
        return 0
    return 1 + int(itp.size) - int(np.size(pal.tf2d))


def _corner_tables(pal: Any) -> np.ndarray:
    """The corners classification's ``(K, 256, 16)`` rows (see ``layout.COLS``)."""
    tf = np.asarray(pal.tf, np.float32)
    table = np.zeros((tf.shape[0], 256, L.COLS), np.float32)
    table[:, :, L.C_TF : L.C_TF + 4] = tf
    table[:, :, L.C_TONE : L.C_TONE + 3] = pal.tone
    table[:, :, L.C_SIL] = pal.sil
    table[:, :, L.C_SPEC : L.C_SPEC + 3] = pal.spec
    table[:, :, L.C_G1] = pal.g1
    table[:, :, L.C_G2] = pal.g2
    return table


def _alpha_bits(tf: np.ndarray) -> np.ndarray:
    """``(256,)`` uint8: bit k of entry i says set k's TF alpha at index i is above 0."""
    bits = np.zeros(256, np.uint8)
    for i in range(tf.shape[0]):
        bits |= (tf[i, :, 3] > 0).astype(np.uint8) << np.uint8(i)
    return bits


def _steps(entries: np.ndarray) -> np.ndarray:
    """Per entry along axis 1, the step to the next entry (0 at the last)."""
    out = np.zeros_like(entries)
    out[:, :-1] = entries[:, 1:] - entries[:, :-1]
    return out


def range_alpha_bits(tf: np.ndarray) -> np.ndarray:
    """``(256 * 256,)`` uint8: bit k of ``[a * 256 + b]`` says set k's TF alpha is above
    0 at some entry in ``a..b`` (``a <= b``; entries with ``a > b`` are 0).

    The interpolated classification's skip test: a sample whose 8 neighbours'
    indices span ``a..b`` reads the TF somewhere in there (docs/contract.md#classification).
    """
    k = tf.shape[0]
    # count[k, i]: entries below i with alpha > 0; any in a..b iff count[b + 1] > count[a]
    count = np.zeros((k, 257), np.int64)
    count[:, 1:] = np.cumsum(tf[:, :, 3] > 0, axis=1)
    bits = np.zeros((256, 256), np.uint8)
    for i in range(k):
        seen = count[i, None, 1:] > count[i, :256, None]  # [a, b]
        bits |= seen.astype(np.uint8) << np.uint8(i)
    return np.triu(bits).reshape(-1)


def interpolated_tables(pal: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The interpolated classification's ``(pal, any_alpha, itp)`` (layout: ``IT_*``).

    ``pal`` ``(K, 256, 16)``: TF rgba and its step to the next entry, tone_nl
    rgb and its step; ``any_alpha``: :func:`range_alpha_bits`; ``itp``: the
    lights, the codebook, G1/G2 with their steps and one line of scalars per set.
    """
    tf = np.asarray(pal.tf, np.float32)
    k = tf.shape[0]
    tone = np.asarray(pal.tone_nl, np.float32)
    table = np.zeros((k, 256, L.COLS), np.float32)
    table[:, :, L.C_TF : L.C_TF + 4] = tf
    table[:, :, L.C_ISTEP : L.C_ISTEP + 4] = _steps(tf)
    table[:, :, L.C_TONE_NL : L.C_TONE_NL + 3] = tone
    table[:, :, L.C_TONE_STEP : L.C_TONE_STEP + 3] = _steps(tone)
    itp = np.zeros(L.IT_G + k * 256 * 4 + k * L.IT_SET_COLS, np.float32)
    lights = np.zeros((3, 4), np.float32)
    lights[:, :3] = pal.lights
    itp[L.IT_LIGHTS : L.IT_LIGHTS + 12] = lights.reshape(-1)
    normals = np.ones((256, 4), np.float32)
    normals[:, :3] = np.asarray(pal.normals, np.float64) / 255.0
    itp[L.IT_NORMALS : L.IT_G] = normals.reshape(-1)
    g = np.stack([pal.g1, pal.g2], axis=2).astype(np.float32)
    itp[L.IT_G : L.IT_G + k * 1024] = np.concatenate([g, _steps(g)], axis=2).reshape(-1)
    sets = np.zeros((k, L.IT_SET_COLS), np.float32)
    width, fade, opacity = np.asarray(pal.sil_params, np.float64).T
    sets[:, L.T_WIDTH] = width
    safe = np.where(fade > 0, fade, 1.0)
    sets[:, L.T_INV_FADE] = np.where(fade > 0, 1.0 / safe, L.HARD_FADE)
    sets[:, L.T_SIL_OPACITY] = opacity
    sets[:, L.T_SPEC : L.T_SPEC + 2] = pal.spec_params
    sets[:, L.T_SPEC_RGB : L.T_SPEC_RGB + 3] = pal.spec_color
    # no normal: lit as direction 255 is (Tone(0))
    sets[:, L.T_UNLIT_RGB : L.T_UNLIT_RGB + 3] = np.asarray(pal.tone, np.float32)[:, 255]
    sets[:, L.T_SPHERE] = np.asarray(pal.sphere_on, np.float32)
    itp[L.IT_G + k * 1024 :] = sets.reshape(-1)
    if np.any(pal.sphere_on):
        itp = np.concatenate([itp, _sphere_block(pal)])
    return table, range_alpha_bits(tf), itp


def _sphere_block(pal: Any) -> np.ndarray:
    """The lit spheres' part of ``itp`` (layout: ``IT_SPHERE_TEXELS``)."""
    head = np.zeros((2, 4), np.float32)
    head[:, :3] = pal.sphere_axes
    tables = np.asarray(pal.sphere, np.float32)
    texels = np.zeros((*tables.shape[:3], L.SPHERE_COLS), np.float32)
    texels[..., :3] = tables
    texels[:, :, :-1, 4:7] = tables[:, :, 1:] - tables[:, :, :-1]
    return np.concatenate([head.reshape(-1), texels.reshape(-1)])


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

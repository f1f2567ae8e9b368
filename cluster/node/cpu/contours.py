"""Curvature-controlled contours in the CPU kernels (docs/contract.md#curvature-contours).

Called from the ray walk (:mod:`cluster.node.cpu.ray`: :func:`corners_sil`,
per set and sample) and the interpolated sample (:mod:`cluster.node.cpu.interpolated`:
:func:`blended_kv` and :func:`contour`) when ``ipar[I_CURV]`` holds the
address of the brick's curvature texels (``(Bz, By, Bx, 3)`` uint8: kappa1,
kappa2, e1 index; cluster.volume.curvature) and some set has a thickness.
The per-frame table (``ipar[I_CTAB]``, float32, :func:`contour_table`):

- ``CT_DEC``: the curvature of each byte over ``dref`` (world units);
- ``CT_NDV``: ``N_j . V`` of the codebook's directions (0 for ``j >= 240``),
  for a texel's normal and its principal direction alike;
- ``CT_INV``: ``1 / max(1 - (N_j . V)^2, 1e-6)``;
- ``CT_PIX``: ``a, b`` and the view direction: a pixel's world size at ``p``
  is ``a + b * dot(p, f)``;
- ``CT_SETS``: per set its thickness (pixels, 0: plain), fade (pixels), opacity.

The numpy statement of the same is :mod:`cluster.reference.contours`.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numba import njit

from cluster.node.cpu.contour8 import contour8
from cluster.node.cpu.layout import FASTMATH, I_CTAB, I_CURV
from cluster.node.cpu.simd import ld_f32, ld_u8
from cluster.volume.curvature import decode_table

CT_DEC, CT_NDV, CT_INV, CT_PIX, CT_SETS = 0, 256, 512, 768, 776
SET_COLS = 4
MAX_SETS = 8
N_CTAB = CT_SETS + SET_COLS * MAX_SETS
_MIN_SIN2 = np.float32(1e-6)


def contour_table(palettes: Any) -> np.ndarray:
    """The per-frame float32 table (module docstring) of ``palettes``."""
    pal = palettes
    t = np.zeros(N_CTAB, np.float32)
    t[CT_DEC : CT_DEC + 256] = decode_table() / float(pal.dref)
    normals = np.asarray(pal.normals, np.float64)
    ndv = normals @ np.asarray(pal.lights[1], np.float64)
    t[CT_NDV : CT_NDV + 256] = ndv
    t[CT_INV : CT_INV + 256] = 1.0 / np.maximum(1.0 - ndv * ndv, float(_MIN_SIN2))
    t[CT_PIX : CT_PIX + 2] = pal.pixel_world
    t[CT_PIX + 2 : CT_PIX + 5] = pal.view_dir
    thick = np.asarray(pal.sil_thickness, np.float32)
    params = np.asarray(pal.sil_params, np.float32)
    for k in range(len(thick)):
        row = CT_SETS + SET_COLS * k
        t[row : row + 3] = (thick[k], params[k, 1], params[k, 2])
    return t


@njit(cache=True, fastmath=FASTMATH, inline="always")
def _curvatures(curv, ctab, idx):
    """Texel ``idx``'s ``kappa1``, ``kappa2`` (world units) and ``e1 . V``."""
    k1 = ld_f32(ctab, CT_DEC + ld_u8(curv, 3 * idx))
    k2 = ld_f32(ctab, CT_DEC + ld_u8(curv, 3 * idx + 1))
    return k1, k2, ld_f32(ctab, CT_NDV + ld_u8(curv, 3 * idx + 2))


@njit(cache=True, fastmath=FASTMATH, inline="always")
def texel_kv(curv, ctab, idx, d):
    """The normal curvature along V of texel ``idx`` (direction index ``d``), world units."""
    k1, k2, ev = _curvatures(curv, ctab, idx)
    ratio = min(max(ev * ev * ld_f32(ctab, CT_INV + d), np.float32(0.0)), np.float32(1.0))
    return k2 + (k1 - k2) * ratio


@njit(cache=True, fastmath=FASTMATH, inline="always")
def thickness(ctab, k):
    """Set ``k``'s contour thickness in pixels (0: the plain silhouette)."""
    return ld_f32(ctab, CT_SETS + SET_COLS * k)


@njit(cache=True, fastmath=FASTMATH, inline="always")
def reach(ctab, k, px, py, pz):
    """Set ``k``'s line and line-plus-fade widths at ``p`` in world units, and its opacity."""
    pix = ld_f32(ctab, CT_PIX) + ld_f32(ctab, CT_PIX + 1) * np.float32(
        px * ld_f32(ctab, CT_PIX + 2)
        + py * ld_f32(ctab, CT_PIX + 3)
        + pz * ld_f32(ctab, CT_PIX + 4)
    )
    row = CT_SETS + SET_COLS * k
    th = ld_f32(ctab, row)
    return th * pix, (th + ld_f32(ctab, row + 1)) * pix, ld_f32(ctab, row + 2)


@njit(cache=True, fastmath=FASTMATH, inline="always")
def _curve(andv, akv, st, sf, op):
    """The contour at ``|n . V|`` ``andv`` and ``|kv|`` ``akv``: compared squared, so
    the square roots are taken only inside the fade."""
    one, two = np.float32(1.0), np.float32(2.0)
    a2 = andv * andv
    tau = min(st * akv, one)
    w2 = tau * (two - tau)
    if a2 <= w2:
        return op
    tf = min(sf * akv, one)
    wf2 = tf * (two - tf)
    if a2 >= wf2:
        return np.float32(0.0)
    w, wf = np.sqrt(w2), np.sqrt(wf2)
    return op * min(max((wf - andv) / (wf - w), np.float32(0.0)), one)


@njit(cache=True, fastmath=FASTMATH)
def contour(ctab, k, andv, kv, px, py, pz):
    """Set ``k``'s silhouette at ``|n . V|`` ``andv``, curvature ``kv``, position ``p``."""
    st, sf, op = reach(ctab, k, px, py, pz)
    return _curve(andv, abs(kv), st, sf, op)


@njit(cache=True, fastmath=FASTMATH, inline="always")
def _texel(curv, ctab, idx, v, w):
    """One texel's inputs to :func:`~cluster.node.cpu.contour8.contour8`: ``|N . V|``,
    its curvatures, ``(e1 . V)^2``'s factor ``1 / (1 - (N . V)^2)`` and its weight
    (0 without a normal)."""
    d = (v >> 8) & 255
    andv = abs(ld_f32(ctab, CT_NDV + d))
    k1, k2, ev = _curvatures(curv, ctab, idx)
    return andv, k1, k2, ev, ld_f32(ctab, CT_INV + d), w if d < 240 else np.float32(0.0)


@njit(cache=True, fastmath=FASTMATH, inline="always")
def addresses(ipar):
    """The curvature texels' and the contour table's addresses (0, 0: no contours)."""
    return ipar[I_CURV], ipar[I_CTAB]


@njit(cache=True, fastmath=FASTMATH)
def corners_sil(cont, k, vs, ws, px, py, pz):
    """The ``corners`` silhouette of set ``k``: each neighbour's contour, blended.

    ``cont``: the table's and the texels' addresses, the first neighbour's texel
    and the steps to the others; ``vs``, ``ws``: the 8 packed voxels and weights.
    """
    ctab, curv, i, ox1, oy1, oz1 = cont
    v0, v1, v2, v3, v4, v5, v6, v7 = vs
    w0, w1, w2, w3, w4, w5, w6, w7 = ws
    st, sf, op = reach(ctab, k, px, py, pz)
    # Every texel's contour without a branch (most texels of a curved or noisy
    # surface have one principal curvature large enough to pass any test that
    # would skip the rest: docs/performance.md, "Curvature contours"), 8 at once.
    t0 = _texel(curv, ctab, i, v0, w0)
    t1 = _texel(curv, ctab, i + ox1, v1, w1)
    t2 = _texel(curv, ctab, i + oy1, v2, w2)
    t3 = _texel(curv, ctab, i + oy1 + ox1, v3, w3)
    t4 = _texel(curv, ctab, i + oz1, v4, w4)
    t5 = _texel(curv, ctab, i + oz1 + ox1, v5, w5)
    t6 = _texel(curv, ctab, i + oz1 + oy1, v6, w6)
    t7 = _texel(curv, ctab, i + oz1 + oy1 + ox1, v7, w7)
    return contour8(
        (t0[0], t1[0], t2[0], t3[0], t4[0], t5[0], t6[0], t7[0]),
        (t0[1], t1[1], t2[1], t3[1], t4[1], t5[1], t6[1], t7[1]),
        (t0[2], t1[2], t2[2], t3[2], t4[2], t5[2], t6[2], t7[2]),
        (t0[3], t1[3], t2[3], t3[3], t4[3], t5[3], t6[3], t7[3]),
        (t0[4], t1[4], t2[4], t3[4], t4[4], t5[4], t6[4], t7[4]),
        (t0[5], t1[5], t2[5], t3[5], t4[5], t5[5], t6[5], t7[5]),
        st, sf, op,
    )  # fmt: skip


@njit(cache=True, fastmath=FASTMATH, inline="always")
def _kv_term(curv, ctab, idx, v, w):
    wm = w * np.float32((v >> 16) & 255)
    return wm * texel_kv(curv, ctab, idx, (v >> 8) & 255), wm


@njit(cache=True, fastmath=FASTMATH)
def blended_kv(
    curv, ctab, i, ox1, oy1, oz1, v0, v1, v2, v3, v4, v5, v6, v7, wx, wy, wz,
):  # fmt: skip
    """The ``interpolated`` curvature: the neighbours' ``kv`` weighted by ``w_c m_c``."""
    one = np.float32(1.0)
    fx, fy, fz = np.float32(wx), np.float32(wy), np.float32(wz)
    ux, uy, uz = one - fx, one - fy, one - fz
    num = den = np.float32(0.0)
    a, b = _kv_term(curv, ctab, i, v0, ux * uy * uz)
    num += a
    den += b
    a, b = _kv_term(curv, ctab, i + ox1, v1, fx * uy * uz)
    num += a
    den += b
    a, b = _kv_term(curv, ctab, i + oy1, v2, ux * fy * uz)
    num += a
    den += b
    a, b = _kv_term(curv, ctab, i + oy1 + ox1, v3, fx * fy * uz)
    num += a
    den += b
    a, b = _kv_term(curv, ctab, i + oz1, v4, ux * uy * fz)
    num += a
    den += b
    a, b = _kv_term(curv, ctab, i + oz1 + ox1, v5, fx * uy * fz)
    num += a
    den += b
    a, b = _kv_term(curv, ctab, i + oz1 + oy1, v6, ux * fy * fz)
    num += a
    den += b
    a, b = _kv_term(curv, ctab, i + oz1 + oy1 + ox1, v7, fx * fy * fz)
    num += a
    den += b
    if den > np.float32(0.0):
        return num / den
    return np.float32(0.0)


def curvature_texels(brick: Any) -> np.ndarray | None:
    """The brick's curvature texels, C-contiguous (None: prepared without them)."""
    curv = getattr(brick, "curvature", None)
    if curv is None:
        return None
    return np.ascontiguousarray(curv, np.uint8)


def contour_inputs(palettes: Any, curv: np.ndarray | None, ipar: np.ndarray) -> np.ndarray | None:
    """Set ``ipar``'s contour slots for a frame; the table to hold while the kernel runs."""
    ipar[I_CURV] = ipar[I_CTAB] = 0
    if not np.any(np.asarray(palettes.sil_thickness) > 0):
        return None
    if curv is None:
        raise ValueError(MISSING)
    table = contour_table(palettes)
    ipar[I_CURV] = curv.ctypes.data
    ipar[I_CTAB] = table.ctypes.data
    return table


#: A renderer asked for contours on a brick prepared without curvatures.
MISSING = (
    "silhouette.thickness needs curvatures, and this volume was prepared without them; "
    "prepare it again with npr-cluster prep INPUT -o OUT --curvature"
)

"""One sample of the interpolated classification (docs/contract.md#classification), numba.

:func:`shade_sample` is inlined into the ray walk (:mod:`cluster.node.cpu.ray`)
when ``ipar[I_INTERP]`` is set. Per sample, shared by every set:

- the 8 neighbours' scalar indices span ``a..b``; ``anya[a * 256 + b]`` says
  which sets have TF alpha anywhere in there (none: the sample is skipped);
- the blended index ``s`` (8 multiply-adds); then per set the TF read at ``s``
  (one row and its step, :func:`~cluster.node.cpu.simd.lerp4`); a set whose
  alpha is 0 there is skipped;
- once, for the first set that shows: the magnitude-weighted codebook normals
  of the 8 neighbours blended (one 4-wide multiply-add each; lane 3 blends
  the magnitude byte), one normalisation, ``n . L``, ``|n . V|``, ``n . H``.

Then per set: tone read at ``(n . L + 1) * 127.5``, G1/G2 at the blended
magnitude, the silhouette and the highlight in closed form, Pos and the two
passes as in the corners classification.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from cluster.node.cpu.layout import (
    C_TONE_NL,
    COLS,
    FASTMATH,
    IT_G,
    IT_LIGHTS,
    IT_NORMALS,
    IT_SET_COLS,
    S_SIL,
    T_INV_FADE,
    T_SHININESS,
    T_SIL_OPACITY,
    T_SPEC,
    T_SPEC_RGB,
    T_UNLIT_RGB,
    T_WIDTH,
)
from cluster.node.cpu.simd import fma4, ld, lerp4
from cluster.node.cpu.units import corr, depth_cue, pos_rgba
from cluster.style.palettes import MIN_NORMAL_LENGTH

_MIN_LENGTH2 = np.float32(MIN_NORMAL_LENGTH * MIN_NORMAL_LENGTH)


@njit(cache=True, fastmath=FASTMATH, inline="always")
def _entry(x):
    """A fractional table entry ``x`` in [0, 255] as (row, fraction): row <= 254."""
    i = min(int(x), 254)
    return i, x - np.float32(i)


@njit(cache=True, fastmath=FASTMATH, inline="always")
def _normal(v0, v1, v2, v3, v4, v5, v6, v7, w0, w1, w2, w3, w4, w5, w6, w7, itp):
    """The blended normal's (lit?, n . L, |n . V|, n . H) and the blended magnitude byte."""
    z32 = np.float32(0.0)
    acc = (z32, z32, z32, z32)
    acc = fma4(acc, w0 * np.float32((v0 >> 16) & 255), itp, IT_NORMALS + ((v0 >> 8) & 255) * 4)
    acc = fma4(acc, w1 * np.float32((v1 >> 16) & 255), itp, IT_NORMALS + ((v1 >> 8) & 255) * 4)
    acc = fma4(acc, w2 * np.float32((v2 >> 16) & 255), itp, IT_NORMALS + ((v2 >> 8) & 255) * 4)
    acc = fma4(acc, w3 * np.float32((v3 >> 16) & 255), itp, IT_NORMALS + ((v3 >> 8) & 255) * 4)
    acc = fma4(acc, w4 * np.float32((v4 >> 16) & 255), itp, IT_NORMALS + ((v4 >> 8) & 255) * 4)
    acc = fma4(acc, w5 * np.float32((v5 >> 16) & 255), itp, IT_NORMALS + ((v5 >> 8) & 255) * 4)
    acc = fma4(acc, w6 * np.float32((v6 >> 16) & 255), itp, IT_NORMALS + ((v6 >> 8) & 255) * 4)
    acc = fma4(acc, w7 * np.float32((v7 >> 16) & 255), itp, IT_NORMALS + ((v7 >> 8) & 255) * 4)
    gx, gy, gz, mag = acc
    length2 = gx * gx + gy * gy + gz * gz
    if not length2 >= _MIN_LENGTH2:
        return False, z32, z32, z32, mag
    inv = np.float32(1.0) / np.float32(math.sqrt(length2))
    gx, gy, gz = gx * inv, gy * inv, gz * inv
    b = IT_LIGHTS
    ndl = gx * ld(itp, b) + gy * ld(itp, b + 1) + gz * ld(itp, b + 2)
    ndv = gx * ld(itp, b + 4) + gy * ld(itp, b + 5) + gz * ld(itp, b + 6)
    ndh = gx * ld(itp, b + 8) + gy * ld(itp, b + 9) + gz * ld(itp, b + 10)
    return True, ndl, abs(ndv), ndh, mag


@njit(cache=True, fastmath=FASTMATH, inline="always")
def _highlight(ndh, strength, shininess):
    """``strength * max(0, n . H)^shininess`` (0 where either factor is)."""
    if ndh <= 0.0 or strength <= 0.0:
        return np.float32(0.0)
    return strength * np.float32(math.exp2(shininess * math.log2(ndh)))


@njit(cache=True, fastmath=FASTMATH, inline="always")
def shade_sample(
    v0, v1, v2, v3, v4, v5, v6, v7, wx, wy, wz, px, py, pz, depth_on, e,
    ar, ag, ab, aa, pal, pos, anya, setv, geo, itp,
):  # fmt: skip
    """``(ar, ag, ab, aa)`` with one sample's layers composited under them, and
    whether its 8 neighbours' index range let it be shaded (1) or skipped (0).

    ``v*``: the neighbours' packed voxels, ``w*`` the fractions of the sample
    in its cell, ``p*`` its world position.
    """
    s0, s1, s2, s3 = v0 & 255, v1 & 255, v2 & 255, v3 & 255
    s4, s5, s6, s7 = v4 & 255, v5 & 255, v6 & 255, v7 & 255
    lo = min(min(min(s0, s1), min(s2, s3)), min(min(s4, s5), min(s6, s7)))
    hi = max(max(max(s0, s1), max(s2, s3)), max(max(s4, s5), max(s6, s7)))
    sets = ld(anya, lo * 256 + hi)
    if sets == 0:
        return ar, ag, ab, aa, 0
    ux, uy, uz = 1.0 - wx, 1.0 - wy, 1.0 - wz
    w0 = np.float32(ux * uy * uz)
    w1 = np.float32(wx * uy * uz)
    w2 = np.float32(ux * wy * uz)
    w3 = np.float32(wx * wy * uz)
    w4 = np.float32(ux * uy * wz)
    w5 = np.float32(wx * uy * wz)
    w6 = np.float32(ux * wy * wz)
    w7 = np.float32(wx * wy * wz)
    s = (
        w0 * np.float32(s0) + w1 * np.float32(s1) + w2 * np.float32(s2) + w3 * np.float32(s3)
        + w4 * np.float32(s4) + w5 * np.float32(s5) + w6 * np.float32(s6) + w7 * np.float32(s7)
    )  # fmt: skip
    si, sf = _entry(min(max(s, np.float32(0.0)), np.float32(255.0)))
    dr, dg, db = depth_cue(geo, depth_on, px, py, pz)
    nsets = pal.shape[0]
    sets_base = IT_G + nsets * 256 * 4
    z32 = np.float32(0.0)
    one = np.float32(1.0)
    have = lit = False
    andv = ndh = z32
    ti = mi = 0
    tf = mf = z32
    for k in range(nsets - 1, -1, -1):
        if (sets >> k) & 1 == 0:
            continue  # no alpha anywhere in the neighbours' index range
        cr, cg, cb, ca = lerp4(pal, (k * 256 + si) * COLS, sf)
        if ca <= z32:
            continue  # every layer of this set is transparent here
        if not have:
            have = True
            lit, ndl, andv, ndh, mag = _normal(
                v0, v1, v2, v3, v4, v5, v6, v7, w0, w1, w2, w3, w4, w5, w6, w7, itp
            )
            ti, tf = _entry(min(max((ndl + one) * np.float32(127.5), z32), np.float32(255.0)))
            mi, mf = _entry(min(max(mag, z32), np.float32(255.0)))
        b = sets_base + k * IT_SET_COLS
        if lit:
            tr, tg, tb, _pad = lerp4(pal, (k * 256 + ti) * COLS + C_TONE_NL, tf)
            ramp = one - (andv - ld(itp, b + T_WIDTH)) * ld(itp, b + T_INV_FADE)
            sil = ld(itp, b + T_SIL_OPACITY) * min(max(ramp, z32), one)
            hl = _highlight(ndh, ld(itp, b + T_SPEC), ld(itp, b + T_SHININESS))
            sr = hl * ld(itp, b + T_SPEC_RGB)
            sg = hl * ld(itp, b + T_SPEC_RGB + 1)
            sb = hl * ld(itp, b + T_SPEC_RGB + 2)
        else:
            tr = ld(itp, b + T_UNLIT_RGB)
            tg = ld(itp, b + T_UNLIT_RGB + 1)
            tb = ld(itp, b + T_UNLIT_RGB + 2)
            sil = sr = sg = sb = z32
        g = IT_G + (k * 256 + mi) * 4
        g1 = ld(itp, g) + mf * ld(itp, g + 2)
        g2 = ld(itp, g + 1) + mf * ld(itp, g + 3)
        pr, pg, pb, pa = pos_rgba(pos, setv, k, px, py, pz)
        base_a = ca * pa
        a1 = corr(base_a * g1, e)
        am = corr(base_a * g2, e)
        a_s = corr(base_a * sil * g2, e)
        m = one - aa
        ar += m * (a_s * np.float32(setv[k, S_SIL]) + am * sr)
        ag += m * (a_s * np.float32(setv[k, S_SIL + 1]) + am * sg)
        ab += m * (a_s * np.float32(setv[k, S_SIL + 2]) + am * sb)
        aa += m * a_s
        m = one - aa
        ar += m * a1 * cr * tr * dr * pr
        ag += m * a1 * cg * tg * dg * pg
        ab += m * a1 * cb * tb * db * pb
        aa += m * a1
    return ar, ag, ab, aa, 1

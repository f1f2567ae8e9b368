"""One sample of the interpolated classification (docs/contract.md#classification), numba.

:func:`shade_sample` is inlined into the ray walk (:mod:`cluster.node.cpu.ray`)
when ``ipar[I_INTERP]`` is set. Per sample, shared by every set:

- the 8 neighbours' scalar indices span ``a..b``; ``anya[a * 256 + b]`` says
  which sets have TF alpha anywhere in there (none: the sample is skipped);
- the blended index ``s``; then per set the TF read at ``s`` (one row and its
  step, :func:`~cluster.node.cpu.simd.lerp4`); a set whose alpha is 0 there
  is skipped;
- once, for the first set that shows: the magnitude-weighted codebook normals
  of the 8 neighbours blended (one 4-wide multiply-add each; lane 3 blends
  the magnitude byte), one normalisation, ``n . L``, ``|n . V|``, ``n . H``.

Then per set: tone read at ``(n . L + 1) * 127.5`` (or, for a set with a lit
sphere, its table at the normal's eye-space ``(x, y)``: :mod:`~cluster.node.cpu.sphere`),
G1/G2 at the blended magnitude, the silhouette and the highlight in
closed form (the power by an inlined log2 / exp2: a library call would
spill every live register), Pos and the two passes as in the corners classification.

The tables come in as addresses (``arr.ctypes.data``), not arrays: numba
counts references to an array handed to an inlined function with a loop in
it, two atomic operations per array and sample.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from cluster.node.cpu.contours import blended_kv, contour, thickness
from cluster.node.cpu.layout import (
    C_TONE_NL,
    COLS,
    FASTMATH,
    IT_G,
    IT_LIGHTS,
    IT_NORMALS,
    IT_SET_COLS,
    N_SETV,
    S_SIL,
    T_INV_FADE,
    T_SHININESS,
    T_SIL_OPACITY,
    T_SPEC,
    T_SPEC_RGB,
    T_SPHERE,
    T_UNLIT_RGB,
    T_WIDTH,
    TF2D_ROWS,
)
from cluster.node.cpu.simd import (
    float_bits,
    float_of_bits,
    fma4,
    ld_f32,
    ld_f64,
    ld_u8,
    lerp4,
)
from cluster.node.cpu.sphere import sphere_at
from cluster.node.cpu.units import corr, depth_cue_at, pos_rgba_at
from cluster.style.normals import MIN_NORMAL_LENGTH

_MIN_LENGTH2 = np.float32(MIN_NORMAL_LENGTH * MIN_NORMAL_LENGTH)


@njit(cache=True, fastmath=FASTMATH, inline="always")
def _entry(x):
    """A fractional table entry ``x`` in [0, 255] as (row, fraction): row <= 254."""
    i = min(int(x), 254)
    return i, x - np.float32(i)


@njit(cache=True, fastmath=FASTMATH, inline="always")
def log2_unit(x):
    """``log2(x)`` of a float32 ``x`` in [1e-30, 1] (relative error below 1e-7)."""
    b = float_bits(x)
    e = np.float32(((b >> 23) & 255) - 127)
    m = float_of_bits((b & 0x007FFFFF) | 0x3F800000)  # x = m 2^e, m in [1, 2)
    if m > np.float32(1.4142135):
        m *= np.float32(0.5)
        e += np.float32(1.0)
    # log2 m = (2 / ln 2) atanh(t), t = (m - 1) / (m + 1), |t| <= 0.172
    t = (m - np.float32(1.0)) / (m + np.float32(1.0))
    t2 = t * t
    p = np.float32(0.41219858) * t2 + np.float32(0.57707802)
    p = p * t2 + np.float32(0.96179669)
    p = p * t2 + np.float32(2.8853901)
    return e + t * p


@njit(cache=True, fastmath=FASTMATH, inline="always")
def exp2_neg(y):
    """``2^y`` of a float32 ``y <= 0`` (0 below -126; relative error below 2e-7)."""
    if y < np.float32(-126.0):
        return np.float32(0.0)
    n = int(y - np.float32(0.5))  # round to nearest: y - n in [-0.5, 0.5]
    f = y - np.float32(n)
    p = np.float32(1.5403530e-4) * f + np.float32(1.3333558e-3)
    p = p * f + np.float32(9.6181291e-3)
    p = p * f + np.float32(5.5504109e-2)
    p = p * f + np.float32(2.4022651e-1)
    p = p * f + np.float32(6.9314718e-1)
    p = p * f + np.float32(1.0)
    return p * float_of_bits((n + 127) << 23)


@njit(cache=True, fastmath=FASTMATH, inline="always")
def highlight(ndh, strength, shininess):
    """``strength * max(0, n . H)^shininess`` (0 where either factor is)."""
    if ndh <= np.float32(1e-30) or strength <= np.float32(0.0):
        return np.float32(0.0)
    return strength * exp2_neg(shininess * log2_unit(min(ndh, np.float32(1.0))))


@njit(cache=True, fastmath=FASTMATH, inline="always")
def _normal(v0, v1, v2, v3, v4, v5, v6, v7, w0, w1, w2, w3, w4, w5, w6, w7, itp):
    """The blended normal's (lit?, n . L, |n . V|, n . H), the blended magnitude byte
    and the unit normal itself (0 when not lit)."""
    z32 = np.float32(0.0)
    a = (z32, z32, z32, z32)
    nb = itp + 4 * IT_NORMALS  # the codebook's rows, by address
    a = fma4(a, w0 * np.float32((v0 >> 16) & 255), nb, ((v0 >> 8) & 255) * 4)
    a = fma4(a, w1 * np.float32((v1 >> 16) & 255), nb, ((v1 >> 8) & 255) * 4)
    a = fma4(a, w2 * np.float32((v2 >> 16) & 255), nb, ((v2 >> 8) & 255) * 4)
    a = fma4(a, w3 * np.float32((v3 >> 16) & 255), nb, ((v3 >> 8) & 255) * 4)
    b = (z32, z32, z32, z32)
    b = fma4(b, w4 * np.float32((v4 >> 16) & 255), nb, ((v4 >> 8) & 255) * 4)
    b = fma4(b, w5 * np.float32((v5 >> 16) & 255), nb, ((v5 >> 8) & 255) * 4)
    b = fma4(b, w6 * np.float32((v6 >> 16) & 255), nb, ((v6 >> 8) & 255) * 4)
    b = fma4(b, w7 * np.float32((v7 >> 16) & 255), nb, ((v7 >> 8) & 255) * 4)
    gx, gy, gz, mag = a[0] + b[0], a[1] + b[1], a[2] + b[2], a[3] + b[3]
    length2 = gx * gx + gy * gy + gz * gz
    if not length2 >= _MIN_LENGTH2:
        return False, z32, z32, z32, mag, z32, z32, z32
    inv = np.float32(1.0) / np.sqrt(length2)
    gx, gy, gz = gx * inv, gy * inv, gz * inv
    lb = IT_LIGHTS
    ndl = gx * ld_f32(itp, lb) + gy * ld_f32(itp, lb + 1) + gz * ld_f32(itp, lb + 2)
    ndv = gx * ld_f32(itp, lb + 4) + gy * ld_f32(itp, lb + 5) + gz * ld_f32(itp, lb + 6)
    ndh = gx * ld_f32(itp, lb + 8) + gy * ld_f32(itp, lb + 9) + gz * ld_f32(itp, lb + 10)
    return True, ndl, abs(ndv), ndh, mag, gx, gy, gz


@njit(cache=True, fastmath=FASTMATH, inline="always")
def shade_sample(
    v0, v1, v2, v3, v4, v5, v6, v7, wx, wy, wz, px, py, pz, depth_on, e,
    ar, ag, ab, aa, nsets, pal, pos, anya, setv, geo, itp, tf2, cont,
):  # fmt: skip
    """``(ar, ag, ab, aa)`` with one sample's layers composited under them, and
    whether its 8 neighbours' index range let it be shaded (1) or skipped (0).

    ``v*``: the neighbours' packed voxels, ``w*`` the fractions of the sample
    in its cell, ``p*`` its world position; ``pal`` ... ``itp``: the tables'
    addresses (``nsets`` sets); ``tf2``: the 2-D TF's table (0: none), read
    bilinearly at the blended index and magnitude; ``cont``: the curvature
    contours' table and texels (0, 0: none), the first neighbour's texel and
    the steps to the others (one tuple: a call of more than 30 arguments is
    compiled as ``f(*args)``, which numba cannot inline).
    """
    ctab, curv, ci, cx, cy, cz = cont
    s0, s1, s2, s3 = v0 & 255, v1 & 255, v2 & 255, v3 & 255
    s4, s5, s6, s7 = v4 & 255, v5 & 255, v6 & 255, v7 & 255
    lo = min(min(min(s0, s1), min(s2, s3)), min(min(s4, s5), min(s6, s7)))
    hi = max(max(max(s0, s1), max(s2, s3)), max(max(s4, s5), max(s6, s7)))
    sets = ld_u8(anya, lo * 256 + hi)
    if sets == 0:
        return ar, ag, ab, aa, 0
    one = np.float32(1.0)
    fx, fy, fz = np.float32(wx), np.float32(wy), np.float32(wz)
    ux, uy, uz = one - fx, one - fy, one - fz
    uyz, fyz, uyfz, fyuz = uy * uz, fy * fz, uy * fz, fy * uz
    w0, w1, w2, w3 = ux * uyz, fx * uyz, ux * fyuz, fx * fyuz
    w4, w5, w6, w7 = ux * uyfz, fx * uyfz, ux * fyz, fx * fyz
    f32 = np.float32
    s = ((w0 * f32(s0) + w1 * f32(s1)) + (w2 * f32(s2) + w3 * f32(s3))) + (
        (w4 * f32(s4) + w5 * f32(s5)) + (w6 * f32(s6) + w7 * f32(s7))
    )
    si, sf = _entry(min(max(s, np.float32(0.0)), np.float32(255.0)))
    tj = 0
    tfy = np.float32(0.0)
    if tf2 != 0:
        mb = (
            (w0 * f32((v0 >> 16) & 255) + w1 * f32((v1 >> 16) & 255))
            + (w2 * f32((v2 >> 16) & 255) + w3 * f32((v3 >> 16) & 255))
        ) + (
            (w4 * f32((v4 >> 16) & 255) + w5 * f32((v5 >> 16) & 255))
            + (w6 * f32((v6 >> 16) & 255) + w7 * f32((v7 >> 16) & 255))
        )
        top = f32(TF2D_ROWS - 1)
        y = min(max(mb * f32((TF2D_ROWS - 1) / 255.0), f32(0.0)), top)
        tj = min(int(y), TF2D_ROWS - 2)
        tfy = y - f32(tj)
    sets_base = IT_G + nsets * 256 * 4
    z32 = np.float32(0.0)
    have = lit = False
    dr = dg = db = z32
    andv = ndh = nx = ny = nz = kv = z32
    ti = mi = 0
    tf = mf = z32
    for k in range(nsets - 1, -1, -1):
        if (sets >> k) & 1 == 0:
            continue  # no alpha anywhere in the neighbours' index range
        if tf2 != 0:
            r0 = ((k * 256 + si) * TF2D_ROWS + tj) * 4
            r1 = r0 + TF2D_ROWS * 4
            c = fma4((z32, z32, z32, z32), (one - sf) * (one - tfy), tf2, r0)
            c = fma4(c, (one - sf) * tfy, tf2, r0 + 4)
            c = fma4(c, sf * (one - tfy), tf2, r1)
            cr, cg, cb, ca = fma4(c, sf * tfy, tf2, r1 + 4)
        else:
            cr, cg, cb, ca = lerp4(pal, (k * 256 + si) * COLS, sf)
        if ca <= z32:
            continue  # every layer of this set is transparent here
        if not have:
            have = True
            dr, dg, db = depth_cue_at(geo, depth_on, px, py, pz)
            lit, ndl, andv, ndh, mag, nx, ny, nz = _normal(
                v0, v1, v2, v3, v4, v5, v6, v7, w0, w1, w2, w3, w4, w5, w6, w7, itp
            )
            ti, tf = _entry(min(max((ndl + one) * np.float32(127.5), z32), np.float32(255.0)))
            mi, mf = _entry(min(max(mag, z32), np.float32(255.0)))
            if ctab != 0:  # curvature contours: the neighbours' kv, blended once
                kv = blended_kv(
                    curv, ctab, ci, cx, cy, cz, v0, v1, v2, v3, v4, v5, v6, v7, wx, wy, wz
                )
        b = sets_base + k * IT_SET_COLS
        if lit:
            if ld_f32(itp, b + T_SPHERE) > z32:  # a lit sphere instead of the tone
                tr, tg, tb = sphere_at(itp, sets_base + nsets * IT_SET_COLS, k, nx, ny, nz)
            else:
                tr, tg, tb, _pad = lerp4(pal, (k * 256 + ti) * COLS + C_TONE_NL, tf)
            ramp = one - (andv - ld_f32(itp, b + T_WIDTH)) * ld_f32(itp, b + T_INV_FADE)
            sil = ld_f32(itp, b + T_SIL_OPACITY) * min(max(ramp, z32), one)
            if ctab != 0 and thickness(ctab, k) > z32:  # curvature contours
                sil = contour(ctab, k, andv, kv, px, py, pz)
            hl = highlight(ndh, ld_f32(itp, b + T_SPEC), ld_f32(itp, b + T_SHININESS))
            sr = hl * ld_f32(itp, b + T_SPEC_RGB)
            sg = hl * ld_f32(itp, b + T_SPEC_RGB + 1)
            sb = hl * ld_f32(itp, b + T_SPEC_RGB + 2)
        else:
            tr = ld_f32(itp, b + T_UNLIT_RGB)
            tg = ld_f32(itp, b + T_UNLIT_RGB + 1)
            tb = ld_f32(itp, b + T_UNLIT_RGB + 2)
            sil = sr = sg = sb = z32
        g = IT_G + (k * 256 + mi) * 4
        g1 = ld_f32(itp, g) + mf * ld_f32(itp, g + 2)
        g2 = ld_f32(itp, g + 1) + mf * ld_f32(itp, g + 3)
        pr, pg, pb, pa = pos_rgba_at(pos, setv, k, px, py, pz)
        base_a = ca * pa
        a1 = corr(base_a * g1, e)
        am = corr(base_a * g2, e)
        a_s = corr(base_a * sil * g2, e)
        sc = k * N_SETV + S_SIL
        m = one - aa
        ar += m * (a_s * np.float32(ld_f64(setv, sc)) + am * sr)
        ag += m * (a_s * np.float32(ld_f64(setv, sc + 1)) + am * sg)
        ab += m * (a_s * np.float32(ld_f64(setv, sc + 2)) + am * sb)
        aa += m * a_s
        m = one - aa
        ar += m * a1 * cr * tr * dr * pr
        ag += m * a1 * cg * tg * dg * pg
        ab += m * a1 * cb * tb * db * pb
        aa += m * a1
    return ar, ag, ab, aa, 1

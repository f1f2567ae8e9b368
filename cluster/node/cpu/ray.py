"""One ray of the CPU caster: its owned samples, shaded and composited (numba).

The sample contract is the GL shader's and the reference's
(docs/contract.md#rendering-model, #sampling): samples where the ray crosses
the global planes ``dot(p, forward) = (n + j) * ds``, kept where the brick
owns them (``lo <= p < hi``, ``<=`` on the volume's outer upper faces) and
inside every clip plane, post-classified (palette at the 8 texel neighbours,
then a trilinear blend, unit by unit), opacity corrected
(:func:`cluster.style.opacity.correct_opacity`), composited front to back
until the ray is opaque. Empty space is jumped with the per-block distance
field, as the shader does.

Geometry (ray, sample position, ownership, texel coordinates) is float64, so
the kept samples are the numpy reference's up to the last bit of a fused
multiply-add; palettes and shading are float32.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from cluster.node.cpu.contours import addresses, corners_sil, thickness
from cluster.node.cpu.interpolated import shade_sample
from cluster.node.cpu.layout import (
    C_DIR,
    C_MAG,
    COLS,
    FASTMATH,
    G_CORR,
    G_DS,
    G_FAR,
    G_FWD,
    G_HIT,
    G_INV_STEP,
    G_NEAR,
    G_ORIGIN,
    G_OWN_HI,
    G_OWN_LO,
    G_RADIUS,
    G_STEP,
    G_STOP,
    G_VIEW,
    G_WALK_HI,
    G_WALK_LO,
    I_DEPTH,
    I_DIM,
    I_HI_INCL,
    I_NB,
    I_PERSP,
    I_SHIFT,
    I_TF2D,
    I_UNCLAMPED,
    POS_COLS,
    S_AXIS,
    S_POS,
    S_POS_ON,
    S_SIL,
)
from cluster.node.cpu.simd import fma4, fma8, ld
from cluster.node.cpu.slabs import depth_lattice, ray_lattice, slab
from cluster.node.cpu.tf2d import SET_BYTES as TF2D_SET_BYTES
from cluster.node.cpu.tf2d import corners_tf
from cluster.node.cpu.units import corr as _corr


@njit(cache=True, fastmath=FASTMATH, inline="always")
def _corner(pal, base, v, w, accd, accm):
    """``accd``, ``accm`` plus ``w`` times the direction and magnitude groups of voxel ``v``."""
    accd = fma8(accd, w, pal, base + ((v >> 8) & 255) * COLS + C_DIR)
    accm = fma4(accm, w, pal, base + ((v >> 16) & 255) * COLS + C_MAG)
    return accd, accm


@njit(cache=True, fastmath=FASTMATH)
def shade_ray(
    out, row, col, ox, oy, oz, dx, dy, dz, jit, d_lo, d_hi,
    vox, dist, pal, pos, anya, setv, geo, ipar, clip, itp,
):  # fmt: skip
    """Composite one ray's owned samples into ``out[row, col]``, classified at the corners
    (``itp``: the 2-D TF's table when ``ipar[I_TF2D]`` says so).

    ``[d_lo, d_hi]`` bounds ``dot(p, forward)`` of the occupied space on this
    ray (:func:`cluster.node.cpu.kernels.depth_bounds`). Returns the ray's work
    counts: (lattice steps, empty-cube jumps, samples whose 8 texels were read,
    samples shaded).
    """
    return _march(
        out, row, col, ox, oy, oz, dx, dy, dz, jit, d_lo, d_hi,
        vox, dist, pal, pos, anya, setv, geo, ipar, clip, itp, False, 0,
    )  # fmt: skip


@njit(cache=True, fastmath=FASTMATH)
def shade_ray_plain(
    out, row, col, ox, oy, oz, dx, dy, dz, jit, d_lo, d_hi,
    vox, dist, pal, pos, anya, setv, geo, ipar, clip, itp,
):  # fmt: skip
    """:func:`shade_ray` for a frame without a 2-D TF, contours or a depth channel,
    compiled without them (their branches cost such a frame 8-10 %: docs/performance.md)."""
    return _march(
        out, row, col, ox, oy, oz, dx, dy, dz, jit, d_lo, d_hi,
        vox, dist, pal, pos, anya, setv, geo, ipar, clip, itp, False, 1,
    )  # fmt: skip


@njit(cache=True, fastmath=FASTMATH)
def shade_ray_contours(
    out, row, col, ox, oy, oz, dx, dy, dz, jit, d_lo, d_hi,
    vox, dist, pal, pos, anya, setv, geo, ipar, clip, itp,
):  # fmt: skip
    """:func:`shade_ray` for a frame with contours but no 2-D TF or depth channel."""
    return _march(
        out, row, col, ox, oy, oz, dx, dy, dz, jit, d_lo, d_hi,
        vox, dist, pal, pos, anya, setv, geo, ipar, clip, itp, False, 2,
    )  # fmt: skip


@njit(cache=True, fastmath=FASTMATH)
def shade_ray_interpolated(
    out, row, col, ox, oy, oz, dx, dy, dz, jit, d_lo, d_hi,
    vox, dist, pal, pos, anya, setv, geo, ipar, clip, itp,
):  # fmt: skip
    """:func:`shade_ray` in the interpolated classification
    (:func:`cluster.node.cpu.interpolated.shade_sample`; its tables in ``pal``,
    ``anya`` and ``itp``: :func:`cluster.node.cpu.tables.interpolated_tables`)."""
    return _march(
        out, row, col, ox, oy, oz, dx, dy, dz, jit, d_lo, d_hi,
        vox, dist, pal, pos, anya, setv, geo, ipar, clip, itp, True, 0,
    )  # fmt: skip


@njit(cache=True, fastmath=FASTMATH, inline="always")
def _march(
    out, row, col, ox, oy, oz, dx, dy, dz, jit, d_lo, d_hi,
    vox, dist, pal, pos, anya, setv, geo, ipar, clip, itp, interp, lean,
):  # fmt: skip
    """The entry points' walk; ``interp`` and ``lean`` (constants in each) pick the
    classification and the features compiled in (``lean`` 0: all; 1: no 2-D TF,
    contours or depth channel (the halo's); 2: contours only)."""
    ds = geo[G_DS]
    e = geo[G_CORR]
    r = geo[G_RADIUS]
    stop = geo[G_STOP]
    hit_a, found, first = geo[G_HIT], False, 0  # the depth (cluster.style.halo)
    persp = ipar[I_PERSP] != 0
    mx, my, mz = dx != 0.0, dy != 0.0, dz != 0.0
    ix = 1.0 / dx if mx else 0.0
    iy = 1.0 / dy if my else 0.0
    iz = 1.0 / dz if mz else 0.0
    lox, loy, loz = geo[G_OWN_LO], geo[G_OWN_LO + 1], geo[G_OWN_LO + 2]
    hix, hiy, hiz = geo[G_OWN_HI], geo[G_OWN_HI + 1], geo[G_OWN_HI + 2]
    # Far more than a sample position's rounding, per axis: a ray nearly parallel
    # to a face crosses it long before (or after) its computed positions do.
    eps_x = 1e-9 * (1.0 + max(abs(lox), abs(hix)))
    eps_y = 1e-9 * (1.0 + max(abs(loy), abs(hiy)))
    eps_z = 1e-9 * (1.0 + max(abs(loz), abs(hiz)))
    # The walk: the walk box grown by that much, so the per-sample test (on
    # the computed positions, as the reference's) decides at its faces.
    t0, t1 = slab(
        ox, oy, oz, ix, iy, iz, mx, my, mz,
        geo[G_WALK_LO] - eps_x, geo[G_WALK_LO + 1] - eps_y, geo[G_WALK_LO + 2] - eps_z,
        geo[G_WALK_HI] + eps_x, geo[G_WALK_HI + 1] + eps_y, geo[G_WALK_HI + 2] + eps_z,
    )  # fmt: skip
    # [s0, s1]: where every sample is owned and inside every clip plane for sure:
    # the owned box and the planes pulled in by that much (never a ray in a face).
    s0, s1 = slab(
        ox, oy, oz, ix, iy, iz, mx, my, mz,
        lox + eps_x, loy + eps_y, loz + eps_z, hix - eps_x, hiy - eps_y, hiz - eps_z,
    )  # fmt: skip
    if persp:
        t0 = max(t0, 0.0)
        s0 = max(s0, 0.0)
    for c in range(clip.shape[0]):
        # Keep n . p <= d; narrow the walk, the exact test is per sample below.
        nd = clip[c, 0] * dx + clip[c, 1] * dy + clip[c, 2] * dz
        no = clip[c, 0] * ox + clip[c, 1] * oy + clip[c, 2] * oz
        inner = clip[c, 3] - 1e-9 * (1.0 + abs(clip[c, 3]) + abs(no))
        if nd > 0.0:
            t1 = min(t1, (clip[c, 3] - no) / nd)
            s1 = min(s1, (inner - no) / nd)
        elif nd < 0.0:
            t0 = max(t0, (clip[c, 3] - no) / nd)
            s0 = max(s0, (inner - no) / nd)
        elif no > clip[c, 3]:
            return 0, 0, 0, 0
        elif no > inner:
            s0, s1 = 1.0, 0.0
    if not t0 <= t1:
        return 0, 0, 0, 0
    fx, fy, fz = geo[G_FWD], geo[G_FWD + 1], geo[G_FWD + 2]
    of = ox * fx + oy * fy + oz * fz
    df = dx * fx + dy * fy + dz * fz
    inv_df = 1.0 / df
    inv_ds = 1.0 / ds
    n = int(math.ceil(ray_lattice(of, t0, df, inv_ds, jit))) - 1
    n_end = int(math.floor(ray_lattice(of, t1, df, inv_ds, jit))) + 1
    # Only where something is occupied (the lattice number is dot(p, forward) / ds).
    n = max(n, int(math.floor(depth_lattice(d_lo, inv_ds, jit))) - 1)
    n_end = min(n_end, int(math.ceil(depth_lattice(d_hi, inv_ds, jit))) + 1)
    # Samples n with safe_lo <= n <= safe_hi lie inside [s0, s1] with a
    # lattice plane to spare on either side: no per-sample test.
    safe_lo = int(math.ceil(ray_lattice(of, max(s0, t0), df, inv_ds, jit))) + 1
    safe_hi = int(math.floor(ray_lattice(of, min(s1, t1), df, inv_ds, jit))) - 1
    nx, ny, nz = ipar[I_DIM], ipar[I_DIM + 1], ipar[I_DIM + 2]
    nxy = nx * ny
    nbx, nby, nbz = ipar[I_NB], ipar[I_NB + 1], ipar[I_NB + 2]
    shift = ipar[I_SHIFT]
    bsize = 1 << shift
    hx, hy, hz = ipar[I_HI_INCL] != 0, ipar[I_HI_INCL + 1] != 0, ipar[I_HI_INCL + 2] != 0
    unclamped = ipar[I_UNCLAMPED] != 0
    orx, ory, orz = geo[G_ORIGIN], geo[G_ORIGIN + 1], geo[G_ORIGIN + 2]
    isx, isy, isz = geo[G_INV_STEP], geo[G_INV_STEP + 1], geo[G_INV_STEP + 2]
    stx, sty, stz = geo[G_STEP], geo[G_STEP + 1], geo[G_STEP + 2]
    # Depth cue: colour near + (far - near) * z, z = clamp(p . view / (2 r) + 1/2).
    i2r = 0.5 / r
    vdx, vdy, vdz = geo[G_VIEW] * i2r, geo[G_VIEW + 1] * i2r, geo[G_VIEW + 2] * i2r
    near_r, near_g, near_b = geo[G_NEAR], geo[G_NEAR + 1], geo[G_NEAR + 2]
    span_r, span_g, span_b = geo[G_FAR] - near_r, geo[G_FAR + 1] - near_g, geo[G_FAR + 2] - near_b
    depth_on = ipar[I_DEPTH] != 0
    nsets = pal.shape[0]
    # (the interpolated sample reads the tables by address: see its module)
    a_pal, a_pos, a_anya = pal.ctypes.data, pos.ctypes.data, anya.ctypes.data
    a_setv, a_geo, a_itp = setv.ctypes.data, geo.ctypes.data, itp.ctypes.data
    # the 2-D TF's rows by address (0: none)
    a_tf2 = a_itp + 4 * (ipar[I_TF2D] - 1) if ipar[I_TF2D] > 0 and lean == 0 else 0
    # (int64 zeros: literal ones would compile the contour code again for that type)
    a_curv, a_ctab = (np.int64(0), np.int64(0)) if lean == 1 else addresses(ipar)
    z32 = np.float32(0.0)
    ar = ag = ab = aa = z32
    steps = jumps = reads = shaded = 0
    last_block = -1
    n_prev = n - 2
    plane = ds * inv_df  # ray parameter from one plane to the next
    step_x, step_y, step_z = plane * dx, plane * dy, plane * dz
    step_tx, step_ty, step_tz = step_x * isx, step_y * isy, step_z * isz
    px = py = pz = tx = ty = tz = t = 0.0
    while n <= n_end:
        steps += 1
        if n == n_prev + 1 and safe_lo < n <= safe_hi:
            # The next plane after one inside the safe range: a step along the ray
            # (its rounding, ~1e-16 of a texel per step, moves no ownership).
            px += step_x
            py += step_y
            pz += step_z
            tx += step_tx
            ty += step_ty
            tz += step_tz
        else:
            # p from n afresh: neighbouring bricks classify shared-face samples alike.
            t = ((n + jit) * ds - of) * inv_df
            px = ox + t * dx
            py = oy + t * dy
            pz = oz + t * dz
            tx = (px - orx) * isx
            ty = (py - ory) * isy
            tz = (pz - orz) * isz
        n_prev = n
        if n < safe_lo or n > safe_hi:
            if (
                px < lox
                or py < loy
                or pz < loz
                or px > hix
                or py > hiy
                or pz > hiz
                or (px == hix and not hx)
                or (py == hiy and not hy)
                or (pz == hiz and not hz)
                or (persp and t < 0.0)
            ):
                n += 1
                continue
            clipped = False
            for c in range(clip.shape[0]):
                if clip[c, 0] * px + clip[c, 1] * py + clip[c, 2] * pz > clip[c, 3]:
                    clipped = True
            if clipped:
                n += 1
                continue
        flx = math.floor(tx)
        fly = math.floor(ty)
        flz = math.floor(tz)
        inside = unclamped and safe_lo <= n <= safe_hi  # owned: no clamps (layout.I_UNCLAMPED)
        x0, y0, z0 = int(flx), int(fly), int(flz)
        if not inside:
            x0, y0, z0 = min(max(x0, 0), nx - 1), min(max(y0, 0), ny - 1), min(max(z0, 0), nz - 1)
        bx = min(x0 >> shift, nbx - 1)
        by = min(y0 >> shift, nby - 1)
        bz = min(z0 >> shift, nbz - 1)
        block = (bz * nby + by) * nbx + bx
        if block != last_block:
            empty = ld(dist, block)
            if empty > 0:
                # Inside an empty cube of blocks: jump to the first lattice plane at
                # or past its exit (the cube pulled in by eps: a ray nearly parallel
                # to its face leaves it no later than its computed positions do).
                rr = empty - 1
                _, t_exit = slab(
                    ox, oy, oz, ix, iy, iz, mx, my, mz,
                    orx + ((bx - rr) * bsize) * stx + eps_x,
                    ory + ((by - rr) * bsize) * sty + eps_y,
                    orz + ((bz - rr) * bsize) * stz + eps_z,
                    orx + ((bx + rr + 1) * bsize) * stx - eps_x,
                    ory + ((by + rr + 1) * bsize) * sty - eps_y,
                    orz + ((bz + rr + 1) * bsize) * stz - eps_z,
                )  # fmt: skip
                # (a hair early: rounding must never land past a visible sample)
                n = max(n + 1, int(math.ceil(ray_lattice(of, t_exit, df, inv_ds, jit) - 1e-9)))
                jumps += 1
                continue
            last_block = block
        reads += 1
        wx = tx - flx
        wy = ty - fly
        wz = tz - flz
        i = (z0 * ny + y0) * nx + x0
        ox1, oy1, oz1 = 1, nx, nxy
        if not inside:
            ox1 = min(max(int(flx) + 1, 0), nx - 1) - x0
            oy1 = (min(max(int(fly) + 1, 0), ny - 1) - y0) * nx
            oz1 = (min(max(int(flz) + 1, 0), nz - 1) - z0) * nxy
        cont = (a_ctab, a_curv, i, ox1, oy1, oz1)
        v0 = ld(vox, i)
        v1 = ld(vox, i + ox1)
        v2 = ld(vox, i + oy1)
        v3 = ld(vox, i + oy1 + ox1)
        v4 = ld(vox, i + oz1)
        v5 = ld(vox, i + oz1 + ox1)
        v6 = ld(vox, i + oz1 + oy1)
        v7 = ld(vox, i + oz1 + oy1 + ox1)
        aa0 = aa
        if interp:
            ar, ag, ab, aa, hit = shade_sample(
                v0, v1, v2, v3, v4, v5, v6, v7, wx, wy, wz, px, py, pz, depth_on, e,
                ar, ag, ab, aa, nsets, a_pal, a_pos, a_anya, a_setv, a_geo, a_itp, a_tf2, cont,
            )  # fmt: skip
            shaded += hit
        else:
            # Which sets have alpha at any of the 8 scalar indices (bit k: set k);
            # none: nothing to shade.
            sets = (
                ld(anya, v0 & 255) | ld(anya, v1 & 255) | ld(anya, v2 & 255) | ld(anya, v3 & 255)
                | ld(anya, v4 & 255) | ld(anya, v5 & 255) | ld(anya, v6 & 255) | ld(anya, v7 & 255)
            )  # fmt: skip
            if sets == 0:
                n += 1
                continue
            shaded += 1
            ux, uy, uz = 1.0 - wx, 1.0 - wy, 1.0 - wz
            w0 = np.float32(ux * uy * uz)
            w1 = np.float32(wx * uy * uz)
            w2 = np.float32(ux * wy * uz)
            w3 = np.float32(wx * wy * uz)
            w4 = np.float32(ux * uy * wz)
            w5 = np.float32(wx * uy * wz)
            w6 = np.float32(ux * wy * wz)
            w7 = np.float32(wx * wy * wz)
            if depth_on:
                z = min(max(px * vdx + py * vdy + pz * vdz + 0.5, 0.0), 1.0)
                dr = np.float32(near_r + span_r * z)
                dg = np.float32(near_g + span_g * z)
                db = np.float32(near_b + span_b * z)
            else:
                dr, dg, db = np.float32(near_r), np.float32(near_g), np.float32(near_b)
            # Layers of one sample, front first: P2_K, P1_K, ..., P2_1, P1_1.
            for k in range(nsets - 1, -1, -1):
                if (sets >> k) & 1 == 0:
                    continue  # no alpha at any corner: every layer of this set is clear
                base = k * 256 * COLS
                acct = (z32, z32, z32, z32)
                if a_tf2 != 0:  # 2-D TF: each corner's (index, magnitude row)
                    tb = a_tf2 + k * TF2D_SET_BYTES
                    acct = corners_tf(
                        tb, v0, v1, v2, v3, v4, v5, v6, v7, w0, w1, w2, w3, w4, w5, w6, w7
                    )
                else:
                    acct = fma4(acct, w0, pal, base + (v0 & 255) * COLS)
                    acct = fma4(acct, w1, pal, base + (v1 & 255) * COLS)
                    acct = fma4(acct, w2, pal, base + (v2 & 255) * COLS)
                    acct = fma4(acct, w3, pal, base + (v3 & 255) * COLS)
                    acct = fma4(acct, w4, pal, base + (v4 & 255) * COLS)
                    acct = fma4(acct, w5, pal, base + (v5 & 255) * COLS)
                    acct = fma4(acct, w6, pal, base + (v6 & 255) * COLS)
                    acct = fma4(acct, w7, pal, base + (v7 & 255) * COLS)
                cr, cg, cb, ca = acct
                if ca <= z32:
                    continue  # every layer of this set is transparent here
                accd = (z32, z32, z32, z32, z32, z32, z32, z32)
                accm = (z32, z32, z32, z32)
                accd, accm = _corner(pal, base, v0, w0, accd, accm)
                accd, accm = _corner(pal, base, v1, w1, accd, accm)
                accd, accm = _corner(pal, base, v2, w2, accd, accm)
                accd, accm = _corner(pal, base, v3, w3, accd, accm)
                accd, accm = _corner(pal, base, v4, w4, accd, accm)
                accd, accm = _corner(pal, base, v5, w5, accd, accm)
                accd, accm = _corner(pal, base, v6, w6, accd, accm)
                accd, accm = _corner(pal, base, v7, w7, accd, accm)
                tr, tg, tb, sil, sr, sg, sb, _pad = accd
                if a_curv != 0 and thickness(a_ctab, k) > z32:
                    vs, ws = (v0, v1, v2, v3, v4, v5, v6, v7), (w0, w1, w2, w3, w4, w5, w6, w7)
                    sil = corners_sil(cont, k, vs, ws, px, py, pz)
                g1, g2, _pad1, _pad2 = accm
                if setv[k, S_POS_ON] != 0.0:
                    # Pos(u): linear between the 256 entries at u = i / 255, clamped.
                    xq = px * setv[k, S_AXIS] + py * setv[k, S_AXIS + 1] + pz * setv[k, S_AXIS + 2]
                    xq = min(max(xq + 127.5, 0.0), 255.0)
                    q = min(int(xq), 254)
                    po = (k * 256 + q) * POS_COLS
                    pv = fma4((z32, z32, z32, z32), np.float32(1.0), pos, po)
                    pr, pg, pb, pa = fma4(pv, np.float32(xq - q), pos, po + 4)
                else:
                    pr = np.float32(setv[k, S_POS])
                    pg = np.float32(setv[k, S_POS + 1])
                    pb = np.float32(setv[k, S_POS + 2])
                    pa = np.float32(setv[k, S_POS + 3])
                base_a = ca * pa
                a1 = _corr(base_a * g1, e)
                am = _corr(base_a * g2, e)
                a_s = _corr(base_a * sil * g2, e)
                m = np.float32(1.0) - aa
                ar += m * (a_s * np.float32(setv[k, S_SIL]) + am * sr)
                ag += m * (a_s * np.float32(setv[k, S_SIL + 1]) + am * sg)
                ab += m * (a_s * np.float32(setv[k, S_SIL + 2]) + am * sb)
                aa += m * a_s
                m = np.float32(1.0) - aa
                ar += m * a1 * cr * tr * dr * pr
                ag += m * a1 * cg * tg * dg * pg
                ab += m * a1 * cb * tb * db * pb
                aa += m * a1
        if lean == 0 and not found and aa - aa0 > hit_a * (np.float32(1.0) - aa0):
            found, first = True, n  # the sample's own opacity is above hit_a
        n += 1
        if aa > stop:
            break
    out[row, col, 0] = ar
    out[row, col, 1] = ag
    out[row, col, 2] = ab
    out[row, col, 3] = aa
    if out.shape[2] > 4:  # the depth: dot(p, forward) of that sample (none: 3e38)
        out[row, col, 4] = (first + jit) * ds if found else 3.0e38
    return steps, jumps, reads, shaded

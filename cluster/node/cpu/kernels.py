"""Numba kernels of the CPU ray caster (:mod:`cluster.node.cpu.renderer`): a frame's calls.

::

    depth_bounds(bounds, boxes, geo, ipar)   per pixel: occupied depth range (super-block boxes)
    render_rect(out, counts, ...)            every ray of the brick's screen rectangle, in
                                             threads, each through ray.shade_ray
    pack_voxels(scalar, direction, magnitude) -> uint32 per voxel (once per brick)

All three let go of Python's lock while they run (``nogil``): a worker's step
reader thread (cluster/service/steps.py) packs the next step while this one renders.

numba caches each compiled kernel beside its module and checks only that
module's file, though a kernel here holds the compiled :mod:`~cluster.node.cpu.ray`,
:mod:`~cluster.node.cpu.simd` and :mod:`~cluster.node.cpu.layout` code and
:func:`cluster.style.opacity.correct_opacity` too: :mod:`~cluster.node.cpu.cache_guard`
drops the cache when any of them changed.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from cluster.node.cpu.layout import (
    FASTMATH,
    G_EYE,
    G_FWD,
    G_H,
    G_HALF_X,
    G_HALF_Y,
    G_RIGHT,
    G_UP,
    G_W,
    I_CURV,
    I_INTERP,
    I_PERSP,
    I_RECT,
    I_SEED,
    I_TF2D,
    I_THREADS,
)
from cluster.node.cpu.ray import (
    shade_ray,
    shade_ray_contours,
    shade_ray_interpolated,
    shade_ray_plain,
)


@njit(cache=True, inline="always")
def _jitter(px: int, py: int, seed: int) -> float:
    """:func:`cluster.style.sampling.jitter` of one pixel, in 32-bit steps held in int64."""
    if seed == 0:
        return 0.0
    m32 = 0xFFFFFFFF
    x = (px & 0xFFFF) | ((py & 0xFFFF) << 16)
    x ^= x >> 16
    x = (x * 0x7FEB352D) & m32
    x ^= x >> 15
    x = (x * 0x846CA68B) & m32
    x ^= x >> 16
    j = ((x >> 8) + seed * 10368890) & 0xFFFFFF
    return j / 16777216.0


@njit(cache=True, fastmath=FASTMATH, parallel=True, nogil=True)
def render_rect(out, counts, vox, dist, pal, pos, anya, setv, geo, ipar, clip, bounds, itp):
    """Cast every ray of the rectangle ``ipar[I_RECT:I_RECT+4]`` into ``out`` (h, w, 4).

    ``ipar[I_INTERP]`` picks the classification (per ray: the walks are
    compiled apart, corners three times: :func:`~cluster.node.cpu.ray.shade_ray_plain`
    for a frame without a 2-D TF, contours or depth channel, ``shade_ray_contours`` for one
    with contours only); ``itp`` holds the interpolated one's flat table.

    ``counts[row]`` gets the row's work counts (see :func:`cluster.node.cpu.ray.shade_ray`);
    ``bounds[row, col]`` is the pixel's occupied depth range (:func:`depth_bounds`;
    empty when lo > hi: the ray is not cast).

    Thread ``l`` of ``L`` takes rows ``l, l + L, l + 2 L, ...``: neighbouring
    rows cost about the same, so the threads finish together (numba's own
    split of a ``prange`` hands each thread a contiguous block of rows, and a
    block through the object costs far more than one past it).
    """
    h = ipar[I_RECT + 3]
    lanes = max(min(ipar[I_THREADS], h), 1)
    for lane in prange(lanes):
        for row in range(lane, h, lanes):
            _cast_row(
                out, counts, row, vox, dist, pal, pos, anya, setv, geo, ipar, clip, bounds, itp
            )


@njit(cache=True, fastmath=FASTMATH)
def _cast_row(out, counts, row, vox, dist, pal, pos, anya, setv, geo, ipar, clip, bounds, itp):
    """One row of :func:`render_rect`."""
    x0, y0, w = ipar[I_RECT], ipar[I_RECT + 1], ipar[I_RECT + 2]
    seed = ipar[I_SEED]
    width, height = geo[G_W], geo[G_H]
    hxw, hyw = geo[G_HALF_X], geo[G_HALF_Y]
    persp = ipar[I_PERSP] != 0
    interp = ipar[I_INTERP] != 0
    # corners without a 2-D TF or depth channel: a walk without them (and contours)
    lean = ipar[I_TF2D] == 0 and out.shape[2] == 4
    plain = lean and ipar[I_CURV] == 0
    ex, ey, ez = geo[G_EYE], geo[G_EYE + 1], geo[G_EYE + 2]
    fx, fy, fz = geo[G_FWD], geo[G_FWD + 1], geo[G_FWD + 2]
    rx, ry, rz = geo[G_RIGHT], geo[G_RIGHT + 1], geo[G_RIGHT + 2]
    ux, uy, uz = geo[G_UP], geo[G_UP + 1], geo[G_UP + 2]
    py = y0 + row
    ndy = 1.0 - (py + 0.5) / height * 2.0
    c0 = c1 = c2 = c3 = c4 = 0
    for col in range(w):
        d_lo, d_hi = bounds[row, col, 0], bounds[row, col, 1]
        if not d_lo <= d_hi:
            continue
        px = x0 + col
        ndx = (px + 0.5) / width * 2.0 - 1.0
        jit = _jitter(px, py, seed)
        # The reference's (cluster.style.camera.Camera.rays) arithmetic, step for step.
        if persp:
            a = ndx * hxw
            b = ndy * hyw
            dx = fx + a * rx + b * ux
            dy = fy + a * ry + b * uy
            dz = fz + a * rz + b * uz
            norm = math.sqrt(dx * dx + dy * dy + dz * dz)
            dx, dy, dz = dx / norm, dy / norm, dz / norm
            ox, oy, oz = ex, ey, ez
        else:
            a = ndx * hxw
            b = ndy * hyw
            ox = ex + a * rx + b * ux
            oy = ey + a * ry + b * uy
            oz = ez + a * rz + b * uz
            dx, dy, dz = fx, fy, fz
        if interp:
            k0, k1, k2, k3 = shade_ray_interpolated(
                out, row, col, ox, oy, oz, dx, dy, dz, jit, d_lo, d_hi,
                vox, dist, pal, pos, anya, setv, geo, ipar, clip, itp,
            )  # fmt: skip
        elif plain:
            k0, k1, k2, k3 = shade_ray_plain(
                out, row, col, ox, oy, oz, dx, dy, dz, jit, d_lo, d_hi,
                vox, dist, pal, pos, anya, setv, geo, ipar, clip, itp,
            )  # fmt: skip
        elif lean:
            k0, k1, k2, k3 = shade_ray_contours(
                out, row, col, ox, oy, oz, dx, dy, dz, jit, d_lo, d_hi,
                vox, dist, pal, pos, anya, setv, geo, ipar, clip, itp,
            )  # fmt: skip
        else:
            k0, k1, k2, k3 = shade_ray(
                out, row, col, ox, oy, oz, dx, dy, dz, jit, d_lo, d_hi,
                vox, dist, pal, pos, anya, setv, geo, ipar, clip, itp,
            )  # fmt: skip
        c0 += k0
        c1 += k1
        c2 += k2
        c3 += k3
        if k0 > 0:
            c4 += 1
    counts[row, 0] = c0
    counts[row, 1] = c1
    counts[row, 2] = c2
    counts[row, 3] = c3
    counts[row, 4] = c4


@njit(cache=True, fastmath=FASTMATH, parallel=True, nogil=True)
def depth_bounds(bounds, boxes, geo, ipar):
    """Per pixel of the rectangle, ``[min, max]`` of ``dot(p, forward)`` over the boxes it sees.

    ``boxes`` is ``(n, 6)`` world ``lo_xyz, hi_xyz`` (the occupied
    super-blocks, a texel wider on every side). A box widens the range of
    every pixel in the hull of its projected corners grown by a pixel (the
    whole rectangle when a corner is behind a perspective eye). Every sample
    in occupied space lies in some box and its ray's pixel sees that box, so
    a ray may start and end at its pixel's range; a pixel no box covers gets
    ``lo > hi``.
    """
    w, h = ipar[I_RECT + 2], ipar[I_RECT + 3]
    hulls = np.empty((boxes.shape[0], 6), np.float64)
    for j in prange(boxes.shape[0]):
        _project_box(hulls, j, boxes, geo, ipar)
    bands = max(min(ipar[I_THREADS] * 4, h), 1)
    for band in prange(bands):
        r_lo = band * h // bands
        r_hi = (band + 1) * h // bands  # rows [r_lo, r_hi) are this band's alone
        for rr in range(r_lo, r_hi):
            for cc in range(w):
                bounds[rr, cc, 0] = 1e300
                bounds[rr, cc, 1] = -1e300
        for j in range(hulls.shape[0]):
            dmin, dmax = hulls[j, 0], hulls[j, 1]
            c_lo, c_hi = int(hulls[j, 2]), int(hulls[j, 3])
            q_lo, q_hi = max(int(hulls[j, 4]), r_lo), min(int(hulls[j, 5]), r_hi - 1)
            for rr in range(q_lo, q_hi + 1):
                for cc in range(c_lo, c_hi + 1):
                    if dmin < bounds[rr, cc, 0]:
                        bounds[rr, cc, 0] = dmin
                    if dmax > bounds[rr, cc, 1]:
                        bounds[rr, cc, 1] = dmax


@njit(cache=True, fastmath=FASTMATH)
def _project_box(hulls, j, boxes, geo, ipar):
    """``hulls[j]``: box ``j``'s depth range and pixel hull in the rectangle
    (dmin, dmax, first and last column, first and last row)."""
    x0r, y0r, w, h = ipar[I_RECT], ipar[I_RECT + 1], ipar[I_RECT + 2], ipar[I_RECT + 3]
    persp = ipar[I_PERSP] != 0
    W, H = geo[G_W], geo[G_H]
    hx, hy = geo[G_HALF_X], geo[G_HALF_Y]
    ex, ey, ez = geo[G_EYE], geo[G_EYE + 1], geo[G_EYE + 2]
    fx, fy, fz = geo[G_FWD], geo[G_FWD + 1], geo[G_FWD + 2]
    rx, ry, rz = geo[G_RIGHT], geo[G_RIGHT + 1], geo[G_RIGHT + 2]
    ux, uy, uz = geo[G_UP], geo[G_UP + 1], geo[G_UP + 2]
    dmin, dmax = 1e300, -1e300
    sx0, sx1, sy0, sy1 = 1e300, -1e300, 1e300, -1e300
    behind = False
    for c in range(8):
        cx = boxes[j, 3] if c & 1 else boxes[j, 0]
        cy = boxes[j, 4] if c & 2 else boxes[j, 1]
        cz = boxes[j, 5] if c & 4 else boxes[j, 2]
        d = cx * fx + cy * fy + cz * fz
        dmin = min(dmin, d)
        dmax = max(dmax, d)
        qx, qy, qz = cx - ex, cy - ey, cz - ez
        a = qx * rx + qy * ry + qz * rz
        b = qx * ux + qy * uy + qz * uz
        if persp:
            depth = qx * fx + qy * fy + qz * fz
            if depth <= 1e-9:
                behind = True
                continue
            a /= depth
            b /= depth
        sxp = (a / hx + 1.0) * 0.5 * W - 0.5
        syp = (1.0 - b / hy) * 0.5 * H - 0.5
        sx0 = min(sx0, sxp)
        sx1 = max(sx1, sxp)
        sy0 = min(sy0, syp)
        sy1 = max(sy1, syp)
    hulls[j, 0], hulls[j, 1] = dmin, dmax
    if behind:
        hulls[j, 2], hulls[j, 3], hulls[j, 4], hulls[j, 5] = 0, w - 1, 0, h - 1
    else:
        hulls[j, 2] = max(int(math.floor(max(sx0, -1e9))) - 1 - x0r, 0)
        hulls[j, 3] = min(int(math.ceil(min(sx1, 1e9))) + 1 - x0r, w - 1)
        hulls[j, 4] = max(int(math.floor(max(sy0, -1e9))) - 1 - y0r, 0)
        hulls[j, 5] = min(int(math.ceil(min(sy1, 1e9))) + 1 - y0r, h - 1)


@njit(cache=True, nogil=True)
def pack_voxels(scalar, direction, magnitude):
    """``scalar | direction << 8 | magnitude << 16`` per voxel, uint32 ``(z, y, x)``."""
    out = np.empty(scalar.shape, np.uint32)
    for z in range(scalar.shape[0]):
        for y in range(scalar.shape[1]):
            for x in range(scalar.shape[2]):
                out[z, y, x] = (
                    np.uint32(scalar[z, y, x])
                    | (np.uint32(direction[z, y, x]) << np.uint32(8))
                    | (np.uint32(magnitude[z, y, x]) << np.uint32(16))
                )
    return out

"""The ray loop of :mod:`cluster.reference.continuous` compiled with numba.

The continuous interpolated model at every sample of the plane lattice: the
trilinear value, the trilinear gradient vector (normalised by the volume's
magnitude scale) and the trilinear magnitude of the input's own voxels, in
float64; each unit evaluated on its own curve (the TF at the value or at the
fractional Lloyd-Max index, the tone keys at ``n . L``, the gradient curves at
the magnitude, the silhouette and highlight in closed form); then the passes,
the opacity correction (:func:`cluster.style.opacity.correct_opacity`,
compiled in) and front-to-back ``over``. One ray per loop iteration.
``tests/reference/test_reference_continuous.py`` checks it against the numpy
loop of :mod:`~cluster.reference.continuous`.

Curves arrive as ``(K, P, 1 + c)`` point arrays, each set's curve padded to P
points by repeating its last point (zero-width steps to the same value change
nothing), evaluated as :func:`cluster.style.palettes.piecewise_many` does:
clamped ends, the right-hand value at a step.
"""

# mypy: disable-error-code="no-any-return,no-untyped-def"
# (numba kernels: the types are numba's, inferred at compile time)

from __future__ import annotations

import math

import numba
import numpy as np

from cluster import numba_cache
from cluster.style.opacity import correct_opacity

# numba checks a cached kernel against this file only: drop this module's cache
# when a module it compiles from (correct_opacity) changed, before any kernel runs.
numba_cache.drop_stale(__name__)

_corr = numba.njit(inline="always")(correct_opacity)
#: Below exp(-700) (1e-304) a highlight is 0: no denormals (they cost ~50x on x86).
_LOG_TINY = -700.0


@numba.njit(inline="always")
def _segment(pts, k, x):
    """Segment index and weight of ``x`` on set ``k``'s curve (piecewise_many's rule)."""
    n = pts.shape[1]
    count = 0
    for j in range(n):
        if pts[k, j, 0] <= x:
            count += 1
    i = min(max(count - 1, 0), n - 2)
    x0 = pts[k, i, 0]
    x1 = pts[k, i + 1, 0]
    if x1 > x0:
        w = (x - x0) / (x1 - x0)
    else:
        w = 1.0 if x >= x1 else 0.0
    return i, min(max(w, 0.0), 1.0)


@numba.njit(inline="always")
def _at(pts, k, i, w, c):
    lo = pts[k, i, 1 + c]
    return lo + w * (pts[k, i + 1, 1 + c] - lo)


@numba.njit(inline="always")
def _silhouette(s, width, fade, opacity):
    """:func:`cluster.style.palettes.silhouette_curve` at one ``s``."""
    if s <= width:
        return opacity
    if fade > 0.0:
        return opacity * min(max(1.0 - (s - width) / fade, 0.0), 1.0)
    return 0.0


@numba.njit(inline="always")
def _lobe(ndh, shininess):
    if ndh <= 0.0:
        return 0.0
    x = shininess * math.log(ndh)
    return math.exp(x) if x > _LOG_TINY else 0.0


@numba.njit(inline="always")
def _ray_span(o, d, r, box_lo, box_hi):
    """Ray parameters ``[t0, t1]`` inside the box (t0 > t1: it misses)."""
    t0, t1 = -np.inf, np.inf
    for a in range(3):
        if d[r, a] == 0.0:
            if o[r, a] < box_lo[a] or o[r, a] > box_hi[a]:
                return 1.0, 0.0
            continue
        ta = (box_lo[a] - o[r, a]) / d[r, a]
        tb = (box_hi[a] - o[r, a]) / d[r, a]
        t0 = max(t0, min(ta, tb))
        t1 = min(t1, max(ta, tb))
    return t0, t1


@numba.njit(parallel=True, cache=True)
def march_continuous(  # noqa: PLR0913, PLR0915 - a kernel takes its tables flat
    o, d, fwd, ds, n_first, n_last, lo, hi, box_lo, box_hi,
    origin, step, full_xyz, offset, cells_lo, cells_hi, value, gvec, mag,
    levels, index_space, tf, tone, g1, g2, sil, spec, spec_color, lights, min_length,
    pos, pos_axis, sil_color, depth_near, depth_far, view_dir, radius, e, eps,
):  # fmt: skip
    n_rays = o.shape[0]
    k_sets = tf.shape[0]
    ramp = np.arange(256.0)
    out = np.zeros((n_rays, 4))
    for r in numba.prange(n_rays):
        t0, t1 = _ray_span(o, d, r, box_lo, box_hi)
        if t0 > t1:
            continue
        of = o[r, 0] * fwd[0] + o[r, 1] * fwd[1] + o[r, 2] * fwd[2]
        df = d[r, 0] * fwd[0] + d[r, 1] * fwd[1] + d[r, 2] * fwd[2]
        n_a = max(n_first, int(math.floor((of + t0 * df) / ds)) - 1)
        n_b = min(n_last, int(math.ceil((of + t1 * df) / ds)) + 1)
        trans = 1.0
        acc = np.zeros(4)
        unit = np.zeros((k_sets, 4))  # TF rgba per set
        for n in range(n_a, n_b + 1):
            t = (n * ds - of) / df
            if t < 0.0:
                continue
            p0 = o[r, 0] + t * d[r, 0]
            p1 = o[r, 1] + t * d[r, 1]
            p2 = o[r, 2] + t * d[r, 2]
            if p0 < lo[0] or p1 < lo[1] or p2 < lo[2] or p0 > hi[0] or p1 > hi[1] or p2 > hi[2]:
                continue
            u = (p0 - origin[0]) / step[0]
            v = (p1 - origin[1]) / step[1]
            w = (p2 - origin[2]) / step[2]
            bu, bv, bw = math.floor(u), math.floor(v), math.floor(w)
            iu, iv, iw = int(bu), int(bv), int(bw)
            if (
                iu < cells_lo[0] or iv < cells_lo[1] or iw < cells_lo[2]
                or iu > cells_hi[0] or iv > cells_hi[1] or iw > cells_hi[2]
            ):  # fmt: skip
                continue  # a cell whose value range meets no set's TF support
            fu, fv, fw = u - bu, v - bv, w - bw
            val = 0.0
            gx = gy = gz = m = 0.0
            for c in range(8):
                ou, ov, ow = c & 1, (c >> 1) & 1, (c >> 2) & 1
                xi = min(max(iu + ou, 0), full_xyz[0] - 1) - offset[0]
                yi = min(max(iv + ov, 0), full_xyz[1] - 1) - offset[1]
                zi = min(max(iw + ow, 0), full_xyz[2] - 1) - offset[2]
                wt = (fu if ou else 1.0 - fu) * (fv if ov else 1.0 - fv) * (fw if ow else 1.0 - fw)
                val += wt * value[zi, yi, xi]
                gx += wt * gvec[zi, yi, xi, 0]
                gy += wt * gvec[zi, yi, xi, 1]
                gz += wt * gvec[zi, yi, xi, 2]
                m += wt * mag[zi, yi, xi]
            live = False
            for k in range(k_sets):
                xk = np.interp(val, levels, ramp) if index_space[k] else val
                i, f = _segment(tf, k, xk)
                for ch in range(4):
                    unit[k, ch] = _at(tf, k, i, f, ch)
                if unit[k, 3] > 0.0:
                    live = True
            if not live:
                continue
            glen = math.sqrt(gx * gx + gy * gy + gz * gz)
            lit = glen >= min_length
            ndl = ndv = ndh = 0.0
            if lit:
                nx, ny, nz = gx / glen, gy / glen, gz / glen
                ndl = nx * lights[0, 0] + ny * lights[0, 1] + nz * lights[0, 2]
                ndv = nx * lights[1, 0] + ny * lights[1, 1] + nz * lights[1, 2]
                ndh = nx * lights[2, 0] + ny * lights[2, 1] + nz * lights[2, 2]
            zd = (p0 * view_dir[0] + p1 * view_dir[1] + p2 * view_dir[2] + radius) / (2 * radius)
            zd = min(max(zd, 0.0), 1.0)
            for k in range(k_sets):
                it, ft = _segment(tone, k, ndl)  # unlit: ndl = 0, Tone(0)
                i1, f1 = _segment(g1, k, m)
                i2, f2 = _segment(g2, k, m)
                gt = _at(g1, k, i1, f1, 0)
                go = _at(g2, k, i2, f2, 0)
                s_k = _silhouette(abs(ndv), sil[k, 0], sil[k, 1], sil[k, 2]) if lit else 0.0
                h_k = spec[k, 0] * _lobe(ndh, spec[k, 1]) if lit else 0.0
                ux = p0 * pos_axis[k, 0] + p1 * pos_axis[k, 1] + p2 * pos_axis[k, 2]
                ux = min(max((ux + radius) / (2 * radius), 0.0), 1.0) * 255.0
                i0 = min(int(math.floor(ux)), 254)
                fp = ux - i0
                pa = pos[k, i0, 3] * (1 - fp) + pos[k, i0 + 1, 3] * fp
                ca = unit[k, 3]
                a1 = _corr(ca * gt * pa, e)
                am = _corr(ca * go * pa, e)
                a_s = _corr(ca * s_k * go * pa, e)
                # pass 1, then pass 2 over it (later = in front), then over what is behind
                for ch in range(3):
                    dc = depth_near[ch] + (depth_far[ch] - depth_near[ch]) * zd
                    pc = pos[k, i0, ch] * (1 - fp) + pos[k, i0 + 1, ch] * fp
                    c1 = a1 * unit[k, ch] * _at(tone, k, it, ft, ch) * dc * pc
                    c2 = a_s * sil_color[k, ch] + am * h_k * spec_color[k, ch]
                    acc[ch] = c2 + (1 - a_s) * (c1 + (1 - a1) * acc[ch])
                acc[3] = a_s + (1 - a_s) * (a1 + (1 - a1) * acc[3])
            for ch in range(4):
                out[r, ch] += trans * acc[ch]
                acc[ch] = 0.0
            trans = 1.0 - out[r, 3]
            if trans < eps:
                break
    return out

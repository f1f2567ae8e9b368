"""The ray loop of :mod:`cluster.reference.exact` compiled with numba.

The same lattice, ownership, trilinear blend, passes, opacity correction
(:func:`cluster.style.opacity.correct_opacity`, compiled in) and front-to-back
``over`` as :func:`cluster.reference.exact.march`, one ray per loop iteration,
so a sampling-1/8 frame of a 256^3 volume takes seconds instead of minutes.
``tests/reference/test_reference_exact.py`` checks it against the numpy loop.
"""

# mypy: disable-error-code="no-any-return,no-untyped-def"
# (numba kernels: the types are numba's, inferred at compile time)

from __future__ import annotations

import numba
import numpy as np

from cluster import numba_cache
from cluster.style.opacity import correct_opacity

# numba checks a cached kernel against this file only: drop this module's cache
# when a module it compiles from (correct_opacity) changed, before any kernel runs.
numba_cache.drop_stale(__name__)

# Unit slots per set in ``chan`` / ``const``: tf r, g, b; tone r, g, b; sil;
# spec r, g, b; g1; g2 (the TF alpha has its own array).
SLOTS = ("tf", 3), ("tone", 3), ("sil", 1), ("spec", 3), ("g1", 1), ("g2", 1)
N_SLOTS = 12


_corr = numba.njit(inline="always")(correct_opacity)


@numba.njit(parallel=True, cache=True)
def march_rays(  # noqa: PLR0913 - a kernel takes its tables flat
    o, d, fwd, ds, n_first, n_last, lo, hi, origin, step, offset,
    alpha, stack, chan, const, pos, pos_axis, sil_color, depth_near, depth_far,
    view_dir, radius, e, eps,
):  # fmt: skip
    n_rays = o.shape[0]
    k_sets = alpha.shape[3]
    cz, cy, cx = alpha.shape[0], alpha.shape[1], alpha.shape[2]
    n_chan = stack.shape[3]
    out = np.zeros((n_rays, 4))
    for r in numba.prange(n_rays):
        of = o[r, 0] * fwd[0] + o[r, 1] * fwd[1] + o[r, 2] * fwd[2]
        df = d[r, 0] * fwd[0] + d[r, 1] * fwd[1] + d[r, 2] * fwd[2]
        trans = 1.0
        acc = np.zeros(4)
        a_k = np.zeros(k_sets)
        blend = np.zeros(n_chan)
        unit = np.zeros(N_SLOTS)
        for n in range(n_first, n_last + 1):
            t = (n * ds - of) / df
            if t < 0.0:
                continue
            p0 = o[r, 0] + t * d[r, 0]
            p1 = o[r, 1] + t * d[r, 1]
            p2 = o[r, 2] + t * d[r, 2]
            if p0 < lo[0] or p1 < lo[1] or p2 < lo[2] or p0 > hi[0] or p1 > hi[1] or p2 > hi[2]:
                continue
            u = (p0 - origin[0]) / step[0] - offset[0]
            v = (p1 - origin[1]) / step[1] - offset[1]
            w = (p2 - origin[2]) / step[2] - offset[2]
            bu, bv, bw = np.floor(u), np.floor(v), np.floor(w)
            fu, fv, fw = u - bu, v - bv, w - bw
            iu, iv, iw = int(bu), int(bv), int(bw)
            for k in range(k_sets):
                a_k[k] = 0.0
            for j in range(n_chan):
                blend[j] = 0.0
            idx = np.empty((8, 3), np.int64)
            wts = np.empty(8)
            for c in range(8):
                ou, ov, ow = c & 1, (c >> 1) & 1, (c >> 2) & 1
                idx[c, 0] = min(max(iu + ou, 0), cx - 1)
                idx[c, 1] = min(max(iv + ov, 0), cy - 1)
                idx[c, 2] = min(max(iw + ow, 0), cz - 1)
                wts[c] = (
                    (fu if ou else 1.0 - fu) * (fv if ov else 1.0 - fv) * (fw if ow else 1.0 - fw)
                )
                for k in range(k_sets):
                    a_k[k] += wts[c] * alpha[idx[c, 2], idx[c, 1], idx[c, 0], k]
            live = False
            for k in range(k_sets):
                if a_k[k] > 0.0:
                    live = True
            if not live:
                continue
            for c in range(8):
                for j in range(n_chan):
                    blend[j] += wts[c] * stack[idx[c, 2], idx[c, 1], idx[c, 0], j]
            z = (p0 * view_dir[0] + p1 * view_dir[1] + p2 * view_dir[2] + radius) / (2 * radius)
            z = min(max(z, 0.0), 1.0)
            for k in range(k_sets):
                for s in range(N_SLOTS):
                    j = chan[k, s]
                    unit[s] = blend[j] if j >= 0 else const[k, s]
                ux = p0 * pos_axis[k, 0] + p1 * pos_axis[k, 1] + p2 * pos_axis[k, 2]
                ux = min(max((ux + radius) / (2 * radius), 0.0), 1.0) * 255.0
                i0 = min(int(np.floor(ux)), 254)
                f = ux - i0
                pa = pos[k, i0, 3] * (1 - f) + pos[k, i0 + 1, 3] * f
                ca = a_k[k]
                a1 = _corr(ca * unit[10] * pa, e)
                am = _corr(ca * unit[11] * pa, e)
                a_s = _corr(ca * unit[6] * unit[11] * pa, e)
                # pass 1, then pass 2 over it (later = in front), then over what is behind
                for ch in range(3):
                    dc = depth_near[ch] + (depth_far[ch] - depth_near[ch]) * z
                    pc = pos[k, i0, ch] * (1 - f) + pos[k, i0 + 1, ch] * f
                    c1 = a1 * unit[ch] * unit[3 + ch] * dc * pc
                    c2 = a_s * sil_color[k, ch] + am * unit[7 + ch]
                    acc[ch] = c2 + (1 - a_s) * (c1 + (1 - a1) * acc[ch])
                acc[3] = a_s + (1 - a_s) * (a1 + (1 - a1) * acc[3])
            for ch in range(4):
                out[r, ch] += trans * acc[ch]
                acc[ch] = 0.0
            trans = 1.0 - out[r, 3]
            if trans < eps:
                break
    return out

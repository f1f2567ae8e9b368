"""The lit sphere of one sample in the interpolated classification (docs/contract.md#lit-sphere).

:func:`sphere_at` is called from :func:`cluster.node.cpu.interpolated.shade_sample`
for a set whose ``T_SPHERE`` column is set: the blended, normalised normal's
eye-space ``(x, y)`` read bilinearly from the set's table in the sphere block
of ``itp`` (:data:`~cluster.node.cpu.layout.IT_SPHERE_TEXELS`), as
:func:`cluster.style.spheres.lookup` does. Each texel holds its step to the
next one of its row, so a row is read at ``fx`` with one multiply-add
(:func:`~cluster.node.cpu.simd.lerp4`) and the two rows are blended at ``fy``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from cluster.node.cpu.layout import FASTMATH, IT_SPHERE_TEXELS, SPHERE_COLS
from cluster.node.cpu.simd import ld_f32, lerp4
from cluster.style.spheres import SIZE

_HALF = np.float32(0.5 * SIZE)
_TOP = np.float32(SIZE - 1)


@njit(cache=True, fastmath=FASTMATH)
def sphere_at(itp, sb, k, gx, gy, gz):
    """Set ``k``'s sphere colour ``(r, g, b)`` at the unit normal ``g*``; ``sb``: the block."""
    x = gx * ld_f32(itp, sb) + gy * ld_f32(itp, sb + 1) + gz * ld_f32(itp, sb + 2)
    y = gx * ld_f32(itp, sb + 4) + gy * ld_f32(itp, sb + 5) + gz * ld_f32(itp, sb + 6)
    z32, one = np.float32(0.0), np.float32(1.0)
    cx = min(max((x + one) * _HALF - np.float32(0.5), z32), _TOP)
    cy = min(max((one - y) * _HALF - np.float32(0.5), z32), _TOP)
    j0 = min(int(cx), SIZE - 2)
    i0 = min(int(cy), SIZE - 2)
    fx = cx - np.float32(j0)
    fy = cy - np.float32(i0)
    t = sb + IT_SPHERE_TEXELS + ((k * SIZE + i0) * SIZE + j0) * SPHERE_COLS
    r0, g0, b0, _p0 = lerp4(itp, t, fx)
    r1, g1, b1, _p1 = lerp4(itp, t + SIZE * SPHERE_COLS, fx)  # the row below
    return r0 + fy * (r1 - r0), g0 + fy * (g1 - g0), b0 + fy * (b1 - b0)

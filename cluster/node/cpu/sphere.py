"""The lit sphere of one sample in the interpolated classification (docs/contract.md#lit-sphere).

:func:`sphere_at` is inlined into :func:`cluster.node.cpu.interpolated.shade_sample`
for a set whose ``T_SPHERE`` column is set: the blended, normalised normal's
eye-space ``(x, y)`` read bilinearly from the set's table in the sphere block
of ``itp`` (:data:`~cluster.node.cpu.layout.IT_SPHERE_TEXELS`), as
:func:`cluster.style.spheres.lookup` does.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from cluster.node.cpu.layout import FASTMATH, IT_SPHERE_TEXELS
from cluster.node.cpu.simd import ld_f32
from cluster.style.spheres import SIZE

_S = np.float32(SIZE)
_HALF = np.float32(0.5 * SIZE)
_TOP = np.float32(SIZE - 1)


@njit(cache=True, fastmath=FASTMATH, inline="always")
def _mix(a, b, f):
    return a + f * (b - a)


@njit(cache=True, fastmath=FASTMATH, inline="always")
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
    t = sb + IT_SPHERE_TEXELS + ((k * SIZE + i0) * SIZE + j0) * 4
    u = t + SIZE * 4  # the row below
    r = _mix(
        _mix(ld_f32(itp, t), ld_f32(itp, t + 4), fx),
        _mix(ld_f32(itp, u), ld_f32(itp, u + 4), fx),
        fy,
    )
    g = _mix(
        _mix(ld_f32(itp, t + 1), ld_f32(itp, t + 5), fx),
        _mix(ld_f32(itp, u + 1), ld_f32(itp, u + 5), fx),
        fy,
    )
    b = _mix(
        _mix(ld_f32(itp, t + 2), ld_f32(itp, t + 6), fx),
        _mix(ld_f32(itp, u + 2), ld_f32(itp, u + 6), fx),
        fy,
    )
    return r, g, b

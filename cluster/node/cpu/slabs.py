"""Ray-box geometry of the CPU walk (numba, inlined): slabs and lattice coordinates.

The arithmetic is the numpy reference's (cluster.reference), step for step,
so the walk keeps the reference's samples.
"""

from __future__ import annotations

from numba import njit

from cluster.node.cpu.layout import FASTMATH


@njit(cache=True, fastmath=FASTMATH, inline="always")
def _axis(o, inv, moves, lo, hi, tmin, tmax):
    """``[tmin, tmax]`` narrowed to one slab ``lo <= o + t d <= hi`` (``inv`` = 1 / d)."""
    if not moves:
        # A ray not moving along this axis is inside the slab for every t or
        # for none: decided by its origin (never 0 * inf).
        if o < lo or o > hi:
            return 1.0, 0.0
        return tmin, tmax
    a = (lo - o) * inv
    b = (hi - o) * inv
    return max(tmin, min(a, b)), min(tmax, max(a, b))


@njit(cache=True, fastmath=FASTMATH, inline="always")
def slab(o0, o1, o2, i0, i1, i2, m0, m1, m2, lo0, lo1, lo2, hi0, hi1, hi2):
    """Ray parameter interval inside box [lo, hi] (``i*`` = 1 / direction, ``m*``: moves)."""
    t0, t1 = _axis(o0, i0, m0, lo0, hi0, -1e300, 1e300)
    t0, t1 = _axis(o1, i1, m1, lo1, hi1, t0, t1)
    return _axis(o2, i2, m2, lo2, hi2, t0, t1)


@njit(cache=True, fastmath=FASTMATH, inline="always")
def depth_lattice(depth, inv_ds, jit):
    """The lattice coordinate ``depth / ds - jitter`` of ``depth = dot(p, forward)``, clamped."""
    return min(max(depth * inv_ds - jit, -1e15), 1e15)


@njit(cache=True, fastmath=FASTMATH, inline="always")
def ray_lattice(of, t, df, inv_ds, jit):
    """:func:`depth_lattice` at ray parameter ``t`` (``of``, ``df``: origin, direction
    along forward)."""
    return depth_lattice(of + t * df, inv_ds, jit)

"""Per-set steps of the CPU kernel's sample shading (numba, inlined).

``corr``: :func:`cluster.style.opacity.correct_opacity` (the references' own
function) as float32, both classifications; ``pos_rgba_at``: a set's Pos at
a world point and ``depth_cue_at``: the depth-cue colour there, for the
interpolated classification's sample (:mod:`cluster.node.cpu.interpolated`),
which reads the tables by address (``arr.ctypes.data``).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from cluster.node.cpu.layout import (
    FASTMATH,
    G_FAR,
    G_NEAR,
    G_RADIUS,
    G_VIEW,
    N_SETV,
    POS_COLS,
    S_AXIS,
    S_POS,
    S_POS_ON,
)
from cluster.node.cpu.simd import ld_f64, lerp4
from cluster.style.opacity import correct_opacity

_correct = njit(fastmath=FASTMATH, inline="always")(correct_opacity)


@njit(cache=True, fastmath=FASTMATH, inline="always")
def corr(a, e):
    """:func:`cluster.style.opacity.correct_opacity` (the references' own function) as
    float32; a transparent unit (``a <= 0``, often the silhouette's) skips it: corr is 0 there."""
    if a <= 0.0:
        return np.float32(0.0)
    return np.float32(_correct(a, e))


@njit(cache=True, fastmath=FASTMATH, inline="always")
def pos_rgba_at(pos, setv, k, px, py, pz):
    """Set ``k``'s Pos at world point ``p`` (``pos``, ``setv``: the tables' addresses):
    its constant, or its table read at ``p . axis' + 127.5``, clamped."""
    sv = k * N_SETV
    if ld_f64(setv, sv + S_POS_ON) != 0.0:
        # Pos(u): linear between the 256 entries at u = i / 255, clamped.
        xq = px * ld_f64(setv, sv + S_AXIS) + py * ld_f64(setv, sv + S_AXIS + 1)
        xq = xq + pz * ld_f64(setv, sv + S_AXIS + 2)
        xq = min(max(xq + 127.5, 0.0), 255.0)
        q = min(int(xq), 254)
        return lerp4(pos, (k * 256 + q) * POS_COLS, np.float32(xq - q))
    return (
        np.float32(ld_f64(setv, sv + S_POS)),
        np.float32(ld_f64(setv, sv + S_POS + 1)),
        np.float32(ld_f64(setv, sv + S_POS + 2)),
        np.float32(ld_f64(setv, sv + S_POS + 3)),
    )


@njit(cache=True, fastmath=FASTMATH, inline="always")
def depth_cue_at(geo, on, px, py, pz):
    """Colour ``near + (far - near) * z``, ``z = clamp(p . view / (2 r) + 1/2)`` (float32;
    ``geo``: the parameters' address); ``near`` where ``on`` is false (near == far)."""
    nr, ng, nb = ld_f64(geo, G_NEAR), ld_f64(geo, G_NEAR + 1), ld_f64(geo, G_NEAR + 2)
    if not on:
        return np.float32(nr), np.float32(ng), np.float32(nb)
    i2r = 0.5 / ld_f64(geo, G_RADIUS)
    vx = ld_f64(geo, G_VIEW) * i2r
    vy = ld_f64(geo, G_VIEW + 1) * i2r
    vz = ld_f64(geo, G_VIEW + 2) * i2r
    z = min(max(px * vx + py * vy + pz * vz + 0.5, 0.0), 1.0)
    return (
        np.float32(nr + (ld_f64(geo, G_FAR) - nr) * z),
        np.float32(ng + (ld_f64(geo, G_FAR + 1) - ng) * z),
        np.float32(nb + (ld_f64(geo, G_FAR + 2) - nb) * z),
    )

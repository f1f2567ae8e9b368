"""Per-set steps both classifications of the CPU kernel share (numba, inlined).

``corr``: :func:`cluster.style.opacity.correct_opacity` (the references' own
function) as float32; ``pos_rgba``: a set's Pos at a world point;
``depth_cue``: the depth-cue colour at a world point.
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
    POS_COLS,
    S_AXIS,
    S_POS,
    S_POS_ON,
)
from cluster.node.cpu.simd import lerp4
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
def pos_rgba(pos, setv, k, px, py, pz):
    """Set ``k``'s Pos at world point ``p``: its constant, or its table read at ``p . axis'``."""
    if setv[k, S_POS_ON] != 0.0:
        # Pos(u): linear between the 256 entries at u = i / 255, clamped.
        xq = px * setv[k, S_AXIS] + py * setv[k, S_AXIS + 1] + pz * setv[k, S_AXIS + 2]
        xq = min(max(xq + 127.5, 0.0), 255.0)
        q = min(int(xq), 254)
        return lerp4(pos, (k * 256 + q) * POS_COLS, np.float32(xq - q))
    return (
        np.float32(setv[k, S_POS]),
        np.float32(setv[k, S_POS + 1]),
        np.float32(setv[k, S_POS + 2]),
        np.float32(setv[k, S_POS + 3]),
    )


@njit(cache=True, fastmath=FASTMATH, inline="always")
def depth_cue(geo, on, px, py, pz):
    """Colour ``near + (far - near) * z``, ``z = clamp(p . view / (2 r) + 1/2)`` (float32);
    ``near`` where ``on`` is false (near == far)."""
    if not on:
        return np.float32(geo[G_NEAR]), np.float32(geo[G_NEAR + 1]), np.float32(geo[G_NEAR + 2])
    i2r = 0.5 / geo[G_RADIUS]
    vx, vy, vz = geo[G_VIEW] * i2r, geo[G_VIEW + 1] * i2r, geo[G_VIEW + 2] * i2r
    z = min(max(px * vx + py * vy + pz * vz + 0.5, 0.0), 1.0)
    return (
        np.float32(geo[G_NEAR] + (geo[G_FAR] - geo[G_NEAR]) * z),
        np.float32(geo[G_NEAR + 1] + (geo[G_FAR + 1] - geo[G_NEAR + 1]) * z),
        np.float32(geo[G_NEAR + 2] + (geo[G_FAR + 2] - geo[G_NEAR + 2]) * z),
    )

"""Frame quality: jittered sample lattices, draft levels, a frame's inputs (numpy).

docs/contract.md#sampling: a **jittered** frame shifts each ray's sample lattice by
``j * ds`` (samples on the planes ``dot(p, forward) = (n + j) * ds``), where
``j`` in [0, 1) comes from a hash of the pixel's integer coordinates and the
frame's seed, identical in every brick and in both renderers. A **draft**
casts rays at the pixel centres of a reduced grid (ratio ``r`` per axis) and
samples at ``s * ds`` (opacity corrected for that spacing).

The offset is exact in float32 and float64 alike: a 24-bit integer over
2^24. Seed 0 means no jitter (``j = 0``: the lattice itself). Seed ``k >= 1``
rotates the pixel's hash by ``k`` times the golden ratio (mod 1), so the
offsets of passes 1..N are spread evenly over [0, 1) in every pixel and their
running mean converges faster than independent random offsets would
(``glsl/jitter.glsl`` is the shader's copy of :func:`jitter`).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from cluster.protocol.quality import Quality
from cluster.style.camera import Camera
from cluster.style.document import Style
from cluster.style.palettes import Palettes, build_palettes
from cluster.style.view import View

#: round(2^24 * (sqrt(5) - 1) / 2): the golden-ratio step between seeds.
GOLDEN_24 = 10368890
_MASK24 = (1 << 24) - 1


def _lowbias32(x: np.ndarray) -> np.ndarray:
    """A 32-bit integer mixer (xor-shift-multiply), on uint32 arrays."""
    x = x.astype(np.uint32)
    x ^= x >> np.uint32(16)
    x *= np.uint32(0x7FEB352D)
    x ^= x >> np.uint32(15)
    x *= np.uint32(0x846CA68B)
    x ^= x >> np.uint32(16)
    return x


def jitter(px: np.ndarray, py: np.ndarray, seed: int) -> np.ndarray:
    """Lattice offset ``j`` in [0, 1) of pixel(s) ``(px, py)`` for ``seed``, float64.

    ``px`` and ``py`` are integer pixel coordinates (``py = 0`` at the top) of
    the grid the rays are cast on (the reduced grid for a draft).
    """
    px = np.asarray(px, dtype=np.int64)
    py = np.asarray(py, dtype=np.int64)
    if seed == 0:
        return np.zeros(np.broadcast(px, py).shape)
    if seed < 0:
        raise ValueError(f"seed must be >= 0, got {seed}")
    key = (px.astype(np.uint32) & np.uint32(0xFFFF)) | (
        (py.astype(np.uint32) & np.uint32(0xFFFF)) << np.uint32(16)
    )
    h = (_lowbias32(key) >> np.uint32(8)).astype(np.int64)
    return ((h + (int(seed) * GOLDEN_24)) & _MASK24).astype(np.float64) / float(1 << 24)


def jitter_image(width: int, height: int, seed: int) -> np.ndarray:
    """``(H, W)`` offsets of every pixel of a ``width`` x ``height`` grid."""
    py, px = np.mgrid[0:height, 0:width]
    return jitter(px, py, seed)


def reduced_size(width: int, height: int, ratio: float) -> tuple[int, int]:
    """Size of the reduced ray grid of a draft at ``ratio`` (at least 1 x 1)."""
    return max(1, round(width * ratio)), max(1, round(height * ratio))


def frame_inputs(style: Style, view: View, meta: Any, quality: Quality) -> tuple[Palettes, Camera]:
    """Palettes and camera of one frame at ``quality`` (render with ``seed=quality.seed``).

    A draft's camera casts rays on the reduced grid (:func:`reduced_size` of
    the view's size at ``quality.ratio``, same visible extent), and its
    palettes sample at ``quality.spacing`` times the style's spacing with the
    opacity correction exponent scaled alike, so a draft's opacity per unit
    length matches the still's; its pixel size for curvature contours is the
    still's, so their lines keep their width on screen.
    """
    w, h = reduced_size(view.width, view.height, quality.ratio)
    full_h = view.height
    if (w, h) != (view.width, view.height):
        view = dataclasses.replace(view, size=(w, h))
    camera = Camera.from_view(view)
    pal = build_palettes(style, view, meta, camera)
    if h != full_h:
        pal = dataclasses.replace(pal, pixel_world=pal.pixel_world * (h / full_h))
    if quality.spacing != 1.0:
        s = float(quality.spacing)
        pal = dataclasses.replace(pal, ds=pal.ds * s, corr_exponent=pal.corr_exponent * s)
    return pal, camera

"""The built-in demo volume and time series: deterministic 16-bit volumes made by code.

``builtin:phantom`` (256^3) or ``builtin:phantom@N`` (N^3), spacing 1. What
you should see: an ellipsoidal outer shell (value ~1200) around a soft interior
(300); inside it a dense ellipsoid (2200) holding a denser core sphere (3500),
a rounded block (1800) with a hollow (600), and thin vessels (3000): a ring,
straight tubes along x and z, and a short tilted tube. Every edge falls off
smoothly over about two voxels, so gradients are meaningful.

``builtin:series@N:T`` (default 64^3 x 16 steps): blobs that move, merge and
split over T steps (:func:`series_blobs`), one step made at a time.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike

DEFAULT_SIZE = 256
FALLOFF_VOXELS = 2.0

# Each primitive: (value, bbox (lo_xyz, hi_xyz) in [-1, 1] units, signed distance fn).
SdFn = Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]


def _ellipsoid(c: ArrayLike, r: ArrayLike) -> tuple[np.ndarray, np.ndarray, SdFn]:
    c, r = np.asarray(c, np.float32), np.asarray(r, np.float32)

    def sd(x: np.ndarray, y: np.ndarray, z: np.ndarray) -> np.ndarray:
        k = ((x - c[0]) / r[0]) ** 2 + ((y - c[1]) / r[1]) ** 2 + ((z - c[2]) / r[2]) ** 2
        return np.asarray((np.sqrt(k) - 1.0) * r.min())

    return c - r, c + r, sd


def _box(c: ArrayLike, half: ArrayLike, rounding: float) -> tuple[np.ndarray, np.ndarray, SdFn]:
    c, b = np.asarray(c, np.float32), np.asarray(half, np.float32) - rounding

    def sd(x: np.ndarray, y: np.ndarray, z: np.ndarray) -> np.ndarray:
        qx = np.abs(x - c[0]) - b[0]
        qy = np.abs(y - c[1]) - b[1]
        qz = np.abs(z - c[2]) - b[2]
        out = np.sqrt(np.maximum(qx, 0) ** 2 + np.maximum(qy, 0) ** 2 + np.maximum(qz, 0) ** 2)
        inside = np.minimum(np.maximum(np.maximum(qx, qy), qz), 0)
        return np.asarray(out + inside - rounding)

    return c - b - rounding, c + b + rounding, sd


def _tube(
    axis: int, c: ArrayLike, radius: float, length: float
) -> tuple[np.ndarray, np.ndarray, SdFn]:
    """Tube along a coordinate axis through point c, half-length ``length``."""
    c = np.asarray(c, np.float32)
    half = np.full(3, radius, np.float32)
    half[axis] = length

    def sd(x: np.ndarray, y: np.ndarray, z: np.ndarray) -> np.ndarray:
        p = (x - c[0], y - c[1], z - c[2])
        a, b = (p[i] for i in range(3) if i != axis)
        radial = np.sqrt(a * a + b * b) - radius
        return np.asarray(np.maximum(radial, np.abs(p[axis]) - length))

    return c - half, c + half, sd


def _ring(c: ArrayLike, big: float, small: float) -> tuple[np.ndarray, np.ndarray, SdFn]:
    c = np.asarray(c, np.float32)
    half = np.array([big + small, big + small, small], np.float32)

    def sd(x: np.ndarray, y: np.ndarray, z: np.ndarray) -> np.ndarray:
        q = np.sqrt((x - c[0]) ** 2 + (y - c[1]) ** 2) - big
        return np.asarray(np.sqrt(q * q + (z - c[2]) ** 2) - small)

    return c - half, c + half, sd


def _capsule(a: ArrayLike, b: ArrayLike, radius: float) -> tuple[np.ndarray, np.ndarray, SdFn]:
    a, b = np.asarray(a, np.float32), np.asarray(b, np.float32)
    ba = b - a
    bb = float(ba @ ba)

    def sd(x: np.ndarray, y: np.ndarray, z: np.ndarray) -> np.ndarray:
        px, py, pz = x - a[0], y - a[1], z - a[2]
        h = np.clip((px * ba[0] + py * ba[1] + pz * ba[2]) / bb, 0.0, 1.0)
        dx, dy, dz = px - ba[0] * h, py - ba[1] * h, pz - ba[2] * h
        return np.asarray(np.sqrt(dx * dx + dy * dy + dz * dz) - radius)

    return np.minimum(a, b) - radius, np.maximum(a, b) + radius, sd


def _primitives() -> list[tuple[float, tuple[np.ndarray, np.ndarray, SdFn]]]:
    return [
        (1200.0, _ellipsoid((0, 0, 0), (0.88, 0.78, 0.82))),
        (300.0, _ellipsoid((0, 0, 0), (0.80, 0.70, 0.74))),
        (2200.0, _ellipsoid((-0.28, 0.12, 0.0), (0.34, 0.26, 0.30))),
        (3500.0, _ellipsoid((-0.30, 0.12, 0.02), (0.12, 0.12, 0.12))),
        (1800.0, _box((0.32, -0.22, 0.08), (0.18, 0.17, 0.24), 0.05)),
        (600.0, _ellipsoid((0.32, -0.22, 0.08), (0.08, 0.08, 0.12))),
        (3000.0, _ring((0.0, 0.0, -0.42), 0.45, 0.025)),
        (3000.0, _tube(2, (0.05, 0.35, 0.0), 0.02, 0.6)),
        (3000.0, _tube(0, (0.0, -0.5, -0.1), 0.018, 0.55)),
        (3000.0, _capsule((-0.55, -0.35, 0.35), (-0.05, -0.05, 0.5), 0.022)),
    ]


def _grid(n: int) -> tuple[np.ndarray, np.float32, int]:
    """Voxel centres in [-1, 1] along an axis of ``n``, the edge falloff width in
    those units, and the z slices of one slab (about 4 M voxels)."""
    coords = ((np.arange(n, dtype=np.float32) + 0.5) * (2.0 / n) - 1.0).astype(np.float32)
    width = np.float32(FALLOFF_VOXELS * 2.0 / n)
    return coords, width, max(1, min(n, (1 << 22) // (n * n)))


def phantom(n: int = DEFAULT_SIZE, progress: bool = False) -> np.ndarray:
    """The (n, n, n) uint16 phantom, generated slab by slab in float32."""
    if n < 2:
        raise ValueError(f"phantom size must be >= 2, got {n}")
    from tqdm import tqdm

    coords, width, slab = _grid(n)
    out = np.empty((n, n, n), dtype=np.uint16)
    prims = _primitives()
    margin = width
    bar = tqdm(total=n, desc="phantom", unit="slice", disable=not progress, leave=False)

    def span(lo: float, hi: float) -> tuple[int, int]:
        i0 = int(np.searchsorted(coords, lo - margin, side="left"))
        i1 = int(np.searchsorted(coords, hi + margin, side="right"))
        return i0, i1

    boxes = [(v, [span(lo[a], hi[a]) for a in range(3)], fn) for v, (lo, hi, fn) in prims]
    for z0 in range(0, n, slab):
        z1 = min(n, z0 + slab)
        v = np.zeros((z1 - z0, n, n), dtype=np.float32)
        for value, ((x0, x1), (y0, y1), (k0, k1)), fn in boxes:
            k0, k1 = max(k0, z0), min(k1, z1)
            if k0 >= k1 or x0 >= x1 or y0 >= y1:
                continue
            x = coords[None, None, x0:x1]
            y = coords[None, y0:y1, None]
            z = coords[k0:k1, None, None]
            s = np.clip(0.5 - fn(x, y, z) / width, 0.0, 1.0)
            s = s * s * (3.0 - 2.0 * s)
            sub = v[k0 - z0 : k1 - z0, y0:y1, x0:x1]
            sub += (np.float32(value) - sub) * s
        np.rint(v, out=v)
        out[z0:z1] = v
        bar.update(z1 - z0)
    bar.close()
    return out


SERIES_DEFAULT_SIZE = 64
SERIES_DEFAULT_STEPS = 16


def series_blobs(index: int, steps: int) -> list[tuple[float, tuple[float, float, float], float]]:
    """The blobs of step ``index`` of ``steps``: (value, centre xyz in [-1, 1], radius).

    Over the series (s = index / (steps - 1) from 0 to 1): a pair of blobs (1000)
    approaches along x and merges past s ~ 0.7; a blob (2000) splits into two
    along x past s ~ 0.3; a smaller blob (3000) drifts along z from bottom to top.
    So the count of separate structures goes 4, 5, 4 over the series.
    """
    s = index / (steps - 1) if steps > 1 else 0.0
    d = 0.7 * (1.0 - s)
    e = 0.6 * s
    return [
        (1000.0, (-d, -0.5, 0.0), 0.2),
        (1000.0, (d, -0.5, 0.0), 0.2),
        (2000.0, (-e, 0.5, 0.0), 0.18),
        (2000.0, (e, 0.5, 0.0), 0.18),
        (3000.0, (0.0, 0.0, -0.6 + 1.2 * s), 0.16),
    ]


def series_step(n: int, index: int, steps: int) -> np.ndarray:
    """Step ``index`` of the built-in series ``builtin:series@n:steps``: (n, n, n) uint16.

    Deterministic (no randomness); each blob's edge falls off smoothly over
    about two voxels, and overlapping blobs take the larger value.
    """
    if n < 2 or steps < 1 or not 0 <= index < steps:
        raise ValueError(f"series step {index} of {steps} at size {n} does not exist")
    coords, width, slab = _grid(n)
    out = np.empty((n, n, n), dtype=np.uint16)
    blobs = series_blobs(index, steps)
    x = coords[None, None, :]
    y = coords[None, :, None]
    for z0 in range(0, n, slab):
        z = coords[z0 : z0 + slab, None, None]
        v = np.zeros((len(z), n, n), dtype=np.float32)
        for value, (cx, cy, cz), radius in blobs:
            dist = np.sqrt((x - cx) ** 2 + (y - cy) ** 2 + (z - cz) ** 2) - np.float32(radius)
            s = np.clip(0.5 - dist / width, 0.0, 1.0)
            np.maximum(v, np.float32(value) * s * s * (3.0 - 2.0 * s), out=v)
        out[z0 : z0 + slab] = np.rint(v)
    return out

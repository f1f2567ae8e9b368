"""Curvature contours in the exact float64 reference (docs/contract.md#curvature-contours).

Per voxel of the grid (the exact reference classifies voxels, then blends):
``kv = (P V)^T (-H) (P V) / (|g| |P V|^2)`` from the grid's exact gradient and
its Hessian by second differences (:func:`cluster.volume.curvature.hessian_region`),
the normal exact, the pixel size at the voxel's own position; the curve is the
contract's (:func:`cluster.reference.contours.contour_curve`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from cluster.reference.contours import contour_curve
from cluster.style.palettes import Palettes
from cluster.volume.curvature import hessian_region


def exact_units(  # noqa: PLR0913
    units: dict[str, np.ndarray],
    grid: Any,
    crop: tuple[slice, ...],
    style: Any,
    pal: Palettes,
    meta: Any,
) -> dict[str, np.ndarray]:
    """``units`` with ``sil`` (K, n, 1) of the contour sets replaced, over ``crop`` (zyx)."""
    sets = style.enabled_sets
    rows = [i for i, rs in enumerate(sets) if rs.silhouette.enabled and rs.silhouette.thickness]
    if not rows:
        return units
    lo = [int(s.start) for s in crop]
    hi = [int(s.stop) for s in crop]
    step = np.asarray(grid.step_xyz, dtype=np.float64)
    spacing_zyx = tuple(float(s) for s in step[::-1] / float(meta.scale))  # physical
    parts = hessian_region(grid.value, lo, hi, spacing_zyx)
    zz, yy, xx, zy, zx, yx = (p.astype(np.float64).ravel() for p in parts)
    h = np.stack([np.stack(r, -1) for r in ((xx, yx, zx), (yx, yy, zy), (zx, zy, zz))], -2)
    g = np.asarray(grid.gradient[crop], dtype=np.float64).reshape(-1, 3)
    mag = np.sqrt((g * g).sum(axis=1))
    live = mag > 0
    safe = np.where(live, mag, 1.0)
    n = -g / safe[:, None]
    v = np.asarray(pal.lights[1], dtype=np.float64)
    ndv = n @ v
    pv = v[None, :] - ndv[:, None] * n
    q = -np.einsum("si,sij,sj->s", pv, h, pv) / safe
    kv = q / np.maximum((pv * pv).sum(axis=1), 1e-6) / float(meta.scale)  # world units
    axes = np.meshgrid(*(np.arange(a, b) for a, b in zip(lo, hi, strict=True)), indexing="ij")
    idx = np.stack(axes, -1).reshape(-1, 3)[:, ::-1]
    p = np.asarray(grid.origin_xyz, dtype=np.float64) + idx * step
    sil = np.array(units["sil"], dtype=np.float64, copy=True)
    curve = contour_curve(pal, np.abs(ndv), kv, p) * live[None, :]
    for i in rows:
        sil[i, :, 0] = curve[i]
    return {**units, "sil": sil}

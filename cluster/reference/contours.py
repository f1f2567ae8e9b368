"""Curvature-controlled contours in numpy (docs/contract.md#curvature-contours).

The silhouette unit ``Sil_k`` of a set with ``silhouette.thickness`` T: per
texel the normal curvature along the view, ``kv = k2 + (k1 - k2) c`` with
``c = clamp((E . V)^2 / max(1 - (N . V)^2, 1e-6), 0, 1)`` (``N``: the texel's
codebook normal, ``E``: its principal direction, ``k1``, ``k2``: its
curvatures over ``dref``), then at the sample ``p`` with pixel size
``px(p)``::

    tau(x) = clamp(x * px(p) * |kv|, 0, 1),   w(x) = sqrt(tau (2 - tau))
    Sil    = silhouette_curve(|n . V|, w(T), w(T + fade) - w(T), opacity)

``corners`` evaluates it at each neighbour (its ``kv``, its ``N``) and blends;
``interpolated`` blends ``kv`` weighted by ``w_c m_c`` (as the normal is)
and evaluates once with the blended normal.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable

import numpy as np

from cluster.style.palettes import Palettes, silhouette_curve
from cluster.volume.curvature import decode_table
from cluster.volume.types import Brick

_MIN_SIN2 = 1e-6


def missing(brick: Brick) -> bool:
    """A set needs curvatures the brick does not hold."""
    return brick.curvature is None


def texel_kv(brick: Brick, pal: Palettes, zyx: tuple[np.ndarray, ...]) -> np.ndarray:
    """Normal curvature along V (world units) at the texels ``zyx``, ``(S,)``."""
    if brick.curvature is None:
        raise ValueError("this brick was prepared without curvatures (prep --curvature)")
    c = brick.curvature[zyx]
    dec = decode_table()
    k1, k2 = dec[c[:, 0]] / pal.dref, dec[c[:, 1]] / pal.dref
    normals = np.asarray(pal.normals, dtype=np.float64)
    v = np.asarray(pal.lights[1], dtype=np.float64)
    ndv = normals[brick.direction[zyx]] @ v
    ev = normals[c[:, 2]] @ v
    ratio = np.clip(ev * ev / np.maximum(1.0 - ndv * ndv, _MIN_SIN2), 0.0, 1.0)
    return np.asarray(k2 + (k1 - k2) * ratio)


def contour_curve(pal: Palettes, andv: np.ndarray, kv: np.ndarray, p: np.ndarray) -> np.ndarray:
    """``(K, S)`` silhouette of every set at ``|n . V|`` ``andv`` and curvature ``kv``."""
    a, b = (float(x) for x in pal.pixel_world)
    px = a + b * (p @ np.asarray(pal.view_dir, dtype=np.float64))
    scale = (px * np.abs(kv))[None, :]
    thick = pal.sil_thickness.astype(np.float64)[:, None]
    fade, opacity = (pal.sil_params[:, i].astype(np.float64)[:, None] for i in (1, 2))

    def width(x: np.ndarray) -> np.ndarray:
        tau = np.clip(x * scale, 0.0, 1.0)
        return np.asarray(np.sqrt(tau * (2.0 - tau)))

    w = width(thick)
    return silhouette_curve(andv[None, :], w, width(thick + fade) - w, opacity)


def corners_sil(
    brick: Brick, pal: Palettes, zyx: tuple[np.ndarray, ...], p: np.ndarray
) -> np.ndarray:
    """``(K, S)``: one neighbour's contour silhouette (0 where it has no gradient)."""
    normals = np.asarray(pal.normals, dtype=np.float64)
    d = brick.direction[zyx]
    andv = np.abs(normals[d] @ np.asarray(pal.lights[1], dtype=np.float64))
    sil = contour_curve(pal, andv, texel_kv(brick, pal, zyx), p)
    return np.where((d < 240)[None, :], sil, 0.0)


def on(pal: Palettes) -> np.ndarray:
    """(K,) bool: the sets drawn as curvature contours."""
    return np.asarray(pal.sil_thickness > 0)


def sil_at(
    brick: Brick, pal: Palettes, d: np.ndarray, zyx: tuple[np.ndarray, ...], p: np.ndarray
) -> np.ndarray:
    """``(K, S)``: the ``corners`` silhouette of one neighbour, contour sets replaced."""
    sil = pal.sil[:, d]
    cont = on(pal)
    if not cont.any():
        return np.asarray(sil)
    out = sil.astype(np.float64)
    out[cont] = corners_sil(brick, pal, zyx, p)[cont]
    return out


def interpolated(
    brick: Brick,
    pal: Palettes,
    p: np.ndarray,
    andv: np.ndarray,
    lit: np.ndarray,
    sil: np.ndarray,
    corners: Callable[[Brick, np.ndarray], Iterable[tuple[np.ndarray, tuple[np.ndarray, ...]]]],
) -> np.ndarray:
    """``sil`` (K, S) with the contour sets' rows of the ``interpolated`` classification."""
    cont = on(pal)
    if not cont.any():
        return sil
    num = np.zeros(len(p))
    den = np.zeros(len(p))
    for w, zyx in corners(brick, p):
        wm = w * brick.magnitude[zyx]
        num += wm * texel_kv(brick, pal, zyx)
        den += wm
    kv = num / np.where(den > 0, den, 1.0)
    out = np.asarray(sil, dtype=np.float64).copy()
    out[cont] = np.where(lit[None, :], contour_curve(pal, andv, kv, p), 0.0)[cont]
    return out

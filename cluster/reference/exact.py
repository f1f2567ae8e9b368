"""A float64 reference frame in which each of prep's error sources can be switched on alone.

The rendering model (docs/contract.md#rendering-model) and the sample lattice of
:mod:`cluster.reference.render` (planes ``n * ds`` along the view axis,
post-classification at the 8 grid corners blended trilinearly, the same passes
and ``over``), but each unit may be evaluated from the unquantised data instead
of the prepared bytes::

    source      on: as the product does it                off: exact
    scalars     Lloyd-Max index -> TF at its level         TF at the float value
    magnitude   8-bit |grad| byte -> G1, G2                 G at |grad| / scale
    codebook    nearest of the 240 directions (255: none)   the normal -grad / |grad|
    resampling  the brick's Catmull-Rom texel grid          the input's own voxel grid
    spacing     the style's sampling                        sampling 1/8

Classification runs once per frame over the grid (in float64; stored float32
for the blend, a relative error of 6e-8), cropped to the voxels that can touch
a visible sample; rays then only gather. Pos and the depth cue are computed as
the reference renderer does (they are per sample, not prepared). V is the
product's per-frame eye direction (exact for the orthographic views used here).

The grids and switches live in :mod:`~cluster.reference.exact_grid`, the
classification in :mod:`~cluster.reference.exact_classify`, the compiled ray
loop in :mod:`~cluster.reference.exact_kernel`.
"""

from __future__ import annotations

import dataclasses
import importlib.util
from typing import Any

import numpy as np

from cluster.reference.exact_classify import _Classified, classify_grid
from cluster.reference.exact_grid import Grid, Sources
from cluster.style.camera import Camera
from cluster.style.opacity import correct_opacity
from cluster.style.palettes import Palettes, build_palettes
from cluster.volume.types import OUTER_FACE_EPS

REFERENCE_SAMPLING = 0.125
#: Rays stop once their transmittance falls below this (an error of at most 1e-4).
TRANSMITTANCE_EPS = 1e-4


def _gather(arr: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Trilinear blend of ``arr`` (cz, cy, cx, C) at voxel coordinates ``t`` (S, 3) xyz."""
    shape = np.array(arr.shape[2::-1])
    base = np.floor(t)
    frac = t - base
    base = base.astype(np.int64)
    flat = arr.reshape(-1, arr.shape[-1])
    out = np.zeros((len(t), arr.shape[-1]))
    for corner in range(8):
        offs = np.array([(corner >> a) & 1 for a in range(3)])
        idx = np.clip(base + offs, 0, shape - 1)
        w = np.prod(np.where(offs == 1, frac, 1.0 - frac), axis=1)
        out += w[:, None] * flat[(idx[:, 2] * shape[1] + idx[:, 1]) * shape[0] + idx[:, 0]]
    return out


def _shade(cls: _Classified, grid: Grid, pal: Palettes, p: np.ndarray) -> np.ndarray:
    t = (p - grid.origin_xyz) / grid.step_xyz - cls.offset_xyz
    alpha = _gather(cls.alpha, t)
    rgba = np.zeros((len(p), 4))
    live = np.flatnonzero(alpha.max(axis=1) > 0)
    if not len(live):
        return rgba
    p, t, alpha = p[live], t[live], alpha[live]
    blend = _gather(cls.stack, t)
    k = pal.count

    def unit(name: str, width: int) -> np.ndarray:  # (K, S, width)
        where = cls.layout[name]
        if isinstance(where, slice):
            return np.moveaxis(blend[:, where].reshape(len(p), k, width), 1, 0)
        return np.broadcast_to(where[:, None, :], (k, len(p), width))

    tf, tone, sil, spec = unit("tf", 4), unit("tone", 3), unit("sil", 1), unit("spec", 3)
    g1, g2 = unit("g1", 1)[..., 0], unit("g2", 1)[..., 0]
    r, e = pal.radius, pal.corr_exponent
    z = np.clip((p @ pal.view_dir.astype(np.float64) + r) / (2 * r), 0.0, 1.0)[:, None]
    depth = pal.depth_near + (pal.depth_far - pal.depth_near) * z
    acc = np.zeros((len(p), 4))
    for i in range(k):
        ux = np.clip((p @ pal.pos_axis[i].astype(np.float64) + r) / (2 * r), 0.0, 1.0) * 255.0
        i0 = np.minimum(np.floor(ux).astype(np.int64), 254)
        f = (ux - i0)[:, None]
        pos = pal.pos[i, i0] * (1 - f) + pal.pos[i, i0 + 1] * f
        ca = alpha[:, i]
        a1 = correct_opacity(ca * g1[i] * pos[:, 3], e)
        p1 = np.concatenate(
            [a1[:, None] * tf[i, :, :3] * tone[i] * depth * pos[:, :3], a1[:, None]], 1
        )
        am = correct_opacity(ca * g2[i] * pos[:, 3], e)
        a_s = correct_opacity(ca * sil[i, :, 0] * g2[i] * pos[:, 3], e)
        p2 = np.concatenate(
            [a_s[:, None] * pal.sil_color[i] + am[:, None] * spec[i], a_s[:, None]], 1
        )
        acc = p1 + (1 - p1[:, 3:4]) * acc
        acc = p2 + (1 - p2[:, 3:4]) * acc
    rgba[live] = acc
    return rgba


def _compiled(
    grid: Grid, cls: _Classified, pal: Palettes, o: np.ndarray, d: np.ndarray, span: tuple[Any, ...]
) -> np.ndarray:
    # deferred: the compiled loop imports numba; the numpy loop, and importing
    # this module, need none
    from cluster.reference.exact_kernel import N_SLOTS, SLOTS, march_rays

    k = pal.count
    chan = np.full((k, N_SLOTS), -1, dtype=np.int64)
    const = np.zeros((k, N_SLOTS))
    slot = 0
    for name, width in SLOTS:
        where = cls.layout[name]
        stride = 4 if name == "tf" else width
        for i in range(k):
            if isinstance(where, slice):
                chan[i, slot : slot + width] = where.start + i * stride + np.arange(width)
            else:
                const[i, slot : slot + width] = where[i, :width]
        slot += width
    f64 = np.float64
    args = [grid.origin_xyz, grid.step_xyz, cls.offset_xyz.astype(f64)]
    out: np.ndarray = march_rays(  # type: ignore[call-arg]
        o, d, span[0], pal.ds, span[1], span[2], span[3], span[4], *args,
        cls.alpha, cls.stack, chan, const, pal.pos.astype(f64), pal.pos_axis.astype(f64),
        pal.sil_color.astype(f64), pal.depth_near.astype(f64), pal.depth_far.astype(f64),
        pal.view_dir.astype(f64), float(pal.radius), float(pal.corr_exponent), TRANSMITTANCE_EPS,
    )  # fmt: skip
    return out


def compiled_available() -> bool:
    """Is numba installed here, so :func:`march` can use the compiled loop?"""
    return importlib.util.find_spec("numba") is not None


def march(
    grid: Grid,
    cls: _Classified | None,
    pal: Palettes,
    cam: Camera,
    budget: int = 1 << 21,
    compiled: bool | None = None,
) -> np.ndarray:
    """Premultiplied RGBA ``(H, W, 4)`` float64: every ray front to back through the grid's box.

    ``compiled``: use the numba loop (default: when numba is installed).
    """
    o, d = (a.reshape(-1, 3) for a in cam.rays())
    colour = np.zeros((len(o), 4))
    if cls is None:
        return colour.reshape(cam.height, cam.width, 4)
    fwd, ds = cam.forward, pal.ds
    lo, hi = grid.lo_xyz - OUTER_FACE_EPS, grid.hi_xyz + OUTER_FACE_EPS
    corners = np.array([[(lo, hi)[(c >> a) & 1][a] for a in range(3)] for c in range(8)]) @ fwd
    n_first = int(np.ceil(corners.min() / ds - 1e-6))
    n_last = int(np.floor(corners.max() / ds + 1e-6))
    if compiled is None:
        compiled = compiled_available()
    if compiled:
        span = (fwd, n_first, n_last, lo, hi)
        out = _compiled(grid, cls, pal, np.ascontiguousarray(o), np.ascontiguousarray(d), span)
        return out.reshape(cam.height, cam.width, 4)
    trans = np.ones(len(o))
    n0 = n_first
    while n0 <= n_last:
        rays = np.flatnonzero(trans > TRANSMITTANCE_EPS)
        if not len(rays):
            break
        chunk = max(1, budget // len(rays))
        planes = np.arange(n0, min(n0 + chunk, n_last + 1))
        n0 += len(planes)
        ro, rd = o[rays], d[rays]
        t = (planes[None, :] * ds - (ro @ fwd)[:, None]) / (rd @ fwd)[:, None]
        p = ro[:, None, :] + t[..., None] * rd[:, None, :]
        owned = (t >= 0) & np.all((p >= lo) & (p <= hi), axis=-1)
        rgba = np.zeros(t.shape + (4,))
        if owned.any():
            rgba[owned] = _shade(cls, grid, pal, p[owned])
        a = rgba[..., 3]
        before = np.cumprod(
            np.concatenate([np.ones((len(rays), 1)), 1 - a[:, :-1]], axis=1), axis=1
        )
        colour[rays] += ((trans[rays, None] * before)[..., None] * rgba).sum(axis=1)
        trans[rays] *= before[:, -1] * (1 - a[:, -1])
    return colour.reshape(cam.height, cam.width, 4)


def render_exact(
    grid: Grid,
    style: Any,
    view: Any,
    meta: Any,
    src: Sources,
    compiled: bool | None = None,
    codebook: str = "240",
) -> tuple[np.ndarray, Palettes]:
    """The frame of ``style`` and ``view`` on ``grid`` with the sources ``src`` switched on.

    ``grid`` must already be the brick's (``src.resampling``) or the input's;
    ``src.spacing`` off replaces the style's sampling by :data:`REFERENCE_SAMPLING`.
    """
    if not src.spacing:
        style = dataclasses.replace(style, sampling=REFERENCE_SAMPLING)
    cam = Camera.from_view(view)
    pal = build_palettes(style, view, meta, cam)
    cls = classify_grid(grid, style, pal, meta, cam, src, codebook)
    return march(grid, cls, pal, cam, compiled=compiled), pal

"""A float64 reference frame of the continuous interpolated model: the yardstick of both
classifications (docs/contract.md#classification).

The ``interpolated`` mode without its quantisation: the unquantised input on its
own voxels (:func:`cluster.reference.exact_grid.input_grid`: float64, central
differences over the physical spacing, as prep computes them), blended first
and classified once per sample, each unit evaluated on its own curve::

    f    = sum w_c f_c                      the trilinear value
    g    = -sum w_c grad_c / scale          the trilinear gradient, as the model's
                                            sum w_c (m_c / 255) N_c (N = -grad / |grad|)
    m    = sum w_c min(|grad_c| / scale, 1) the trilinear magnitude, as the model's m / 255
    n    = g / |g|  where |g| >= MIN_NORMAL_LENGTH, else no normal (Tone(0), Sil = Spec = 0)

    TF_k      the set's TF at f (space "value") or at the fractional Lloyd-Max index
              of f (space "index"), as :func:`~cluster.reference.exact_classify._exact_tf`;
              a 2-D TF there and at m (its primitives evaluated exactly; numpy loop)
    G1_k, G2_k  the gradient curves at m
    Tone_k    the tone keys at n . L
    Sil_k     opacity where |n . V| <= width, linear to 0 at width + fade
    Spec_k    strength * max(0, n . H)^shininess * color

``scale`` is the volume's ``magnitude_scale``. The magnitude is the blend of
the voxels' magnitudes, not ``|g|``: prep stores a magnitude per voxel and the
model blends it, so the units G1 and G2 see are the model's own (``|g|`` would
shrink where the normals turn, a different model, not a smaller error).
Magnitudes saturate at the scale voxel by voxel, as the byte does.

The samples are the style's own plane lattice (``pal.ds``, no jitter), so the
frame differs from a product frame by classification and quantisation only;
the passes, the opacity correction and ``over`` are the model's. Pos and the
depth cue are read from the palettes as the renderers do. Rays stop once their
transmittance falls below ``eps``. A sample is drawn only in a cell (8 voxel
neighbours) whose value range meets the TF support of some set; elsewhere its
TF alpha is zero in every set. The numpy loop (:func:`march` with
``compiled=False``) states the same frame for tests; the numba loop is
:mod:`~cluster.reference.continuous_kernel`.
"""

from __future__ import annotations

import importlib.util
from dataclasses import dataclass
from typing import Any

import numpy as np

from cluster.reference.exact_classify import _exact_tf, _lights, curve
from cluster.reference.exact_grid import Grid
from cluster.style import spheres
from cluster.style.camera import Camera
from cluster.style.normals import MIN_NORMAL_LENGTH
from cluster.style.opacity import correct_opacity
from cluster.style.palettes import Palettes, build_palettes, silhouette_curve
from cluster.style.transfer2d import value_spans
from cluster.volume.types import OUTER_FACE_EPS

#: Rays stop once their transmittance falls below this (an error of at most 1e-4).
TRANSMITTANCE_EPS = 1e-4


@dataclass
class Field:
    """The input's fields over the voxels a visible sample can touch (a crop of the grid)."""

    value: np.ndarray  # (cz, cy, cx) float64
    gvec: np.ndarray  # (cz, cy, cx, 3) -grad / scale, xyz
    mag: np.ndarray  # (cz, cy, cx) min(|grad| / scale, 1)
    offset_xyz: np.ndarray  # the crop's first voxel in the grid
    full_xyz: np.ndarray  # the grid's voxel counts
    cells_lo_xyz: np.ndarray  # the cells (floor of the voxel coordinate) that may be drawn
    cells_hi_xyz: np.ndarray  # (inclusive)
    box_lo: np.ndarray  # their world box, within the grid's
    box_hi: np.ndarray


def _support(style: Any, meta: Any) -> list[tuple[float, float]]:
    """Closed value intervals outside which every enabled set's TF alpha is zero."""
    levels = np.asarray(meta.levels, dtype=np.float64)
    out = []
    for rs in style.enabled_sets:
        pts = np.asarray(rs.transfer.points, dtype=np.float64)
        x, a = pts[:, 0], pts[:, 4]
        spans = [(-np.inf, x[0])] if a[0] > 0 else []
        spans += [(x[i], x[i + 1]) for i in range(len(x) - 1) if a[i] > 0 or a[i + 1] > 0]
        spans += [(x[-1], np.inf)] if a[-1] > 0 else []
        if rs.transfer.primitives:  # a 2-D TF: where its primitives lie
            spans = value_spans(rs.transfer.primitives)
        if rs.transfer.space == "index":  # index <= 0 is every value below levels[0], alike
            spans = [
                (
                    -np.inf if lo <= 0 else float(np.interp(lo, np.arange(256.0), levels)),
                    np.inf if hi >= 255 else float(np.interp(hi, np.arange(256.0), levels)),
                )
                for lo, hi in spans
            ]
        out += spans
    return out


def field_of(grid: Grid, style: Any, meta: Any) -> Field | None:
    """The grid's fields cropped to the cells whose value range meets a TF support (None: none).

    Cell ``b`` (per axis ``-1 .. n - 1``) blends voxels ``clamp(b)`` and ``clamp(b + 1)``:
    its trilinear value lies between the least and the greatest of its 8 voxels.
    """
    spans = _support(style, meta)
    if not spans:
        return None
    v = grid.value
    pad = np.pad(v, 1, mode="edge")
    n = v.shape
    shifts = [
        pad[tuple(slice(o, o + s + 1) for o, s in zip(offs, n, strict=True))]
        for offs in np.ndindex(2, 2, 2)
    ]
    cmin = np.minimum.reduce(shifts)
    cmax = np.maximum.reduce(shifts)
    del shifts
    mask = np.zeros(cmin.shape, dtype=bool)
    for lo, hi in spans:
        mask |= (cmax >= lo) & (cmin <= hi)
    if not mask.any():
        return None
    cells_lo, cells_hi = [], []
    for a in range(3):  # zyx
        hit = np.flatnonzero(mask.any(axis=tuple(b for b in range(3) if b != a)))
        cells_lo.append(int(hit[0]) - 1)
        cells_hi.append(int(hit[-1]) - 1)
    first = [max(b, 0) for b in cells_lo]
    last = [min(b + 1, s - 1) for b, s in zip(cells_hi, n, strict=True)]
    crop = tuple(slice(a, b + 1) for a, b in zip(first, last, strict=True))
    scale = float(meta.magnitude_scale)
    grad = grid.gradient[crop]
    length = np.sqrt(np.einsum("...i,...i->...", grad, grad)) / scale
    lo_xyz, hi_xyz = np.array(cells_lo[::-1], float), np.array(cells_hi[::-1], float) + 1
    box_lo = np.maximum(grid.origin_xyz + lo_xyz * grid.step_xyz, grid.lo_xyz - OUTER_FACE_EPS)
    box_hi = np.minimum(grid.origin_xyz + hi_xyz * grid.step_xyz, grid.hi_xyz + OUTER_FACE_EPS)
    return Field(
        value=np.ascontiguousarray(v[crop], dtype=np.float64),
        gvec=np.ascontiguousarray(-grad / scale, dtype=np.float64),
        mag=np.minimum(length, 1.0),
        offset_xyz=np.array(first[::-1], dtype=np.int64),
        full_xyz=np.array(n[::-1], dtype=np.int64),
        cells_lo_xyz=np.array(cells_lo[::-1], dtype=np.int64),
        cells_hi_xyz=np.array(cells_hi[::-1], dtype=np.int64),
        box_lo=box_lo,
        box_hi=box_hi,
    )


def _trilinear(field: Field, grid: Grid, p: np.ndarray) -> tuple[np.ndarray, ...]:
    """(drawn, f, g, m) at world points ``p`` (S, 3): ``drawn`` masks the samples in the crop's
    cells; ``f``, ``g`` (S', 3) and ``m`` are theirs."""
    t = (p - grid.origin_xyz) / grid.step_xyz
    base = np.floor(t)
    cell = base.astype(np.int64)
    drawn = np.all((cell >= field.cells_lo_xyz) & (cell <= field.cells_hi_xyz), axis=1)
    frac, cell = (t - base)[drawn], cell[drawn]
    f, m, g = np.zeros(len(cell)), np.zeros(len(cell)), np.zeros((len(cell), 3))
    for corner in range(8):
        offs = np.array([(corner >> a) & 1 for a in range(3)])
        idx = np.clip(cell + offs, 0, field.full_xyz - 1) - field.offset_xyz
        w = np.prod(np.where(offs == 1, frac, 1.0 - frac), axis=1)
        zyx = (idx[:, 2], idx[:, 1], idx[:, 0])
        f += w * field.value[zyx]
        m += w * field.mag[zyx]
        g += w[:, None] * field.gvec[zyx]
    return drawn, f, g, m


def shade(
    field: Field, grid: Grid, style: Any, pal: Palettes, cam: Camera, meta: Any, p: np.ndarray
) -> np.ndarray:
    """Premultiplied RGBA ``(S, 4)`` of the samples at world points ``p`` (all owned), numpy."""
    rgba = np.zeros((len(p), 4))
    drawn, f, g, m = _trilinear(field, grid, p)
    p = p[drawn]
    sets = style.enabled_sets
    tf = np.stack([_exact_tf(rs, f, meta, mag=m) for rs in sets])  # (K, S, 4)
    live = np.flatnonzero((tf[..., 3] > 0).any(axis=0))
    if not len(live):
        return rgba
    p, g, m, tf = p[live], g[live], m[live], tf[:, live]
    length = np.sqrt(np.einsum("ij,ij->i", g, g))
    lit = length >= MIN_NORMAL_LENGTH
    n = g / np.where(lit, length, 1.0)[:, None]
    ndl, ndv, ndh = (n @ _lights(style, cam).T).T
    r, e = pal.radius, pal.corr_exponent
    z = np.clip((p @ pal.view_dir.astype(np.float64) + r) / (2 * r), 0.0, 1.0)[:, None]
    depth = pal.depth_near + (pal.depth_far - pal.depth_near) * z
    acc = np.zeros((len(p), 4))
    for k, rs in enumerate(sets):
        ones = np.ones((len(p), 1))
        tone = curve(rs.tone.curve, np.where(lit, ndl, 0.0)) if rs.tone.enabled else ones
        grads = rs.gradient
        g1 = curve(grads.tone, m)[:, 0] if grads.enabled else ones[:, 0]
        g2 = curve(grads.outline, m)[:, 0] if grads.enabled else ones[:, 0]
        s = rs.silhouette
        sil = silhouette_curve(np.abs(ndv), s.width, s.fade, s.opacity * s.enabled) * lit
        sp = rs.specular
        lobe = np.power(np.maximum(ndh, 0.0), sp.shininess) * lit
        spec = (sp.strength * sp.enabled * lobe)[:, None] * np.asarray(sp.color, float)
        if rs.lit_sphere.enabled:  # instead of Tone and Spec (docs/contract.md#lit-sphere)
            tone, spec = spheres.shade_normals(rs.lit_sphere, n, lit, cam), 0.0 * spec
        ux = np.clip((p @ pal.pos_axis[k].astype(np.float64) + r) / (2 * r), 0.0, 1.0) * 255.0
        i0 = np.minimum(np.floor(ux).astype(np.int64), 254)
        fp = (ux - i0)[:, None]
        pos = pal.pos[k, i0] * (1 - fp) + pal.pos[k, i0 + 1] * fp
        ca = tf[k, :, 3]
        a1 = correct_opacity(ca * g1 * pos[:, 3], e)
        p1 = np.concatenate(
            [a1[:, None] * tf[k, :, :3] * tone * depth * pos[:, :3], a1[:, None]], 1
        )
        am = correct_opacity(ca * g2 * pos[:, 3], e)
        a_s = correct_opacity(ca * sil * g2 * pos[:, 3], e)
        rgb2 = a_s[:, None] * pal.sil_color[k] + am[:, None] * spec
        p2 = np.concatenate([rgb2, a_s[:, None]], 1)
        acc = p1 + (1 - p1[:, 3:4]) * acc
        acc = p2 + (1 - p2[:, 3:4]) * acc
    sub = np.zeros((int(drawn.sum()), 4))
    sub[live] = acc
    rgba[drawn] = sub
    return rgba


def _pad(curves: list[Any], width: int) -> np.ndarray:
    """Curves as ``(K, P, width)``, each padded to P >= 2 points by repeating its last one."""
    arrs = [np.asarray(c, dtype=np.float64).reshape(-1, width) for c in curves]
    n = max(2, *(len(a) for a in arrs))
    return np.stack([np.concatenate([a, np.repeat(a[-1:], n - len(a), axis=0)]) for a in arrs])


def _compiled(
    grid: Grid, field: Field, style: Any, pal: Palettes, cam: Camera, meta: Any, eps: float
) -> np.ndarray:
    # deferred: the compiled loop imports numba; the numpy loop, and importing
    # this module, need none
    from cluster.reference.continuous_kernel import march_continuous

    sets = style.enabled_sets
    sils, specs = [rs.silhouette for rs in sets], [rs.specular for rs in sets]
    one = [[0.0, 1.0]]
    f64 = np.float64
    tables = (
        _pad([rs.transfer.points for rs in sets], 5),
        _pad([rs.tone.curve if rs.tone.enabled else [[0.0, 1, 1, 1]] for rs in sets], 4),
        _pad([rs.gradient.tone if rs.gradient.enabled else one for rs in sets], 2),
        _pad([rs.gradient.outline if rs.gradient.enabled else one for rs in sets], 2),
        np.array([[s.width, s.fade, s.opacity * s.enabled] for s in sils]),
        np.array([[sp.strength * sp.enabled, sp.shininess] for sp in specs]),
        np.array([rs.specular.color for rs in sets], dtype=f64),
        np.ascontiguousarray(_lights(style, cam)),
        float(MIN_NORMAL_LENGTH),
    )  # fmt: skip
    lo, hi = grid.lo_xyz - OUTER_FACE_EPS, grid.hi_xyz + OUTER_FACE_EPS
    n_first, n_last = _plane_range(lo, hi, cam.forward, pal.ds)
    o, d = (np.ascontiguousarray(a.reshape(-1, 3)) for a in cam.rays())
    index = np.array([rs.transfer.space == "index" for rs in sets])
    out: np.ndarray = march_continuous(
        o, d, cam.forward, pal.ds, n_first, n_last, lo, hi, field.box_lo, field.box_hi,
        grid.origin_xyz, grid.step_xyz, field.full_xyz, field.offset_xyz,
        field.cells_lo_xyz, field.cells_hi_xyz, field.value, field.gvec, field.mag,
        np.ascontiguousarray(meta.levels, dtype=f64), index, *tables,
        pal.pos.astype(f64), pal.pos_axis.astype(f64), pal.sil_color.astype(f64),
        pal.depth_near.astype(f64), pal.depth_far.astype(f64), pal.view_dir.astype(f64),
        float(pal.radius), float(pal.corr_exponent), float(eps),
    )  # fmt: skip
    return out


def _plane_range(lo: np.ndarray, hi: np.ndarray, fwd: np.ndarray, ds: float) -> tuple[int, int]:
    corners = np.array([[(lo, hi)[(c >> a) & 1][a] for a in range(3)] for c in range(8)]) @ fwd
    return int(np.ceil(corners.min() / ds - 1e-6)), int(np.floor(corners.max() / ds + 1e-6))


def compiled_available() -> bool:
    """Is numba installed here, so :func:`march` can use the compiled loop?"""
    return importlib.util.find_spec("numba") is not None


def march(  # noqa: PLR0913
    grid: Grid,
    field: Field | None,
    style: Any,
    pal: Palettes,
    cam: Camera,
    meta: Any,
    compiled: bool | None = None,
    eps: float = TRANSMITTANCE_EPS,
    budget: int = 1 << 21,
) -> np.ndarray:
    """Premultiplied RGBA ``(H, W, 4)`` float64: every ray front to back through the grid's box.

    ``compiled``: use the numba loop (default: when numba is installed).
    """
    o, d = (a.reshape(-1, 3) for a in cam.rays())
    colour = np.zeros((len(o), 4))
    if field is None or not style.enabled_sets:
        return colour.reshape(cam.height, cam.width, 4)
    if compiled is None:
        compiled = compiled_available()
    if compiled and not np.any(pal.sphere_on) and pal.tf2d is None:
        # (lit spheres and 2-D transfer functions: the numpy loop only)
        out = _compiled(grid, field, style, pal, cam, meta, eps)
        return out.reshape(cam.height, cam.width, 4)
    fwd, ds = cam.forward, pal.ds
    lo, hi = grid.lo_xyz - OUTER_FACE_EPS, grid.hi_xyz + OUTER_FACE_EPS
    n0, n_last = _plane_range(lo, hi, fwd, ds)
    trans = np.ones(len(o))
    while n0 <= n_last:
        rays = np.flatnonzero(trans >= eps)
        if not len(rays):
            break
        planes = np.arange(n0, min(n0 + max(1, budget // len(rays)), n_last + 1))
        n0 += len(planes)
        ro, rd = o[rays], d[rays]
        t = (planes[None, :] * ds - (ro @ fwd)[:, None]) / (rd @ fwd)[:, None]
        p = ro[:, None, :] + t[..., None] * rd[:, None, :]
        owned = (t >= 0) & np.all((p >= lo) & (p <= hi), axis=-1)
        rgba = np.zeros(t.shape + (4,))
        if owned.any():
            rgba[owned] = shade(field, grid, style, pal, cam, meta, p[owned])
        a = rgba[..., 3]
        before = np.cumprod(
            np.concatenate([np.ones((len(rays), 1)), 1 - a[:, :-1]], axis=1), axis=1
        )
        colour[rays] += ((trans[rays, None] * before)[..., None] * rgba).sum(axis=1)
        trans[rays] *= before[:, -1] * (1 - a[:, -1])
    return colour.reshape(cam.height, cam.width, 4)


def render_continuous(
    grid: Grid,
    style: Any,
    view: Any,
    meta: Any,
    compiled: bool | None = None,
    eps: float = TRANSMITTANCE_EPS,
) -> tuple[np.ndarray, Palettes]:
    """The continuous model's frame of ``style`` and ``view`` on ``grid`` (usually the
    input's own, :func:`~cluster.reference.exact_grid.input_grid`), and its palettes.

    ``meta`` gives the levels (for "index" TFs), the magnitude scale, ``dref`` and
    ``radius``. The style's ``classification`` is not read: this is the frame both
    classifications approximate.
    """
    cam = Camera.from_view(view)
    pal = build_palettes(style, view, meta, cam)
    field = field_of(grid, style, meta)
    return march(grid, field, style, pal, cam, meta, compiled, eps), pal

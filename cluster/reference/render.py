"""Numpy reference renderer of one brick (docs/contract.md#rendering-model), for small sizes.

Every pixel's ray meets the planes of the global lattice ``dot(p, forward) =
(n + j) * ds`` (``j``: the pixel's jitter, :func:`cluster.style.sampling.jitter`,
0 unless the frame is jittered); the samples the brick owns (``lo <= p < hi``,
``<=`` on the volume's outer upper faces) are classified unit by unit at their 8 texel
neighbours and blended trilinearly (post-classification), combined per set
and pass, and composited front to back (smallest ``n`` nearest). Written
independently of the brick renderers; it shares only :mod:`cluster.style` with
them (the palettes, the camera and the opacity correction).
"""

from __future__ import annotations

import math
from collections.abc import Iterator

import numpy as np

from cluster.compositing import SparseImage
from cluster.reference import contours
from cluster.style.camera import Camera
from cluster.style.normals import MIN_NORMAL_LENGTH
from cluster.style.opacity import correct_opacity
from cluster.style.palettes import Palettes, silhouette_curve
from cluster.style.sampling import jitter_image
from cluster.style.spheres import lookup
from cluster.style.transfer2d import mag_entry, mag_position
from cluster.volume.types import OUTER_FACE_EPS, Brick, VolumeMeta

_EPS = 1e-9


def _plane_range(brick: Brick, forward: np.ndarray, ds: float) -> tuple[int, int]:
    # Over the box widened by the outer-face tolerance (a superset is harmless:
    # ownership is decided per sample).
    lo = np.asarray(brick.lo_xyz, dtype=np.float64) - OUTER_FACE_EPS
    hi = np.asarray(brick.hi_xyz, dtype=np.float64) + OUTER_FACE_EPS
    corners = np.array([[(lo, hi)[(c >> a) & 1][a] for a in range(3)] for c in range(8)])
    proj = corners @ forward
    return math.ceil(proj.min() / ds - 1e-6), math.floor(proj.max() / ds + 1e-6)


def _outer_faces(brick: Brick, meta: VolumeMeta) -> tuple[np.ndarray, np.ndarray]:
    """Per axis: is the brick's lower / upper face on the volume's outer face?"""
    face = 0.5 * np.asarray(meta.world_size_xyz, dtype=np.float64)
    lower = np.asarray(brick.lo_xyz, dtype=np.float64) <= -face + _EPS
    upper = np.asarray(brick.hi_xyz, dtype=np.float64) >= face - _EPS
    return lower, upper


def _over(front: np.ndarray, back: np.ndarray) -> np.ndarray:
    return np.asarray(front + (1.0 - front[..., 3:4]) * back)


def _corners(brick: Brick, p: np.ndarray) -> Iterator[tuple[np.ndarray, tuple[np.ndarray, ...]]]:
    """The 8 texel neighbours of world points ``p`` ``(S, 3)``: (trilinear weight, (z, y, x))."""
    origin = np.asarray(brick.origin_xyz, dtype=np.float64)
    step = np.asarray(brick.step_xyz, dtype=np.float64)
    shape_xyz = np.array(brick.scalar.shape[::-1])
    t = (p - origin) / step
    base = np.floor(t)
    frac = t - base
    base = base.astype(np.int64)
    for corner in range(8):
        offs = np.array([(corner >> a) & 1 for a in range(3)])
        idx = np.clip(base + offs, 0, shape_xyz - 1)
        w = np.prod(np.where(offs == 1, frac, 1.0 - frac), axis=1)
        yield w, (idx[:, 2], idx[:, 1], idx[:, 0])


def classify(brick: Brick, pal: Palettes, p: np.ndarray) -> dict[str, np.ndarray]:
    """Post-classified unit outputs at world points ``p`` ``(S, 3)``, per set.

    Returns arrays with a leading set axis ``K``: ``tf`` (K, S, 4), ``tone``
    (K, S, 3), ``sil`` (K, S), ``spec`` (K, S, 3), ``g1``, ``g2`` (K, S).
    """
    k = pal.count
    s_n = len(p)
    out = {
        "tf": np.zeros((k, s_n, 4)),
        "tone": np.zeros((k, s_n, 3)),
        "sil": np.zeros((k, s_n)),
        "spec": np.zeros((k, s_n, 3)),
        "g1": np.zeros((k, s_n)),
        "g2": np.zeros((k, s_n)),
    }
    for w, zyx in _corners(brick, p):
        s = brick.scalar[zyx]
        d = brick.direction[zyx]
        m = brick.magnitude[zyx]
        if pal.tf2d is None:
            out["tf"] += w[None, :, None] * pal.tf[:, s]
        else:  # the 2-D TF at (index, the magnitude byte's row)
            out["tf"] += w[None, :, None] * pal.tf2d[:, s, mag_entry(m)]
        out["tone"] += w[None, :, None] * pal.tone[:, d]
        out["sil"] += w[None, :] * contours.sil_at(brick, pal, d, zyx, p)
        out["spec"] += w[None, :, None] * pal.spec[:, d]
        out["g1"] += w[None, :] * pal.g1[:, m]
        out["g2"] += w[None, :] * pal.g2[:, m]
    return out


def _lerp_rows(table: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``table`` (K, 256, ...) read at fractional entries ``x`` (S,) in [0, 255], per set."""
    i0 = np.minimum(np.floor(x).astype(np.int64), 254)
    f = x - i0
    f = f.reshape((1, -1) + (1,) * (table.ndim - 2))
    return np.asarray(table[:, i0] * (1.0 - f) + table[:, i0 + 1] * f)


def _bilinear(tf2d: np.ndarray, s: np.ndarray, m: np.ndarray) -> np.ndarray:
    """The 2-D TF ``(K, 256, M, 4)`` read bilinearly at index ``s`` and magnitude byte ``m``."""
    rows = tf2d.shape[2]
    y = np.clip(mag_position(m), 0.0, rows - 1.0)
    j0 = np.minimum(np.floor(y).astype(np.int64), rows - 2)
    fy = (y - j0)[None, :, None]
    i0 = np.minimum(np.floor(s).astype(np.int64), 254)
    fx = (s - i0)[None, :, None]
    t = tf2d.astype(np.float64)
    top = t[:, i0, j0] * (1.0 - fx) + t[:, i0 + 1, j0] * fx
    bottom = t[:, i0, j0 + 1] * (1.0 - fx) + t[:, i0 + 1, j0 + 1] * fx
    return np.asarray(top * (1.0 - fy) + bottom * fy)


def classify_interpolated(brick: Brick, pal: Palettes, p: np.ndarray) -> dict[str, np.ndarray]:
    """The interpolated classification (docs/contract.md#classification) at ``p`` ``(S, 3)``.

    The 8 texel neighbours' index, magnitude byte and magnitude-weighted normal
    are blended trilinearly first; the units then read the blended index and
    magnitude at fractional table entries and light the blended normal. Same
    keys and shapes as :func:`classify`.
    """
    normals = np.asarray(pal.normals, dtype=np.float64)
    s_bar = np.zeros(len(p))
    m_bar = np.zeros(len(p))
    g_bar = np.zeros((len(p), 3))
    for w, zyx in _corners(brick, p):
        m = brick.magnitude[zyx].astype(np.float64)
        s_bar += w * brick.scalar[zyx]
        m_bar += w * m
        g_bar += (w * m / 255.0)[:, None] * normals[brick.direction[zyx]]
    length = np.sqrt((g_bar * g_bar).sum(axis=1))
    lit = length >= MIN_NORMAL_LENGTH
    n = g_bar / np.where(lit, length, 1.0)[:, None]
    ndl, ndv, ndh = (n @ np.asarray(pal.lights, dtype=np.float64).T).T
    k = pal.count
    tone = _lerp_rows(pal.tone_nl, np.clip((ndl + 1.0) * 127.5, 0.0, 255.0))
    for i in np.flatnonzero(pal.sphere_on):  # a lit sphere at (n . right, n . up)
        ex, ey = (n @ np.asarray(pal.sphere_axes, dtype=np.float64).T).T
        tone[i] = lookup(np.asarray(pal.sphere[i], dtype=np.float64), ex, ey)
    tone = np.where(lit[None, :, None], tone, pal.tone[:, 255][:, None, :])
    width, fade, opacity = (pal.sil_params[:, i].astype(np.float64)[:, None] for i in range(3))
    sil = np.where(lit[None, :], silhouette_curve(np.abs(ndv)[None, :], width, fade, opacity), 0.0)
    sil = contours.interpolated(brick, pal, p, np.abs(ndv), lit, sil, _corners)
    strength, shininess = (pal.spec_params[:, i].astype(np.float64)[:, None] for i in range(2))
    highlight = np.where(lit[None, :], strength * np.maximum(ndh, 0.0)[None, :] ** shininess, 0.0)
    spec = highlight[:, :, None] * pal.spec_color[:, None, :]
    assert tone.shape[0] == k
    return {
        "tf": _lerp_rows(pal.tf, s_bar) if pal.tf2d is None else _bilinear(pal.tf2d, s_bar, m_bar),
        "tone": tone,
        "sil": sil,
        "spec": spec,
        "g1": _lerp_rows(pal.g1, m_bar),
        "g2": _lerp_rows(pal.g2, m_bar),
    }


def shade(brick: Brick, pal: Palettes, p: np.ndarray) -> np.ndarray:
    """Premultiplied RGBA ``(S, 4)`` of samples at world points ``p`` (all owned)."""
    u = classify_interpolated(brick, pal, p) if pal.interpolated else classify(brick, pal, p)
    r = pal.radius
    z = np.clip((p @ pal.view_dir.astype(np.float64) + r) / (2 * r), 0.0, 1.0)[:, None]
    depth = pal.depth_near + (pal.depth_far - pal.depth_near) * z  # (S, 3)
    e = pal.corr_exponent
    acc = np.zeros((len(p), 4))
    for k in range(pal.count):
        ux = np.clip((p @ pal.pos_axis[k].astype(np.float64) + r) / (2 * r), 0.0, 1.0) * 255.0
        i0 = np.minimum(np.floor(ux).astype(np.int64), 254)
        f = (ux - i0)[:, None]
        pos = pal.pos[k, i0] * (1 - f) + pal.pos[k, i0 + 1] * f  # (S, 4)
        c = u["tf"][k]
        ca = c[:, 3]
        a1 = correct_opacity(ca * u["g1"][k] * pos[:, 3], e)
        p1 = np.concatenate(
            [a1[:, None] * c[:, :3] * u["tone"][k] * depth * pos[:, :3], a1[:, None]], axis=1
        )
        am = correct_opacity(ca * u["g2"][k] * pos[:, 3], e)
        a_s = correct_opacity(ca * u["sil"][k] * u["g2"][k] * pos[:, 3], e)
        rgb2 = a_s[:, None] * pal.sil_color[k] + am[:, None] * u["spec"][k]
        p2 = np.concatenate([rgb2, a_s[:, None]], axis=1)
        acc = _over(p2, _over(p1, acc))
    return acc


def _clip_interval(o: np.ndarray, d: np.ndarray, planes: np.ndarray) -> tuple[np.ndarray, ...]:
    """Per ray, the ray parameters ``[t0, t1]`` that ``planes`` keep (``t0 > t1``: none)."""
    t0 = np.full(len(o), -np.inf)
    t1 = np.full(len(o), np.inf)
    for nx, ny, nz, dist in planes:
        n = np.array([nx, ny, nz])
        dn = d @ n
        rest = dist - o @ n  # n . (o + t d) <= dist  <=>  t dn <= rest
        with np.errstate(divide="ignore", invalid="ignore"):
            t = rest / dn
        t1 = np.where(dn > 0, np.minimum(t1, t), t1)
        t0 = np.where(dn < 0, np.maximum(t0, t), t0)
        # Parallel rays: kept or not by the origin alone (a hair of slack; the
        # per-sample test decides).
        out = (dn == 0) & (rest < -1e-9)
        t0 = np.where(out, np.inf, t0)
    return t0, t1


def render_brick(
    brick: Brick,
    meta: VolumeMeta,
    palettes: Palettes,
    camera: Camera,
    max_samples: int = 1 << 18,
    seed: int = 0,
) -> SparseImage:
    """Full-frame premultiplied RGBA image of one brick (row 0 = top).

    Samples behind the eye (ray parameter < 0) are not drawn. ``max_samples``
    bounds the working set: planes are processed in chunks of that many
    pixel-samples, front to back. ``seed`` selects the lattice jitter (0: none).
    Samples outside any of ``camera.clip``'s half-spaces are not drawn.
    """
    h, w = camera.height, camera.width
    origins, dirs = camera.rays()
    o = origins.reshape(-1, 3)
    d = dirs.reshape(-1, 3)
    fwd = camera.forward
    ds = palettes.ds
    lo = np.asarray(brick.lo_xyz, dtype=np.float64)
    hi = np.asarray(brick.hi_xyz, dtype=np.float64)
    # Internal faces split exactly (lo <= p < hi, the same p in both bricks);
    # outer faces get a rounding tolerance and include the upper face.
    outer_lo, outer_hi = _outer_faces(brick, meta)
    lo_t = np.where(outer_lo, lo - OUTER_FACE_EPS, lo)
    hi_t = np.where(outer_hi, hi + OUTER_FACE_EPS, hi)
    n_first, n_last = _plane_range(brick, fwd, ds)
    jit = jitter_image(w, h, seed).reshape(-1)
    if seed != 0:
        n_first -= 1  # (n + j) ds with j in [0, 1): one more plane in front

    o_f = o @ fwd
    d_f = d @ fwd
    clip = np.asarray(getattr(camera, "clip", np.zeros((0, 4))), dtype=np.float64)
    if len(clip):
        # Only the planes some ray keeps a part of are walked (one plane of slack
        # each side); which samples are kept is the per-sample test's call.
        t0, t1 = _clip_interval(o, d, clip)
        some = t0 <= t1
        if not some.any():
            none = np.full((h, w), np.inf, np.float32) if palettes.hit_alpha > 0 else None
            return SparseImage(
                full_shape=(h, w), rect=(0, 0, w, h), data=np.zeros((h, w, 4), np.float32),
                depth=none,
            )  # fmt: skip
        with np.errstate(invalid="ignore"):
            n_lo = ((o_f + t0 * d_f) / ds - jit)[some].min()
            n_hi = ((o_f + t1 * d_f) / ds - jit)[some].max()
        if np.isfinite(n_lo):
            n_first = max(n_first, math.floor(n_lo) - 1)
        if np.isfinite(n_hi):
            n_last = min(n_last, math.ceil(n_hi) + 1)
    colour = np.zeros((len(o), 4))
    trans = np.ones(len(o))
    # Depth (cluster.style.halo): dot(p, forward) of the first sample above hit_alpha.
    hit_depth = np.full(len(o), np.inf)
    chunk = max(1, max_samples // max(1, len(o)))
    for n0 in range(n_first, n_last + 1, chunk):
        planes = np.arange(n0, min(n0 + chunk, n_last + 1))
        t = ((planes[None, :] + jit[:, None]) * ds - o_f[:, None]) / d_f[:, None]  # (P, C)
        p = o[:, None, :] + t[..., None] * d[:, None, :]  # (P, C, 3)
        inside_hi = np.where(outer_hi, p <= hi_t, p < hi_t)
        owned = (t >= 0) & np.all(p >= lo_t, axis=-1) & np.all(inside_hi, axis=-1)
        if len(clip):
            owned &= np.all(p @ clip[:, :3].T <= clip[:, 3], axis=-1)
        rgba = np.zeros(t.shape + (4,))
        if owned.any():
            rgba[owned] = shade(brick, palettes, p[owned])
        # Front to back within the chunk: transmittance before each plane.
        a = rgba[..., 3]
        before = np.cumprod(np.concatenate([np.ones((len(o), 1)), 1 - a[:, :-1]], axis=1), axis=1)
        weight = (trans[:, None] * before)[..., None]
        colour += (weight * rgba).sum(axis=1)
        trans = trans * before[:, -1] * (1 - a[:, -1])
        if palettes.hit_alpha > 0:
            plane_depth = (planes[None, :] + jit[:, None]) * ds
            hits = np.where(a > palettes.hit_alpha, plane_depth, np.inf).min(axis=1)
            hit_depth = np.minimum(hit_depth, hits)
    data = colour.reshape(h, w, 4).astype(np.float32)
    depth = hit_depth.reshape(h, w).astype(np.float32) if palettes.hit_alpha > 0 else None
    return SparseImage(full_shape=(h, w), rect=(0, 0, w, h), data=data, depth=depth)

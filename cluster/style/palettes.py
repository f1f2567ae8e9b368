"""Per-frame palettes: style + view + volume meta -> small lookup tables.

Everything a renderer needs per frame, as float32 arrays, with disabled
features already replaced by neutral palettes (Tone = 1, Sil = 0, Spec = 0,
G = 1, Pos = 1) so renderers never branch on "enabled". Table layout is the
"Palettes" section of docs/architecture.md::

    style.sets (enabled)  --TF over meta.levels-->        tf   (K, 256, 4)
    directions N_j . L    --tone keys-->                  tone (K, 256, 3)
    |N_j . V|             --width/fade/opacity-->         sil  (K, 256)
    N_j . H               --strength * max(0, .)^shin-->  spec (K, 256, 3)
    byte / 255            --gradient points-->            g1, g2 (K, 256)
    i / 255               --position points-->            pos  (K, 256, 4)

Directions ``j >= 240`` (255 = "no gradient") take Tone(0), Sil = 0, Spec = 0.

The ``interpolated`` classification (docs/contract.md#classification) reads
the same ``tf``, ``g1``, ``g2`` and ``pos`` tables at fractional entries and,
instead of the per-direction tables, evaluates the lighting of the sample's
own normal::

    n . L  in [-1, 1]     --tone keys-->                  tone_nl   (K, 256, 3)
    |n . V|               --sil_params (width, fade, opacity)
    n . H                 --spec_params (strength, shininess), spec_color
    direction index j     --codebook-->                   normals   (256, 3), 0 for j >= 240
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from cluster.style import spheres, transfer2d
from cluster.style.camera import Camera
from cluster.style.document import RenderSet, Style, Transfer
from cluster.style.view import View

N_DIRECTIONS = 240
NO_GRADIENT = 255


@dataclass
class Palettes:
    """Lookup tables for one frame; K = number of enabled sets (at least 1)."""

    tf: np.ndarray  # (K, 256, 4) RGBA per scalar index, alpha per dref (uncorrected)
    tone: np.ndarray  # (K, 256, 3)
    sil: np.ndarray  # (K, 256)
    spec: np.ndarray  # (K, 256, 3)
    g1: np.ndarray  # (K, 256)
    g2: np.ndarray  # (K, 256)
    pos: np.ndarray  # (K, 256, 4) Pos(u) at u = i / 255
    pos_axis: np.ndarray  # (K, 3) world axis: u = (dot(p, a) + radius) / (2 radius)
    sil_color: np.ndarray  # (K, 3)
    depth_near: np.ndarray  # (3,)
    depth_far: np.ndarray  # (3,)
    view_dir: np.ndarray  # (3,) unit, eye toward center
    radius: float
    ds: float
    corr_exponent: float
    background: np.ndarray  # (3,)
    names: tuple[str, ...] = ()  # names of the enabled sets, in pass order
    #: The interpolated classification's inputs (docs/contract.md#classification).
    interpolated: bool = False
    tone_nl: np.ndarray = field(default_factory=lambda: np.ones((1, 256, 3), np.float32))
    sil_params: np.ndarray = field(default_factory=lambda: np.zeros((1, 3), np.float32))
    spec_params: np.ndarray = field(default_factory=lambda: np.zeros((1, 2), np.float32))
    spec_color: np.ndarray = field(default_factory=lambda: np.zeros((1, 3), np.float32))
    lights: np.ndarray = field(default_factory=lambda: np.eye(3, dtype=np.float32))
    normals: np.ndarray = field(default_factory=lambda: np.zeros((256, 3), np.float32))
    #: Curvature contours (docs/contract.md#curvature-contours): per set the
    #: thickness in pixels (0: the plain silhouette), and ``(a, b)``: a pixel's
    #: world size at ``p`` is ``a + b * dot(p, view_dir)``; ``dref`` the unit
    #: of the stored curvatures (cluster.volume.curvature).
    sil_thickness: np.ndarray = field(default_factory=lambda: np.zeros(1, np.float32))
    pixel_world: np.ndarray = field(default_factory=lambda: np.zeros(2, np.float64))
    dref: float = 1.0
    #: Lit spheres (docs/contract.md#lit-sphere): per set on? (K,), its table
    #: (K, SIZE, SIZE, 3), and the camera's world right and up (2, 3).
    sphere_on: np.ndarray = field(default_factory=lambda: np.zeros(1, np.float32))
    sphere: np.ndarray = field(default_factory=lambda: np.zeros((1, 1, 1, 3), np.float32))
    sphere_axes: np.ndarray = field(default_factory=lambda: np.eye(3, dtype=np.float32)[:2])
    #: Depth per pixel (cluster.style.halo): the opacity a sample must pass to be the
    #: pixel's depth; 0: no depth.
    hit_alpha: float = 0.0
    #: (K, 256, MAG_ENTRIES, 4) when some set has a 2-D transfer function
    #: (docs/contract.md#2-d-transfer-functions): every set's TF over (index,
    #: magnitude row); ``tf`` then holds each entry's maximum over the rows
    #: (what empty-space skipping reads). None: every set's TF is ``tf``.
    tf2d: np.ndarray | None = None

    @property
    def count(self) -> int:
        return int(self.tf.shape[0])


def piecewise(points: Any, x: np.ndarray) -> np.ndarray:
    """Piecewise-linear function through sorted ``points[:, 0]``, clamped at the ends.

    ``points`` is ``(n, 1 + c)``; returns ``(len(x), c)``. Equal neighbouring
    abscissae make a step: at the step itself the right-hand value applies.
    """
    pts = np.asarray(points, dtype=np.float64)
    xp, fp = pts[:, 0], pts[:, 1:]
    n = len(xp)
    if n == 1:
        return np.repeat(fp, np.size(x), axis=0)
    # A fractional point index through np.interp (one C call, steps included:
    # np.interp picks j with xp[j] <= x < xp[j+1], never a zero-width segment),
    # then one gather for all channels.
    t = np.interp(x, xp, np.arange(n, dtype=np.float64))
    i = np.minimum(t.astype(np.intp), n - 2)
    w = (t - i)[:, None]
    lo = fp[i]
    return np.asarray(lo + w * (fp[i + 1] - lo))


@functools.lru_cache(maxsize=256)
def _padded(curves: tuple[tuple[tuple[float, ...], ...], ...]) -> np.ndarray:
    """Curves as one ``(M, n, 1 + c)`` array, each padded by repeating its last point.

    Padding adds only zero-width steps to the same value, so it changes nothing.
    Cached: documents are immutable, so the same curves recur frame after frame.
    """
    arrs = [np.asarray(c, dtype=np.float64) for c in curves]
    n = max(len(a) for a in arrs)
    pts = np.stack([np.concatenate([a, np.repeat(a[-1:], n - len(a), axis=0)]) for a in arrs])
    pts.setflags(write=False)
    return pts


def piecewise_many(curves: Sequence[tuple[Any, ...]], x: np.ndarray) -> np.ndarray:
    """Evaluate M piecewise-linear curves at once: ``x`` is ``(M, m)`` or ``(m,)``.

    Same semantics as :func:`piecewise` (clamped ends, right-hand value at a
    step). Returns ``(M, m, c)``.
    """
    pts = _padded(tuple(curves))
    m_curves, n = pts.shape[:2]
    x = np.asarray(x, dtype=np.float64)
    if x.ndim == 1:
        x = x[None, :]
    if n == 1:
        return np.repeat(pts[:, :, 1:], x.shape[1], axis=1)
    xp = pts[:, :, 0]  # (M, n)
    count = (xp[:, :, None] <= x[:, None, :]).sum(axis=1)  # (M, m): points at or left of x
    i = np.clip(count - 1, 0, n - 2)
    rows = np.arange(m_curves)[:, None]
    x0 = xp[rows, i]
    x1 = xp[rows, i + 1]
    span = x1 - x0
    ok = span > 0
    w = np.where(ok, (x - x0) / np.where(ok, span, 1.0), x >= x1)
    w = np.minimum(np.maximum(w, 0.0), 1.0)[:, :, None]
    lo = pts[rows, i, 1:]
    return np.asarray(lo + w * (pts[rows, i + 1, 1:] - lo))


#: Entries of the tone table over ``n . L``: entry i is ``n . L = -1 + 2 i / 255``.
TONE_NL_ENTRIES = 256


def tone_nl_x() -> np.ndarray:
    """The ``n . L`` of each entry of ``Palettes.tone_nl``."""
    return np.linspace(-1.0, 1.0, TONE_NL_ENTRIES)


def _unit(v: Any) -> np.ndarray:
    a = np.asarray(v, dtype=np.float64)
    return a / np.linalg.norm(a)


def _transfer_x(transfer: Transfer, levels: np.ndarray) -> np.ndarray:
    if transfer.space == "index":
        return np.arange(256, dtype=np.float64)
    return np.asarray(levels, dtype=np.float64)


def silhouette_curve(s: np.ndarray, width: Any, fade: Any, opacity: Any) -> np.ndarray:
    """``Sil(s)``: ``opacity`` for ``s <= width``, linear to 0 at ``width + fade``.

    ``width``, ``fade`` and ``opacity`` may be arrays broadcasting against ``s``.
    """
    s = np.asarray(s, dtype=np.float64)
    fade = np.asarray(fade, dtype=np.float64)
    safe = np.where(fade > 0, fade, 1.0)
    ramp = np.where(fade > 0, np.clip(1 - (s - width) / safe, 0.0, 1.0), 0.0)
    return np.asarray(opacity * np.where(s <= width, 1.0, ramp))


@functools.lru_cache(maxsize=64)
def _static_tables(
    parts: tuple[tuple[Transfer, Any, bool, tuple[Any, ...]], ...], levels_bytes: bytes
) -> tuple[np.ndarray, ...]:
    """The view-independent tables ``tf``, ``g1``, ``g2``, ``pos`` (float32, read-only).

    Cached on the (immutable) set parts and the volume's levels, so an orbit
    only rebuilds the direction-dependent tables.
    """
    levels = np.frombuffer(levels_bytes, dtype=np.float64)
    k = len(parts)
    byte_u = np.arange(256, dtype=np.float64) / 255.0
    tf_x = np.stack([_transfer_x(p[0], levels) for p in parts])
    tf = piecewise_many([p[0].points for p in parts], tf_x)

    g1 = np.ones((k, 256))
    g2 = np.ones((k, 256))
    on = [i for i, p in enumerate(parts) if p[1].enabled]
    if on:
        curves = [parts[i][1].tone for i in on] + [parts[i][1].outline for i in on]
        g = piecewise_many(curves, byte_u)[:, :, 0]
        g1[on] = g[: len(on)]
        g2[on] = g[len(on) :]

    pos = np.ones((k, 256, 4))
    on = [i for i, p in enumerate(parts) if p[2]]
    if on:
        pos[on] = piecewise_many([parts[i][3] for i in on], byte_u)
    out = tuple(a.astype(np.float32) for a in (tf, g1, g2, pos))
    for a in out:
        a.setflags(write=False)
    return out


def build_palettes(style: Style, view: View, meta: Any, camera: Camera | None = None) -> Palettes:
    """All palettes for one frame, vectorised over the sets.

    ``meta`` needs ``levels`` (256,), ``directions`` (240, 3) unit normals,
    ``dref`` and ``radius`` (a :class:`cluster.volume.VolumeMeta` has them).
    ``camera`` may be passed when the caller already built it from ``view``.
    Disabled sets are left out; when every set is disabled one fully
    transparent set is emitted so that K >= 1. The returned ``tf``, ``g1``,
    ``g2`` and ``pos`` arrays are shared between frames: treat them as read-only.
    """
    cam = camera if camera is not None else Camera.from_view(view)
    levels = np.ascontiguousarray(meta.levels, dtype=np.float64)
    normals = np.asarray(meta.directions, dtype=np.float64)[:N_DIRECTIONS]
    n = N_DIRECTIONS

    sets = style.enabled_sets
    names = tuple(s.name for s in sets)
    if not sets:
        sets = (_EMPTY_SET,)
    k = len(sets)
    parts = tuple(
        (rs.transfer, rs.gradient, rs.position.enabled, rs.position.points) for rs in sets
    )
    tf, g1, g2, pos = _static_tables(parts, levels.tobytes())
    tf2d = None
    if any(rs.transfer.primitives for rs in sets):
        tf, tf2d = transfer2d.tables(
            tuple(rs.transfer for rs in sets), tf.tobytes(), levels.tobytes()
        )

    light = cam.to_world(_unit(style.light))
    v = cam.eye_direction()
    h = light + v
    hn = float(np.sqrt(h @ h))
    h = h / hn if hn > 1e-9 else v
    # One product gives N.L, N.V, N.H for all 240 normals.
    ndl, ndv, ndh = (normals @ np.stack([light, v, h], axis=1)).T

    tone = np.ones((k, 256, 3), dtype=np.float32)
    on = [i for i, rs in enumerate(sets) if rs.tone.enabled]
    curves = [sets[i].tone.curve for i in on]  # (toon bands: built once for both tables)
    if on:
        t = piecewise_many(curves, np.append(ndl, 0.0))
        tone[on, :n] = t[:, :n]
        tone[on, n:] = t[:, n : n + 1]

    sil = np.zeros((k, 256), dtype=np.float32)
    width, fade, opacity, sil_on, strength, shininess = np.array(
        [
            (
                rs.silhouette.width,
                rs.silhouette.fade,
                rs.silhouette.opacity,
                rs.silhouette.enabled,
                rs.specular.strength * rs.specular.enabled,
                rs.specular.shininess,
            )
            for rs in sets
        ]
    ).T[:, :, None]
    sil[:, :n] = silhouette_curve(np.abs(ndv), width, fade, opacity * sil_on)

    spec = np.zeros((k, 256, 3), dtype=np.float32)
    sp_color = np.array([rs.specular.color for rs in sets])
    spec[:, :n] = (strength * np.maximum(ndh, 0.0) ** shininess)[:, :, None] * sp_color[:, None]

    tone_nl = np.ones((k, TONE_NL_ENTRIES, 3), dtype=np.float32)
    if on:
        tone_nl[on] = piecewise_many(curves, tone_nl_x())
    table = np.zeros((256, 3), dtype=np.float32)
    table[:n] = normals

    axis = np.tile(cam.forward, (k, 1))
    for i, rs in enumerate(sets):
        if rs.position.enabled:
            a = np.asarray(rs.position.axis, dtype=np.float64)
            if rs.position.space == "view":
                a = cam.to_world(a)
            axis[i] = a / np.sqrt(a @ a)

    sphere_on, sphere = spheres.sphere_tables(sets)
    if sphere_on.any():  # they replace Tone and Spec (docs/contract.md#lit-sphere)
        spheres.replace_tone(tone, spec, strength, sphere_on, sphere, normals, cam)

    dc = style.depth_cue
    f32 = np.float32
    return Palettes(
        tf=tf,
        tone=tone,
        sil=sil,
        spec=spec,
        g1=g1,
        g2=g2,
        pos=pos,
        pos_axis=axis.astype(f32),
        sil_color=np.array([rs.silhouette.color for rs in sets], dtype=f32),
        depth_near=np.array(dc.near if dc.enabled else (1.0, 1.0, 1.0), dtype=f32),
        depth_far=np.array(dc.far if dc.enabled else (1.0, 1.0, 1.0), dtype=f32),
        view_dir=cam.forward.astype(f32),
        radius=float(meta.radius),
        ds=float(style.sampling) * float(meta.dref),
        corr_exponent=float(style.sampling),
        background=np.array(style.background, dtype=f32),
        names=names,
        interpolated=style.classification == "interpolated",
        tone_nl=tone_nl,
        sil_params=np.stack([width[:, 0], fade[:, 0], (opacity * sil_on)[:, 0]], axis=1).astype(
            f32
        ),
        spec_params=np.stack([strength[:, 0], shininess[:, 0]], axis=1).astype(f32),
        spec_color=sp_color.astype(f32),
        lights=np.stack([light, v, h]).astype(f32),
        normals=table,
        sil_thickness=np.array(
            [(rs.silhouette.thickness or 0.0) * rs.silhouette.enabled for rs in sets], dtype=f32
        ),
        pixel_world=pixel_world(cam),
        dref=float(meta.dref),
        sphere_on=sphere_on,
        sphere=sphere,
        sphere_axes=np.stack([cam.right, cam.up]).astype(f32),
        hit_alpha=style.halo.hit_alpha,
        tf2d=tf2d,
    )


def pixel_world(cam: Camera) -> np.ndarray:
    """``(a, b)``: one pixel's world size at ``p`` is ``a + b * dot(p, forward)``."""
    per = 2.0 * cam.half_extent()[1] / cam.height
    if cam.projection == "orthographic":
        return np.array([per, 0.0])
    return np.array([-float(cam.eye @ cam.forward) * per, per])


#: Stands in when every set is disabled: renders nothing.
_EMPTY_SET = RenderSet(name="(none)", transfer=Transfer("index", ((0.0, 0.0, 0.0, 0.0, 0.0),)))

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
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from cluster.style.camera import Camera
from cluster.style.opacity import correct_opacity
from cluster.style.palettes import Palettes, build_palettes, silhouette_curve
from cluster.volume.kdtree import World
from cluster.volume.prepare import quantise_texels
from cluster.volume.resample import brick_taps, resample_fields, texel_geometry
from cluster.volume.types import OUTER_FACE_EPS

SOURCES = ("scalars", "magnitude", "codebook", "resampling", "spacing")
REFERENCE_SAMPLING = 0.125
#: Rays stop once their transmittance falls below this (an error of at most 1e-4).
TRANSMITTANCE_EPS = 1e-4
_UNITS = (("tf", 4), ("tone", 3), ("sil", 1), ("spec", 3), ("g1", 1), ("g2", 1))


@dataclass(frozen=True)
class Sources:
    """Which error sources are on (done as the product does them)."""

    scalars: bool = False
    magnitude: bool = False
    codebook: bool = False
    resampling: bool = False
    spacing: bool = False

    @classmethod
    def product(cls) -> Sources:
        return cls(*(True for _ in SOURCES))

    @classmethod
    def only(cls, name: str) -> Sources:
        return dataclasses.replace(cls(), **{name: True})

    def without(self, name: str) -> Sources:
        return dataclasses.replace(self, **{name: False})


@dataclass
class Grid:
    """Float samples on a regular lattice: voxel ``(k, j, i)`` at ``origin + (i, j, k) * step``."""

    value: np.ndarray  # (nz, ny, nx)
    gradient: np.ndarray  # (nz, ny, nx, 3) xyz, data units per physical length
    origin_xyz: np.ndarray
    step_xyz: np.ndarray
    lo_xyz: np.ndarray  # the box whose samples are drawn
    hi_xyz: np.ndarray
    _bytes: dict[Any, Any] = dataclasses.field(default_factory=dict, repr=False, compare=False)
    _units: dict[Any, Any] = dataclasses.field(default_factory=dict, repr=False, compare=False)

    def forget(self) -> None:
        """Drop the cached unit outputs (they hold several bytes per voxel and variant)."""
        self._units.clear()

    def prepared_bytes(self, meta: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Scalar index, direction index and magnitude byte of every voxel, as prep makes them.

        Computed once per grid and quantiser: they do not depend on the style or view.
        """
        key = (float(meta.magnitude_scale), np.asarray(meta.thresholds).tobytes())
        if key not in self._bytes:
            thresholds = np.asarray(meta.thresholds, dtype=np.float32)
            self._bytes[key] = quantise_texels(
                self.value.astype(np.float32),
                self.gradient.astype(np.float32),
                thresholds,
                float(meta.magnitude_scale),
            )
        out: tuple[np.ndarray, np.ndarray, np.ndarray] = self._bytes[key]
        return out


def input_grid(data: np.ndarray, spacing_zyx: tuple[float, float, float]) -> Grid:
    """The input's own voxels, float64, with central differences (clamped at the faces)."""
    world = World(tuple(int(n) for n in data.shape), spacing_zyx)  # type: ignore[arg-type]
    f = np.asarray(data, dtype=np.float64)
    p = np.pad(f, 1, mode="edge")
    core = (slice(1, -1),) * 3
    grads = []
    for axis in (2, 1, 0):  # x, y, z
        hi, lo = list(core), list(core)
        hi[axis], lo[axis] = slice(2, None), slice(None, -2)
        grads.append((p[tuple(hi)] - p[tuple(lo)]) / (2.0 * spacing_zyx[axis]))
    half = world.world_size_xyz / 2
    step = world.spacing_xyz * world.scale
    return Grid(f, np.stack(grads, axis=-1), -half + step / 2, step, -half, half)


def brick_grid(data: np.ndarray, meta: Any, index: int = 0) -> Grid:
    """Brick ``index``'s texels before quantisation (prep's own resampling, float32)."""
    info = meta.bricks[index]
    lo, hi = np.array(info["lo_xyz"], float), np.array(info["hi_xyz"], float)
    world = World(tuple(meta.shape_zyx), tuple(meta.spacing_zyx))
    taps = brick_taps(world, lo, hi, meta.brick)
    f, g = resample_fields(data, tuple(meta.spacing_zyx), taps, (0, meta.brick))
    origin, step = texel_geometry(lo, hi, meta.brick)
    return Grid(f, g, origin, step, lo, hi)


def _lights(style: Any, cam: Camera) -> np.ndarray:
    """World L, V, H as rows (as build_palettes makes them)."""
    light = cam.to_world(np.asarray(style.light, float) / np.linalg.norm(style.light))
    v = cam.eye_direction()
    h = light + v
    n = float(np.sqrt(h @ h))
    return np.stack([light, v, h / n if n > 1e-9 else v])


def curve(points: Any, x: np.ndarray, channels: slice = slice(1, None)) -> np.ndarray:
    """:func:`cluster.style.palettes.piecewise` as one ``np.interp`` per channel (faster on
    millions of voxels; the same clamping and right-hand value at a step)."""
    pts = np.asarray(points, dtype=np.float64)
    return np.stack([np.interp(x, pts[:, 0], col) for col in pts[:, channels].T], axis=-1)


def _exact_tf(
    rs: Any, value: np.ndarray, meta: Any, channels: slice = slice(1, None)
) -> np.ndarray:
    x = value
    if rs.transfer.space == "index":  # a fractional index between the levels
        x = np.interp(value, np.asarray(meta.levels, float), np.arange(256.0))
    return curve(rs.transfer.points, x, channels)


def octahedral(normals: np.ndarray, bits: int = 8) -> np.ndarray:
    """Unit ``normals`` (N, 3) rounded to an octahedral code of ``bits`` per coordinate, decoded.

    The 16-bit direction codebook of the design in docs/performance.md ("Image
    quality"): two bytes per texel, 65536 directions; a direction palette is a
    256 x 256 texture evaluated at these decoded normals.
    """
    n = np.asarray(normals, dtype=np.float64)
    p = n[:, :2] / np.abs(n).sum(axis=1, keepdims=True)
    low = n[:, 2] < 0
    sign = np.where(p[low] >= 0, 1.0, -1.0)
    p[low] = (1.0 - np.abs(p[low][:, ::-1])) * sign
    top = (1 << bits) - 1
    f = np.rint((p * 0.5 + 0.5) * top) / top * 2 - 1
    out = np.concatenate([f, (1 - np.abs(f).sum(axis=1))[:, None]], axis=1)
    t = np.maximum(-out[:, 2], 0.0)[:, None]
    out[:, :2] -= np.where(out[:, :2] >= 0, t, -t)
    unit: np.ndarray = out / np.linalg.norm(out, axis=1, keepdims=True)
    return unit


def _tf_units(
    v: np.ndarray, s_idx: np.ndarray, style: Any, pal: Palettes, meta: Any, on: bool
) -> dict[str, np.ndarray]:
    if on or not style.enabled_sets:
        return {"tf": pal.tf[:, s_idx]}
    return {"tf": np.stack([_exact_tf(rs, v, meta) for rs in style.enabled_sets])}


def _g_units(
    g: np.ndarray, mbyte: np.ndarray, style: Any, pal: Palettes, meta: Any, on: bool
) -> dict[str, np.ndarray]:
    sets = style.enabled_sets
    if on or not sets:
        return {"g1": pal.g1[:, mbyte, None], "g2": pal.g2[:, mbyte, None]}
    m = np.clip(np.sqrt(np.einsum("ij,ij->i", g, g)) / float(meta.magnitude_scale), 0.0, 1.0)
    out = {}
    for name, attr in (("g1", "tone"), ("g2", "outline")):
        out[name] = np.stack(
            [
                curve(getattr(rs.gradient, attr), m)
                if rs.gradient.enabled
                else np.ones((len(g), 1))
                for rs in sets
            ]
        )
    return out


def _dir_units(  # noqa: PLR0913
    g: np.ndarray,
    mbyte: np.ndarray,
    d_idx: np.ndarray,
    style: Any,
    pal: Palettes,
    cam: Camera,
    on: bool,
    codebook: str,
) -> dict[str, np.ndarray]:
    """tone, sil, spec; ``codebook`` "oct16" (with ``on``): see :func:`octahedral`."""
    sets = style.enabled_sets
    if (on and codebook == "240") or not sets:
        return {
            "tone": pal.tone[:, d_idx],
            "sil": pal.sil[:, d_idx, None],
            "spec": pal.spec[:, d_idx],
        }
    k, n = pal.count, len(g)
    mag = np.sqrt(np.einsum("ij,ij->i", g, g))
    live = mag > 0
    normal = -g / np.where(live, mag, 1.0)[:, None]
    if on:  # the 16-bit code; "no gradient" as the 8-bit magnitude byte says
        live &= mbyte > 0
        normal[live] = octahedral(normal[live])
    ndl, ndv, ndh = (normal @ _lights(style, cam).T).T
    tone, sil, spec = np.ones((k, n, 3)), np.zeros((k, n, 1)), np.zeros((k, n, 3))
    for i, rs in enumerate(sets):
        if rs.tone.enabled:
            tone[i] = curve(rs.tone.keys, np.where(live, ndl, 0.0))
        if rs.silhouette.enabled:
            s = rs.silhouette
            sil[i, :, 0] = silhouette_curve(np.abs(ndv), s.width, s.fade, s.opacity) * live
        if rs.specular.enabled:
            sp = rs.specular
            lit = np.where(live & (ndh > 1e-3), ndh, 0.0)  # no denormals: the lobe is < 1e-24
            spec[i] = (sp.strength * lit**sp.shininess)[:, None] * np.asarray(sp.color, float)
    return {"tone": tone, "sil": sil, "spec": spec}


@dataclass
class _Classified:
    """Unit outputs per voxel over a crop of the grid: varying channels stacked, others constant."""

    alpha: np.ndarray  # (cz, cy, cx, K) float32: TF alpha of each set
    stack: np.ndarray  # (cz, cy, cx, C) float32
    layout: dict[str, Any]  # unit -> (K, c) constant array or slice into stack
    offset_xyz: np.ndarray  # crop's first voxel
    shape_xyz: np.ndarray


def _bounds(mask: np.ndarray) -> tuple[list[int], list[int]]:
    """Per axis (zyx): the first and one past the last index of ``mask``, widened by one."""
    lo, hi = [], []
    for a in range(3):
        hit = np.flatnonzero(mask.any(axis=tuple(b for b in range(3) if b != a)))
        lo.append(max(0, int(hit[0]) - 1))
        hi.append(min(mask.shape[a], int(hit[-1]) + 2))
    return lo, hi


def _style_key(style: Any) -> str:
    return repr(dataclasses.replace(style, sampling=1.0))  # classification ignores sampling


def classify_grid(
    grid: Grid,
    style: Any,
    pal: Palettes,
    meta: Any,
    cam: Camera,
    src: Sources,
    codebook: str = "240",
) -> _Classified | None:
    """Classify every voxel that can touch a sample with non-zero opacity (None: none can).

    Each unit group (TF; G1, G2; tone, sil, spec) is cached on the grid per style
    and switch, so the variants of one frame share what they have in common.
    """
    v = grid.value
    full = grid.prepared_bytes(meta)
    skey = _style_key(style)
    cache = grid._units
    if ("crop", skey) not in cache:
        # The union of both TF variants' visible voxels, so every variant shares one crop.
        alpha = np.any(pal.tf[:, full[0], 3] > 0, axis=0)
        for rs in style.enabled_sets:
            alpha |= (_exact_tf(rs, v.ravel(), meta, slice(4, 5))[:, 0] > 0).reshape(v.shape)
        cache["crop", skey] = _bounds(alpha) if alpha.any() else None
    bounds = cache["crop", skey]
    if bounds is None:
        return None
    # Every corner of a sample with non-zero opacity lies within one voxel of an
    # opaque one, and the crop's outer layer is transparent, so clamping to it is safe.
    lo, hi = bounds
    crop = tuple(slice(a, b) for a, b in zip(lo, hi, strict=True))
    shape = v[crop].shape

    def part(i: int) -> np.ndarray:
        return full[i][crop].ravel()

    def grads() -> np.ndarray:
        return grid.gradient[crop].reshape(-1, 3)

    view_key = (tuple(cam.forward), tuple(cam.up), tuple(cam.eye), cam.projection)
    groups: dict[tuple[Any, ...], Callable[[], dict[str, np.ndarray]]] = {
        ("tf", src.scalars): lambda: _tf_units(
            v[crop].ravel(), part(0), style, pal, meta, src.scalars
        ),
        ("g", src.magnitude): lambda: _g_units(grads(), part(2), style, pal, meta, src.magnitude),
        ("dir", src.codebook, codebook if src.codebook else "", view_key): lambda: _dir_units(
            grads(), part(2), part(1), style, pal, cam, src.codebook, codebook
        ),
    }
    units: dict[str, Any] = {}
    for gkey, make in groups.items():
        key = (skey, *gkey)
        if key not in cache:
            cache[key] = {
                name: (u[:, 0].astype(np.float64) if name != "tf" and np.all(u == u[:, :1])
                       else np.moveaxis(u, 0, 1).reshape(u.shape[1], -1).astype(np.float32))
                for name, u in make().items()
            }  # fmt: skip
        units.update(cache[key])
    chans, layout, c = [], {}, 0
    for name, _ in _UNITS:
        u = units[name]
        if u.dtype == np.float64:  # constant over the crop: (K, width)
            layout[name] = u
            continue
        layout[name] = slice(c, c + u.shape[1])
        c += u.shape[1]
        chans.append(u)
    stack = np.concatenate(chans, axis=1).reshape(*shape, c)
    k = pal.count
    a = np.ascontiguousarray(units["tf"].reshape(-1, k, 4)[:, :, 3].reshape(*shape, k))
    return _Classified(a, stack, layout, np.array(lo[::-1]), np.array(shape[::-1]))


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
    """Is numba (the bench extra) installed, so :func:`march` can use the compiled loop?"""
    import importlib.util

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

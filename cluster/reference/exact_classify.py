"""Unit outputs per voxel for the exact reference frame, each unit exact or as prep makes it.

::

    Grid + style + palettes + Sources --classify_grid--> _Classified
        TF        (scalars:   the palette at the Lloyd-Max index | the TF at the value)
        G1, G2    (magnitude: the palette at the 8-bit byte      | the curves at |grad|)
        tone, sil, spec (codebook: the palette at the direction index
                                   | the lighting of the exact normal, or of its
                                     16-bit octahedral code)

Classification runs once per frame over the grid, cropped to the voxels that
can touch a visible sample, and is cached on the grid per style and switch.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from cluster.reference.exact_contours import exact_units
from cluster.reference.exact_grid import Grid, Sources
from cluster.style import spheres
from cluster.style.camera import Camera
from cluster.style.palettes import Palettes, silhouette_curve
from cluster.style.transfer2d import evaluate_at, mag_entry

_UNITS = (("tf", 4), ("tone", 3), ("sil", 1), ("spec", 3), ("g1", 1), ("g2", 1))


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
    rs: Any, value: np.ndarray, meta: Any, channels: slice = slice(1, None), mag: Any = None
) -> np.ndarray:
    """The set's TF at ``value`` (data units); a 2-D TF also at ``mag``, the normalised
    gradient magnitude (docs/contract.md#2-d-transfer-functions)."""
    x = value
    if rs.transfer.space == "index":  # a fractional index between the levels
        x = np.interp(value, np.asarray(meta.levels, float), np.arange(256.0))
    if rs.transfer.primitives:
        rgba = evaluate_at(rs.transfer.primitives, x, mag)
        stop = None if channels.stop is None else channels.stop - 1
        return rgba[:, channels.start - 1 : stop]
    return curve(rs.transfer.points, x, channels)


def exact_magnitude(g: np.ndarray, meta: Any) -> np.ndarray:
    """The normalised gradient magnitude ``min(|grad| / magnitude_scale, 1)`` of ``g`` (N, 3)."""
    length = np.sqrt(np.einsum("ij,ij->i", g, g))
    m: np.ndarray = np.clip(length / float(meta.magnitude_scale), 0.0, 1.0)
    return m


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


def _tf_units(  # noqa: PLR0913
    v: np.ndarray,
    s_idx: np.ndarray,
    style: Any,
    pal: Palettes,
    meta: Any,
    on: bool,
    grads: Callable[[], np.ndarray],
    mbyte: np.ndarray,
) -> dict[str, np.ndarray]:
    """TF per voxel; a 2-D TF (``Palettes.tf2d``) reads the voxel's magnitude too: its
    byte's row of the table, or the exact magnitude (the TF evaluated exactly)."""
    if on or not style.enabled_sets:
        if pal.tf2d is not None:
            return {"tf": pal.tf2d[:, s_idx, mag_entry(mbyte)]}
        return {"tf": pal.tf[:, s_idx]}
    sets = style.enabled_sets
    mag = exact_magnitude(grads(), meta) if any(rs.transfer.primitives for rs in sets) else None
    return {"tf": np.stack([_exact_tf(rs, v, meta, mag=mag) for rs in sets])}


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
            tone[i] = curve(rs.tone.curve, np.where(live, ndl, 0.0))
        if rs.silhouette.enabled:
            s = rs.silhouette
            sil[i, :, 0] = silhouette_curve(np.abs(ndv), s.width, s.fade, s.opacity) * live
        if rs.specular.enabled:
            sp = rs.specular
            lit = np.where(live & (ndh > 1e-3), ndh, 0.0)  # no denormals: the lobe is < 1e-24
            spec[i] = (sp.strength * lit**sp.shininess)[:, None] * np.asarray(sp.color, float)
        if rs.lit_sphere.enabled:  # instead of Tone and Spec (docs/contract.md#lit-sphere)
            tone[i] = spheres.shade_normals(rs.lit_sphere, normal, live, cam)
            spec[i] = 0.0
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
        mag = None
        if any(rs.transfer.primitives for rs in style.enabled_sets):
            mag = exact_magnitude(grid.gradient.reshape(-1, 3), meta)
        for rs in style.enabled_sets:
            a = _exact_tf(rs, v.ravel(), meta, slice(4, 5), mag)[:, 0]
            alpha |= (a > 0).reshape(v.shape)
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

    # (with the pixel size: curvature contours depend on it)
    view_key = (tuple(cam.forward), tuple(cam.up), tuple(cam.eye), cam.projection,
                tuple(pal.pixel_world))  # fmt: skip
    groups: dict[tuple[Any, ...], Callable[[], dict[str, np.ndarray]]] = {
        ("tf", src.scalars): lambda: _tf_units(
            v[crop].ravel(), part(0), style, pal, meta, src.scalars, grads, part(2)
        ),
        ("g", src.magnitude): lambda: _g_units(grads(), part(2), style, pal, meta, src.magnitude),
        ("dir", src.codebook, codebook if src.codebook else "", view_key): lambda: exact_units(
            _dir_units(grads(), part(2), part(1), style, pal, cam, src.codebook, codebook),
            grid,
            crop,
            style,
            pal,
            meta,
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

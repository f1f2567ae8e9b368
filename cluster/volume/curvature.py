"""Per-texel principal curvatures for curvature-controlled contours (docs/format.md).

::

    data --second differences (one voxel each side, like the gradient)-->
         Hessian H (6 components, float32)
         --Catmull-Rom resample (the gradient's taps)--> H and grad f per texel
         --tangent plane of N = -grad f / |grad f|--> -P H P / |grad f|
         --2 x 2 eigen--> kappa1 >= kappa2, e1 --> three bytes per texel

The three bytes (``Brick.curvature``, ``(Bz, By, Bx, 3)`` uint8):

- ``kappa1``, ``kappa2`` in units of ``1 / dref``, clamped to ``[-1, 1]`` and
  stored as ``128 + rint(127 sign(k) sqrt(|k|))`` (128: flat; the square root
  keeps a few per cent of resolution down to radii of 100 voxels);
- ``e1``: the codebook index nearest to the principal direction of ``kappa1``
  (a line: its sign does not matter), 255 where the texel has no gradient.

A curvature is positive where the surface bends away from ``N`` (a ball of
high values: ``1 / R``), so ``kappa_v = kappa2 + (kappa1 - kappa2) c`` with
``c = (e1 . V)^2 / (1 - (N . V)^2)`` is the normal curvature along the view
direction (docs/contract.md#curvature-contours).

The second differences read the same ghost region as the central-difference
gradient (one voxel beyond each texel tap, clamped at the volume's faces): the
mixed terms take the diagonal neighbours of that region, so a brick's texels
equal the whole volume's, and split == unsplit holds as for the gradient.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .codebook import NO_GRADIENT, direction_index
from .resample import AxisTaps, apply_axis, resample_fields

#: Byte of zero curvature and the code's half range.
FLAT = 128
_HALF = 127.0


def encode(k: np.ndarray) -> np.ndarray:
    """Curvatures in units of 1 / dref -> bytes (clamped to [-1, 1], square-root scale)."""
    x = np.clip(np.asarray(k, dtype=np.float64), -1.0, 1.0)
    return np.rint(FLAT + _HALF * np.sign(x) * np.sqrt(np.abs(x))).astype(np.uint8)


def decode_table() -> np.ndarray:
    """(256,) float64: the curvature (units of 1 / dref) of every byte (byte 0 as byte 1)."""
    u = (np.maximum(np.arange(256, dtype=np.float64), 1.0) - FLAT) / _HALF
    return np.asarray(np.sign(u) * u * u)


def hessian_region(
    data: np.ndarray,
    lo_zyx: Sequence[int],
    hi_zyx: Sequence[int],
    spacing_zyx: Sequence[float],
) -> list[np.ndarray]:
    """The six second derivatives (zz, yy, xx, zy, zx, yx) on the voxel range ``[lo, hi)``.

    ``f[i+1] - 2 f[i] + f[i-1]`` over ``s^2`` and the four-corner mixed
    difference over ``4 s_a s_b``; indices clamped at the volume's faces.
    """
    shape = data.shape
    rlo = [max(0, int(lo_zyx[a]) - 1) for a in range(3)]
    rhi = [min(shape[a], int(hi_zyx[a]) + 1) for a in range(3)]
    f = np.asarray(data[rlo[0] : rhi[0], rlo[1] : rhi[1], rlo[2] : rhi[2]], dtype=np.float32)
    pad = [(1 - (int(lo_zyx[a]) - rlo[a]), 1 - (rhi[a] - int(hi_zyx[a]))) for a in range(3)]
    if any(p != (0, 0) for p in pad):
        f = np.pad(f, pad, mode="edge")

    def shifted(offsets: Sequence[int]) -> np.ndarray:
        sl = tuple(slice(1 + o, f.shape[a] - 1 + o) for a, o in enumerate(offsets))
        return f[sl]

    core = shifted((0, 0, 0))
    out = []
    for a in range(3):
        plus = [0, 0, 0]
        plus[a] = 1
        minus = [0, 0, 0]
        minus[a] = -1
        h = shifted(plus) - 2 * core + shifted(minus)
        out.append(h * np.float32(1.0 / (spacing_zyx[a] ** 2)))
    for a, b in ((0, 1), (0, 2), (1, 2)):

        def off(sa: int, sb: int, a: int = a, b: int = b) -> np.ndarray:
            o = [0, 0, 0]
            o[a], o[b] = sa, sb
            return shifted(o)

        h = off(1, 1) - off(1, -1) - off(-1, 1) + off(-1, -1)
        out.append(h * np.float32(0.25 / (spacing_zyx[a] * spacing_zyx[b])))
    return out


def principal(
    grad_xyz: np.ndarray, hess_xyz: np.ndarray, live: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Principal curvatures (kappa1 >= kappa2, physical units) and e1 (xyz) per texel.

    ``grad_xyz`` (..., 3), ``hess_xyz`` (..., 3, 3); texels not ``live`` get 0.
    """
    g = grad_xyz.astype(np.float64)
    length = np.sqrt((g * g).sum(axis=-1))
    safe = np.where(live, length, 1.0)
    n = -g / safe[..., None]
    ref = np.zeros_like(n)
    use_x = np.abs(n[..., 0]) < 0.9
    ref[..., 0] = use_x
    ref[..., 1] = ~use_x
    t1 = ref - (ref * n).sum(axis=-1)[..., None] * n
    t1 /= np.maximum(np.sqrt((t1 * t1).sum(axis=-1)), 1e-30)[..., None]
    t2 = np.cross(n, t1)
    h = hess_xyz.astype(np.float64)

    def form(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        return np.asarray(-np.einsum("...i,...ij,...j->...", a, h, b) / safe)

    m11, m22, m12 = form(t1, t1), form(t2, t2), form(t1, t2)
    mean = 0.5 * (m11 + m22)
    r = np.sqrt((0.5 * (m11 - m22)) ** 2 + m12 * m12)
    theta = 0.5 * np.arctan2(2 * m12, m11 - m22)
    e1 = np.cos(theta)[..., None] * t1 + np.sin(theta)[..., None] * t2
    k1 = np.where(live, mean + r, 0.0)
    k2 = np.where(live, mean - r, 0.0)
    return k1, k2, e1


def curvature_bytes(
    grad_xyz: np.ndarray, hess_xyz: np.ndarray, live: np.ndarray, unit: float
) -> np.ndarray:
    """(..., 3) uint8 texels (kappa1, kappa2, e1 index); ``unit``: physical length of dref."""
    k1, k2, e1 = principal(grad_xyz, hess_xyz, live)
    out = np.empty(live.shape + (3,), np.uint8)
    out[..., 0] = encode(k1 * unit)
    out[..., 1] = encode(k2 * unit)
    e = np.full(live.shape, NO_GRADIENT, np.uint8)
    e[live] = direction_index(e1[live])
    out[..., 2] = e
    return out


def resample_hessian(
    data: np.ndarray,
    spacing_zyx: Sequence[float],
    taps: list[AxisTaps],
    z_range: tuple[int, int],
) -> np.ndarray:
    """Texel rows ``z_range``: the Hessian (tz, By, Bx, 3, 3), xyz, resampled like the gradient."""
    tz, ty, tx = taps
    t0, t1 = z_range
    zsub = AxisTaps(tz.index[t0:t1], tz.weight[t0:t1])
    lo = (zsub.lo, ty.lo, tx.lo)
    hi = (zsub.hi, ty.hi, tx.hi)
    fields = hessian_region(data, lo, hi, spacing_zyx)
    res = []
    for fld in fields:
        r = apply_axis(fld, zsub, 0, lo[0])
        r = apply_axis(r, ty, 1, lo[1])
        res.append(apply_axis(r, tx, 2, lo[2]))
    zz, yy, xx, zy, zx, yx = res
    rows = [[xx, yx, zx], [yx, yy, zy], [zx, zy, zz]]
    return np.stack([np.stack(row, axis=-1) for row in rows], axis=-2)


def brick_curvature(
    data: np.ndarray,
    spacing_zyx: Sequence[float],
    taps: list[AxisTaps],
    shape_zyx: Sequence[int],
    magnitude: np.ndarray,
    unit: float,
    rows: int,
) -> np.ndarray:
    """One brick's curvature texels, ``rows`` texel rows at a time (``magnitude``: its bytes)."""
    out = np.empty(tuple(shape_zyx) + (3,), np.uint8)
    for t0 in range(0, int(shape_zyx[0]), rows):
        t1 = min(int(shape_zyx[0]), t0 + rows)
        _f, g = resample_fields(data, tuple(spacing_zyx), taps, (t0, t1))  # type: ignore[arg-type]
        h = resample_hessian(data, spacing_zyx, taps, (t0, t1))
        out[t0:t1] = curvature_bytes(g, h, magnitude[t0:t1] > 0, unit)
    return out

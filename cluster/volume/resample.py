"""Central-difference gradients and separable Catmull-Rom resampling.

Conventions (docs/contract.md#conventions, "Bricks and texels"): a brick
owning the world box ``[lo, hi]`` gets ``B`` texels along an axis (``B`` may
differ between axes: cluster.volume.bricksize), ``step = (hi - lo) / (B - 2)``,
``origin = lo - step / 2``. A texel's value
is the input's Catmull-Rom interpolant at its centre (4 taps per axis,
indices clamped to the volume); gradients are central differences
``(f[i+1] - f[i-1]) / (2 s)`` with indices clamped at the volume's faces,
resampled the same way.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from .kdtree import World


def catmull_rom(t: np.ndarray) -> np.ndarray:
    """(..., 4) weights of taps floor(u)-1 .. floor(u)+2 at fraction ``t``."""
    t = np.asarray(t, dtype=np.float64)[..., None]
    t2, t3 = t * t, t * t * t
    w = np.concatenate(
        [
            (-t3 + 2 * t2 - t) / 2,
            (3 * t3 - 5 * t2 + 2) / 2,
            (-3 * t3 + 4 * t2 + t) / 2,
            (t3 - t2) / 2,
        ],
        axis=-1,
    )
    return w


@dataclass(frozen=True)
class AxisTaps:
    """Taps of one axis: global voxel indices (B, 4) and weights (B, 4)."""

    index: np.ndarray
    weight: np.ndarray

    @property
    def lo(self) -> int:
        return int(self.index.min())

    @property
    def hi(self) -> int:
        return int(self.index.max()) + 1


def texel_geometry(
    lo_xyz: ArrayLike, hi_xyz: ArrayLike, brick: int | Sequence[int]
) -> tuple[np.ndarray, np.ndarray]:
    """Origin and step (xyz) of a brick of ``brick`` texels per axis (one number, or x, y, z)."""
    step = (np.asarray(hi_xyz, float) - np.asarray(lo_xyz, float)) / (_texels_xyz(brick) - 2)
    origin = np.asarray(lo_xyz, float) - step / 2
    return origin, step


def axis_taps(world: World, axis_xyz: int, positions: np.ndarray) -> AxisTaps:
    """Catmull-Rom taps for world coordinates along one axis (clamped to the volume)."""
    n = int(world.shape_xyz[axis_xyz])
    u = world.to_voxel(axis_xyz, positions)
    i0 = np.floor(u)
    w = catmull_rom(u - i0)
    idx = np.clip(i0.astype(np.int64)[:, None] + np.arange(-1, 3)[None, :], 0, n - 1)
    return AxisTaps(idx, w)


def _texels_xyz(brick: int | Sequence[int]) -> np.ndarray:
    return np.broadcast_to(np.asarray(brick, dtype=np.int64), (3,))


def brick_taps(
    world: World, lo_xyz: ArrayLike, hi_xyz: ArrayLike, brick: int | Sequence[int]
) -> list[AxisTaps]:
    """Taps for every texel axis of a brick (``brick`` texels: one number, or x, y, z); zyx."""
    origin, step = texel_geometry(lo_xyz, hi_xyz, brick)
    n = _texels_xyz(brick)
    return [axis_taps(world, a, origin[a] + np.arange(n[a]) * step[a]) for a in (2, 1, 0)]


def apply_axis(a: np.ndarray, taps: AxisTaps, axis: int, offset: int) -> np.ndarray:
    """Resample ``a`` along ``axis``; ``a``'s index 0 is global voxel ``offset``."""
    idx = taps.index - offset
    w = taps.weight.astype(np.float32)
    shape = [1] * a.ndim
    shape[axis] = -1
    out = np.take(a, idx[:, 0], axis=axis)
    out *= w[:, 0].reshape(shape)
    tmp = np.empty_like(out)
    for k in range(1, 4):
        np.take(a, idx[:, k], axis=axis, out=tmp)
        tmp *= w[:, k].reshape(shape)
        out += tmp
    return out


def gradient_region(
    data: np.ndarray,
    lo_zyx: tuple[int, int, int],
    hi_zyx: tuple[int, int, int],
    spacing_zyx: tuple[float, float, float],
) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Scalar (float32) and gradient (gz, gy, gx) on the voxel range ``[lo, hi)``.

    Reads one more voxel on each side where the volume has one, so the result
    equals the whole volume's gradient restricted to the range.
    """
    shape = data.shape
    rlo = [max(0, lo_zyx[a] - 1) for a in range(3)]
    rhi = [min(shape[a], hi_zyx[a] + 1) for a in range(3)]
    f = np.asarray(data[rlo[0] : rhi[0], rlo[1] : rhi[1], rlo[2] : rhi[2]], dtype=np.float32)
    pad = [(1 - (lo_zyx[a] - rlo[a]), 1 - (rhi[a] - hi_zyx[a])) for a in range(3)]
    if any(p != (0, 0) for p in pad):
        f = np.pad(f, pad, mode="edge")
    core = f[1:-1, 1:-1, 1:-1]
    grads = []
    for a in range(3):
        hi_sl = [slice(1, -1)] * 3
        lo_sl = [slice(1, -1)] * 3
        hi_sl[a] = slice(2, None)
        lo_sl[a] = slice(None, -2)
        g = f[tuple(hi_sl)] - f[tuple(lo_sl)]
        g *= np.float32(0.5 / spacing_zyx[a])
        grads.append(g)
    return np.ascontiguousarray(core), (grads[0], grads[1], grads[2])


def resample_fields(
    data: np.ndarray,
    spacing_zyx: tuple[float, float, float],
    taps: list[AxisTaps],
    z_range: tuple[int, int],
) -> tuple[np.ndarray, np.ndarray]:
    """Texel rows ``z_range`` of one brick: scalar (tz, By, Bx) and gradient (tz, By, Bx, 3) xyz.

    Values are float32 before quantisation (used by prepare and by tests).
    """
    tz, ty, tx = taps
    t0, t1 = z_range
    zsub = AxisTaps(tz.index[t0:t1], tz.weight[t0:t1])
    lo = (zsub.lo, ty.lo, tx.lo)
    hi = (zsub.hi, ty.hi, tx.hi)
    f, grads = gradient_region(data, lo, hi, spacing_zyx)
    out = []
    for field in (f, grads[2], grads[1], grads[0]):
        r = apply_axis(field, zsub, 0, lo[0])
        r = apply_axis(r, ty, 1, lo[1])
        r = apply_axis(r, tx, 2, lo[2])
        out.append(r)
    return out[0], np.stack(out[1:], axis=-1)


def block_summary(scalar: np.ndarray, block: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """Min and max over each ``block``^3 group of texels plus one texel on the upper side."""
    mn, mx = scalar, scalar
    for axis in range(3):
        mn = _block_reduce(mn, axis, block, np.minimum)
        mx = _block_reduce(mx, axis, block, np.maximum)
    return mn, mx


def _block_reduce(a: np.ndarray, axis: int, block: int, op: np.ufunc) -> np.ndarray:
    n = a.shape[axis]
    nb = -(-n // block)
    pad = nb * block - n
    a_m = np.moveaxis(a, axis, 0)
    if pad:
        a_p = np.concatenate([a_m, np.repeat(a_m[-1:], pad, axis=0)], axis=0)
    else:
        a_p = a_m
    red = op.reduce(a_p.reshape((nb, block) + a_p.shape[1:]), axis=1)
    extra = a_m[block::block]  # first texel of the next block
    red[: len(extra)] = op(red[: len(extra)], extra)
    return np.ascontiguousarray(np.moveaxis(red, 0, axis))

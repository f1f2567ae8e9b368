"""The level-of-detail pyramid: coarser levels 1..N of every brick (``prep --levels N``).

::

    input voxels --Gaussian pre-filter (sigma_k, per axis)--> Blurred (lazy, region by region)
        --level k's lattice (pitch 2^k level-0 texels) over the brick's box, ghosts included-->
        Catmull-Rom resample, gradients --level 0's Lloyd-Max table, codebook, magnitude scale-->
        level k's scalar / direction / magnitude bytes (+ 8^3 block min/max)

Level ``k`` of a brick covers the same world box as level 0 with about
``2^k`` times fewer texels per axis, taken from one lattice per level
(:func:`level_positions`) with a ghost texel beyond each face, so
neighbouring bricks hold the same texels at every level. The pre-filter
has a standard deviation of ``PREFILTER * 2^(k-1)`` level-0 texels along
each axis (in input voxels: that times the file's resampling factor) and is
exact region by region (each region is read with the filter's reach around
it), so a brick's levels are the same whatever the brick count.

The floor: level ``k`` exists when the volume's shortest side still spans
``FLOOR_VOXELS`` voxels at it (``min(shape) / 2^k >= FLOOR_VOXELS``).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Any

import numpy as np

from cluster.errors import UserError

from .bricksize import resample_factors
from .kdtree import World
from .resample import axis_taps, block_summary, resample_fields
from .types import Brick, Volume, VolumeMeta

#: A level exists while the volume's shortest side spans at least this many voxels at it.
FLOOR_VOXELS = 8
#: The pre-filter's standard deviation at level 1, in level-0 texels (doubling per level).
PREFILTER = 0.5
#: The Gaussian's reach, in standard deviations (scipy.ndimage's ``truncate``).
TRUNCATE = 4.0


def max_levels(shape_zyx: tuple[int, ...]) -> int:
    """The most coarser levels a volume of ``shape_zyx`` voxels has above the floor."""
    shortest = min(int(n) for n in shape_zyx)
    return max(0, int(math.floor(math.log2(shortest / FLOOR_VOXELS)))) if shortest else 0


def check_levels(levels: Any, shape_zyx: tuple[int, ...]) -> int:
    """``--levels`` checked against the volume: the level count, or a UserError naming it."""
    if not isinstance(levels, int | np.integer) or isinstance(levels, bool) or levels < 0:
        raise UserError(f"--levels must be an integer >= 0, got {levels!r}")
    most = max_levels(shape_zyx)
    if levels > most:
        side = min(int(n) for n in shape_zyx)
        plural = "" if most == 1 else "s"
        raise UserError(
            f"--levels {levels}: a volume of {'x'.join(str(n) for n in shape_zyx[::-1])} "
            f"voxels has at most {most} coarser level{plural} (the floor: its shortest side, "
            f"{side} voxels, spans >= {FLOOR_VOXELS} voxels at every level)"
        )
    return int(levels)


def level_pitch(meta: VolumeMeta, k: int) -> np.ndarray:
    """World distance between level-``k`` texel centres along x, y, z: ``2^k`` level-0
    texels (voxels for native bricks; the file's resampling factor times that otherwise)."""
    voxel = np.asarray(meta.world_size_xyz, np.float64) / np.asarray(meta.shape_zyx[::-1])
    return np.asarray(2.0**k * np.asarray(resample_factors(meta)) * voxel)


def level_positions(meta: VolumeMeta, info: dict[str, Any], k: int) -> list[np.ndarray]:
    """World x, y, z of a brick's level-``k`` texel centres.

    Every brick takes its texels from one lattice per level, centres at
    ``-world/2 + (j + 1/2) pitch``: from the last centre at or below the brick's
    ``lo`` to the first at or above its ``hi`` (its ghost texels), so bricks that
    meet share the texels around their face, whatever the brick count.
    """
    half = np.asarray(meta.world_size_xyz, np.float64) / 2.0
    pitch = level_pitch(meta, k)
    out = []
    for a in range(3):
        lo = (float(info["lo_xyz"][a]) + half[a]) / pitch[a] - 0.5
        hi = (float(info["hi_xyz"][a]) + half[a]) / pitch[a] - 0.5
        j = np.arange(math.floor(lo - 1e-6), math.ceil(hi + 1e-6) + 1, dtype=np.float64)
        out.append((j + 0.5) * pitch[a] - half[a])
    return out


def level_meta(meta: VolumeMeta, k: int) -> VolumeMeta:
    """The meta of level ``k``: level 0's, with every brick's texels at level ``k``.

    The same world, tables, codebook and magnitude scale: a brick renderer of a
    level-``k`` brick under it samples the same world positions with the same
    palettes (the same opacity per unit length) as level 0.
    """
    if k == 0:
        return meta
    bricks = []
    for info in meta.bricks:
        x, y, z = level_positions(meta, info, k)
        bricks.append({**info, "texels_zyx": [len(z), len(y), len(x)]})
    out = dataclasses.replace(meta, bricks=bricks, brick=max(max(b["texels_zyx"]) for b in bricks))
    out.curvature = False  # curvatures are level 0's only
    return out


def prefilter_sigma(
    meta: VolumeMeta, k: int, prefilter: float = PREFILTER
) -> tuple[float, float, float]:
    """The pre-filter's standard deviation of level ``k``, in input voxels along z, y, x
    (``prefilter``: at level 1, in level-0 texels)."""
    fx, fy, fz = resample_factors(meta)
    base = prefilter * 2.0 ** (k - 1)
    return (base * fz, base * fy, base * fx)


class Blurred:
    """The input pre-filtered by a Gaussian, computed for each region read (float32).

    ``blurred[z0:z1, y0:y1, x0:x1]`` equals that region of the whole volume
    filtered at once (``mode="nearest"`` at the volume's faces): the region is
    read with the filter's reach around it, clamped to the volume.
    """

    def __init__(self, data: Any, sigma_zyx: tuple[float, float, float]) -> None:
        self.data = data
        self.sigma = tuple(float(s) for s in sigma_zyx)
        self.shape = tuple(int(n) for n in data.shape)
        self.dtype = np.dtype(np.float32)
        self.ndim = 3
        self.reach = [int(TRUNCATE * s + 0.5) for s in self.sigma]

    def __getitem__(self, key: Any) -> np.ndarray:
        from scipy.ndimage import gaussian_filter  # heavy; only a prep with --levels needs it

        if not (
            isinstance(key, tuple) and len(key) == 3 and all(isinstance(s, slice) for s in key)
        ):
            raise TypeError("Blurred reads regions: three slices")
        lo, hi, rlo, rhi = [], [], [], []
        for a, s in enumerate(key):
            start, stop, step = s.indices(self.shape[a])
            if step != 1:
                raise TypeError("Blurred reads regions of step 1")
            lo.append(start)
            hi.append(max(start, stop))
            rlo.append(max(0, start - self.reach[a]))
            rhi.append(min(self.shape[a], max(start, stop) + self.reach[a]))
        region = np.asarray(
            self.data[rlo[0] : rhi[0], rlo[1] : rhi[1], rlo[2] : rhi[2]], dtype=np.float32
        )
        if region.size:
            region = gaussian_filter(region, self.sigma, mode="nearest", truncate=TRUNCATE)
        return region[
            lo[0] - rlo[0] : hi[0] - rlo[0],
            lo[1] - rlo[1] : hi[1] - rlo[1],
            lo[2] - rlo[2] : hi[2] - rlo[2],
        ]


#: ``(scalar, gradient xyz, thresholds, magnitude scale) -> (scalar index, direction
#: index, magnitude byte)``: cluster.volume.prepare's quantiser.
Quantise = Callable[
    [np.ndarray, np.ndarray, np.ndarray, float], tuple[np.ndarray, np.ndarray, np.ndarray]
]


def coarser_levels(
    volume: Volume,
    meta: VolumeMeta,
    index: int,
    quantise: Quantise,
    slab_texels: int,
    slab_done: Callable[[], None] | None = None,
) -> list[Brick]:
    """Levels 1..``meta.pyramid`` of brick ``index`` (``slab_done()`` after each slab)."""
    return [
        level_brick_of(volume, meta, index, k, quantise, slab_texels, slab_done=slab_done)
        for k in range(1, int(meta.pyramid) + 1)
    ]


def level_slabs(meta: VolumeMeta, index: int, slab_texels: int) -> int:
    """Slabs :func:`coarser_levels` computes for brick ``index`` (for progress bars)."""
    total = 0
    for k in range(1, int(meta.pyramid) + 1):
        x, y, z = level_positions(meta, meta.bricks[index], k)
        total += -(-len(z) // max(1, slab_texels // (len(y) * len(x))))
    return total


def level_brick_of(
    volume: Volume,
    meta: VolumeMeta,
    index: int,
    k: int,
    quantise: Quantise,
    slab_texels: int,
    prefilter: float = PREFILTER,
    slab_done: Callable[[], None] | None = None,
) -> Brick:
    """Level ``k`` of brick ``index``: the pre-filtered input resampled on the level's
    lattice (:func:`level_positions`), quantised with level 0's tables, a slab of about
    ``slab_texels`` texels at a time (``prefilter``: :func:`prefilter_sigma`'s)."""
    info = meta.bricks[index]
    world = World(meta.shape_zyx, meta.spacing_zyx)
    pos = level_positions(meta, info, k)
    taps = [axis_taps(world, a, pos[a]) for a in (2, 1, 0)]
    shape = (len(pos[2]), len(pos[1]), len(pos[0]))
    blurred = Blurred(volume.data, prefilter_sigma(meta, k, prefilter))
    thresholds = np.asarray(meta.thresholds, dtype=np.float32)
    scalar = np.empty(shape, np.uint8)
    direction = np.empty(shape, np.uint8)
    magnitude = np.empty(shape, np.uint8)
    rows = max(1, slab_texels // (shape[1] * shape[2]))
    for t0 in range(0, shape[0], rows):
        t1 = min(shape[0], t0 + rows)
        f, g = resample_fields(blurred, meta.spacing_zyx, taps, (t0, t1))  # type: ignore[arg-type]
        s, d, m = quantise(f, g, thresholds, meta.magnitude_scale)
        scalar[t0:t1], direction[t0:t1], magnitude[t0:t1] = s, d, m
        if slab_done is not None:
            slab_done()
    bmin, bmax = block_summary(scalar)
    return Brick(
        index=int(info["index"]),
        scalar=scalar,
        direction=direction,
        magnitude=magnitude,
        origin_xyz=np.array([p[0] for p in pos]),
        step_xyz=level_pitch(meta, k),
        lo_xyz=np.asarray(info["lo_xyz"], np.float64),
        hi_xyz=np.asarray(info["hi_xyz"], np.float64),
        block_min=bmin,
        block_max=bmax,
    )


def level_brick(brick: Brick, k: int) -> Brick:
    """Level ``k`` of a brick read with its levels (level 0: the brick itself)."""
    if k == 0:
        return brick
    if not 1 <= k <= len(brick.levels):
        raise ValueError(f"brick {brick.index} holds levels 0..{len(brick.levels)}, not {k}")
    return brick.levels[k - 1]


#: Across the ray a level keeps at least this many texels per draft pixel.
TEXELS_PER_PIXEL = 2.0


def texel_size(meta: VolumeMeta) -> float:
    """World size of a level-0 texel: its largest side (the voxel for native bricks)."""
    return float(np.max(level_pitch(meta, 0)))


def draft_level(ds: float, footprint: float, texel: float, levels: int) -> int:
    """The level a draft samples (docs/contract.md#sampling), within ``levels``: the
    coarsest whose texels (``2^k texel``, world units) are at most the draft's sample
    spacing ``ds`` along the ray and at most ``1 / TEXELS_PER_PIXEL`` of its pixel's
    ``footprint`` across it (0 when level 1 is already too coarse).

    Where the draft's pixels are finer than that (a ratio of 1 or 1/2 of a view
    showing about a voxel a pixel), a pre-filtered level blurs what the draft
    still resolves (docs/performance.md, "Level-of-detail pyramid").
    """
    if levels <= 0 or texel <= 0:
        return 0
    limit = min(float(ds), float(footprint) / TEXELS_PER_PIXEL) / float(texel)
    if limit <= 0:
        return 0
    return max(0, min(int(levels), int(math.floor(math.log2(limit) + 1e-9))))

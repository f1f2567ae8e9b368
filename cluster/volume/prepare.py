"""From a :class:`Volume` to prepared bricks: statistics, then one brick at a time.

::

    Volume --stats--> levels, thresholds, histograms, MSEs, magnitude scale
           --kd_split--> tree + voxel ranges (+ ghosts from the resampling taps)
           --per brick, per slab of texel rows--> gradients (float32, ghosted region)
                 -> Catmull-Rom resample -> scalar index / magnitude byte / direction index
           -> Brick (+ 8^3 block min/max)

Never holds full-volume float arrays: the peak is the input plus one brick's
uint8 texels plus one slab's float32 temporaries.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from typing import Any

import numpy as np

from cluster.errors import UserError

from .bricksize import MAX_BRICK as MAX_BRICK
from .bricksize import MIN_BRICK as MIN_BRICK
from .bricksize import BrickSize, BrickSpec, brick_texels, requested, texels_zyx
from .codebook import NO_GRADIENT, direction_index, directions
from .curvature import brick_curvature
from .joint import joint_histogram
from .kdtree import World, kd_split, world_box
from .pyramid import check_levels, coarser_levels, level_slabs
from .quantize import fine_histogram, lloyd_max, mse, uniform_levels, value_range
from .resample import block_summary, brick_taps, resample_fields, texel_geometry
from .types import FORMAT_VERSION, Brick, Prepared, Volume, VolumeMeta

MAGNITUDE_PERCENTILE = 99.9
MAGNITUDE_SAMPLES = 8_000_000
SLAB_TEXELS = 1 << 20  # texels per processing slab
HISTOGRAM_BINS = 256


def check_params(workers: int, brick: BrickSpec) -> None:
    if not isinstance(workers, int | np.integer) or workers < 1:
        raise UserError(f"--workers must be an integer >= 1, got {workers}")
    if isinstance(brick, BrickSize):
        return  # checked by cluster.volume.bricksize.brick_size
    if not isinstance(brick, int | np.integer) or not MIN_BRICK <= brick <= MAX_BRICK:
        raise UserError(f"--brick must be in [{MIN_BRICK}, {MAX_BRICK}], got {brick}")


def _bar(progress: bool, total: int, desc: str) -> Any:
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, disable=not progress, leave=False, unit="slab")


def quantiser(volume: Volume, vrange: tuple[float, float]) -> dict[str, Any]:
    """Levels, thresholds, histograms and both MSEs from the fine histogram."""
    counts, edges = fine_histogram(volume.data, vrange)
    return quantiser_counts(counts, edges, volume.data.dtype, vrange)


def quantiser_counts(
    counts: np.ndarray, edges: np.ndarray, dtype: np.dtype, vrange: tuple[float, float]
) -> dict[str, Any]:
    """:func:`quantiser` from a fine histogram already counted (by slabs, by ranks)."""
    centres = (edges[:-1] + edges[1:]) / 2
    if dtype.itemsize == 1 and dtype.kind in "iu":
        base = float(np.iinfo(dtype).min)
        levels = base + np.arange(256, dtype=np.float64)
        thresholds = levels[:-1] + 0.5
    else:
        levels, thresholds = lloyd_max(counts, 256, edges)
    uni = uniform_levels(vrange[0], vrange[1], 256)
    idx = np.searchsorted(thresholds, centres, side="right")
    top = vrange[1] if vrange[1] > vrange[0] else vrange[0] + 1.0
    hist, hedges = np.histogram(
        centres, bins=HISTOGRAM_BINS, range=(vrange[0], top), weights=counts
    )
    return {
        "levels": levels,
        "thresholds": thresholds,
        "mse_lloyd_max": mse(counts, centres, levels, thresholds),
        "mse_uniform": mse(counts, centres, uni, (uni[:-1] + uni[1:]) / 2),
        "histogram": hist.astype(np.int64),
        "histogram_edges": hedges,
        "index_histogram": np.bincount(idx, weights=counts, minlength=256).astype(np.int64),
    }


def magnitude_scale(
    data: np.ndarray, spacing_zyx: Sequence[float], percentile: float = MAGNITUDE_PERCENTILE
) -> float:
    """Percentile of |grad| over a regular voxel lattice (every voxel for small volumes)."""
    shape = data.shape
    sel, nbr = magnitude_lattice(shape)
    mags = []
    zs = sel[0]
    chunk = max(1, (1 << 22) // max(1, len(sel[1]) * len(sel[2])))
    for c0 in range(0, len(zs), chunk):
        zc = zs[c0 : c0 + chunk]
        zm, zp = nbr[0][0][c0 : c0 + chunk], nbr[0][1][c0 : c0 + chunk]
        rows = np.asarray(data[zc], dtype=np.float32)
        yx = np.ix_(sel[1], sel[2])
        gz = (
            np.asarray(data[zp], np.float32)[:, yx[0], yx[1]]
            - np.asarray(data[zm], np.float32)[:, yx[0], yx[1]]
        ) / (2 * spacing_zyx[0])
        gy = (
            rows[:, nbr[1][1][:, None], sel[2][None, :]]
            - rows[:, nbr[1][0][:, None], sel[2][None, :]]
        ) / (2 * spacing_zyx[1])
        gx = (
            rows[:, sel[1][:, None], nbr[2][1][None, :]]
            - rows[:, sel[1][:, None], nbr[2][0][None, :]]
        ) / (2 * spacing_zyx[2])
        mags.append(np.sqrt(gx * gx + gy * gy + gz * gz).ravel())
    return scale_from_magnitudes(np.concatenate(mags), percentile)


def magnitude_lattice(
    shape: Sequence[int],
) -> tuple[list[np.ndarray], list[tuple[np.ndarray, np.ndarray]]]:
    """The sampled voxel indices per axis and their clamped -1 / +1 neighbours."""
    total = int(np.prod(shape))
    stride = max(1, int(np.ceil((total / MAGNITUDE_SAMPLES) ** (1 / 3))))
    sel = [np.arange(0, n, stride) for n in shape]
    nbr = [
        (np.clip(s - 1, 0, n - 1), np.clip(s + 1, 0, n - 1))
        for s, n in zip(sel, shape, strict=True)
    ]
    return sel, nbr


def scale_from_magnitudes(m: np.ndarray, percentile: float = MAGNITUDE_PERCENTILE) -> float:
    """The magnitude scale from every sampled |grad| (in lattice order)."""
    scale = float(np.percentile(m, percentile))
    if scale <= 0:
        scale = float(m.max())
    return scale if scale > 0 else 1.0


def build_meta(
    volume: Volume, workers: int, brick: BrickSpec, progress: bool = False
) -> VolumeMeta:
    """Everything but the voxels (statistics over the whole volume, k-d tree, bricks)."""
    check_params(workers, brick)
    from tqdm import tqdm

    steps = tqdm(total=3, desc="statistics", disable=not progress, leave=False)
    shape = volume.shape_zyx
    world = World(shape, tuple(float(s) for s in volume.spacing_zyx))  # type: ignore[arg-type]
    vrange = value_range(volume.data)
    steps.update()
    q = quantiser(volume, vrange)
    steps.update()
    scale = magnitude_scale(volume.data, world.spacing_zyx)
    steps.update()
    steps.close()
    return meta_from_stats(volume, workers, brick, vrange, q, scale)


def meta_from_stats(
    volume: Volume,
    workers: int,
    brick: BrickSpec,
    vrange: tuple[float, float],
    q: dict[str, Any],
    scale: float,
    split_for: int | None = None,
) -> VolumeMeta:
    """The meta from the whole-volume statistics (``volume.data`` is not read).

    ``brick``: texels per axis, or a :class:`BrickSize` (each brick's texels in
    its record's ``texels_zyx``, see cluster.volume.bricksize). ``workers``
    bricks, the k-d tree cut for ``split_for`` workers (default: one brick each;
    cluster.volume.kdtree).
    """
    shape = volume.shape_zyx
    world = World(shape, tuple(float(s) for s in volume.spacing_zyx))  # type: ignore[arg-type]
    tree, boxes = kd_split(shape, world.spacing_zyx, workers, split_for)
    extents = [[h - lo for lo, h in zip(vlo, vhi, strict=True)] for vlo, vhi in boxes]
    texels = brick_texels(brick, extents)
    spec = requested(brick)  # N as a plain int; native and auto with their budget
    bricks = []
    for i, (vlo, vhi) in enumerate(boxes):
        lo, hi = world_box(world, vlo, vhi)
        taps = brick_taps(world, lo, hi, texels[i][::-1])
        bricks.append(
            {
                "index": i,
                "lo_xyz": lo.tolist(),
                "hi_xyz": hi.tolist(),
                "voxel_lo_zyx": list(vlo),
                "voxel_hi_zyx": list(vhi),
                "ghost_lo_zyx": [t.lo for t in taps],
                "ghost_hi_zyx": [t.hi for t in taps],
                "texels_zyx": list(texels[i]),
            }
        )
    return VolumeMeta(
        format_version=FORMAT_VERSION,
        shape_zyx=shape,
        spacing_zyx=world.spacing_zyx,
        dtype=str(volume.data.dtype.newbyteorder("=")),
        value_range=vrange,
        levels=q["levels"],
        magnitude_scale=scale,
        directions=np.array(directions()),
        histogram=q["histogram"],
        histogram_edges=q["histogram_edges"],
        index_histogram=q["index_histogram"],
        world_size_xyz=tuple(float(v) for v in world.world_size_xyz),  # type: ignore[arg-type]
        dref=world.dref,
        radius=world.radius,
        workers=int(workers),
        brick=max(max(t) for t in texels),
        tree=tree,
        bricks=bricks,
        thresholds=q["thresholds"],
        scale=world.scale,
        mse_lloyd_max=q["mse_lloyd_max"],
        mse_uniform=q["mse_uniform"],
        name=volume.name,
        source=volume.source,
        dataset=volume.dataset,
        brick_request=spec.request if isinstance(spec, BrickSize) else str(int(spec)),
        # The budget shapes the bricks only for native and auto: a file of --brick N
        # does not depend on it (and equals the one prepare(volume, P, N) writes).
        memory_per_worker=spec.memory if isinstance(spec, BrickSize) else 0,
    )


def quantise_texels(
    scalar: np.ndarray, grad_xyz: np.ndarray, thresholds: np.ndarray, scale: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Float texels -> (scalar index, direction index, magnitude byte), all uint8.

    Direction is 255 ("no gradient") where the magnitude byte rounds to 0.
    """
    s_idx = np.searchsorted(thresholds, scalar, side="right").astype(np.uint8)
    mag = np.sqrt(np.einsum("...i,...i->...", grad_xyz, grad_xyz))
    mbyte = np.minimum(np.rint(mag * np.float32(255.0 / scale)), 255).astype(np.uint8)
    direction = np.full(scalar.shape, NO_GRADIENT, dtype=np.uint8)
    live = mbyte > 0
    direction[live] = direction_index(-grad_xyz[live])
    return s_idx, direction, mbyte


def _compute_brick(
    volume: Volume,
    meta: VolumeMeta,
    world: World,
    info: dict[str, Any],
    rows: int,
    slab_done: Callable[[], None],
) -> Brick:
    """One brick from its ghosted voxel region, ``rows`` texel rows at a time."""
    shape = texels_zyx(meta, info)
    thresholds = np.asarray(meta.thresholds, dtype=np.float32)
    lo, hi = np.array(info["lo_xyz"]), np.array(info["hi_xyz"])
    taps = brick_taps(world, lo, hi, shape[::-1])
    scalar = np.empty(shape, np.uint8)
    direction = np.empty(shape, np.uint8)
    magnitude = np.empty(shape, np.uint8)
    for t0 in range(0, shape[0], rows):
        t1 = min(shape[0], t0 + rows)
        f, g = resample_fields(volume.data, meta.spacing_zyx, taps, (t0, t1))
        s, d, m = quantise_texels(f, g, thresholds, meta.magnitude_scale)
        scalar[t0:t1], direction[t0:t1], magnitude[t0:t1] = s, d, m
        slab_done()
    curv = None
    if meta.curvature:  # a second pass over the same rows (cluster.volume.curvature)
        unit = meta.dref / meta.scale
        curv = brick_curvature(volume.data, meta.spacing_zyx, taps, shape, magnitude, unit, rows)
    bmin, bmax = block_summary(scalar)
    origin, step = texel_geometry(lo, hi, shape[::-1])
    return Brick(
        index=int(info["index"]),
        scalar=scalar,
        direction=direction,
        magnitude=magnitude,
        origin_xyz=origin,
        step_xyz=step,
        lo_xyz=lo,
        hi_xyz=hi,
        block_min=bmin,
        block_max=bmax,
        curvature=curv,
    )


def _with_levels(
    volume: Volume,
    meta: VolumeMeta,
    world: World,
    info: dict[str, Any],
    rows: int,
    slab_done: Callable[[], None],
    slab_texels: int,
) -> Brick:
    """Level 0 of a brick and, when the meta asks for a pyramid, its coarser levels."""
    brick = _compute_brick(volume, meta, world, info, rows, slab_done)
    if meta.pyramid:
        index = int(info["index"])
        brick.levels = coarser_levels(volume, meta, index, quantise_texels, slab_texels, slab_done)
    return brick


def iter_bricks(
    volume: Volume,
    meta: VolumeMeta,
    progress: bool = False,
    indices: Sequence[int] | None = None,
    slab_texels: int = SLAB_TEXELS,
    tick: Callable[[int, int], None] | None = None,
) -> Iterator[Brick]:
    """Compute each brick in turn (one brick's texels in memory at a time).

    ``indices`` picks some bricks (in that order); each reads only its own
    ghosted voxel region, one slab of about ``slab_texels`` texels at a time
    (each texel row is resampled on its own, so the slab size changes memory,
    never the result). ``tick(done, total)`` after each slab of texels.
    """
    world = World(meta.shape_zyx, meta.spacing_zyx)
    chosen = meta.bricks if indices is None else [meta.bricks[i] for i in indices]
    shapes = [texels_zyx(meta, info) for info in chosen]
    rows = [max(1, slab_texels // (t[1] * t[2])) for t in shapes]
    nslabs = sum(-(-t[0] // r) for t, r in zip(shapes, rows, strict=True))
    if meta.pyramid:  # and the coarser levels' slabs
        nslabs += sum(level_slabs(meta, int(info["index"]), slab_texels) for info in chosen)
    bar = _bar(progress, nslabs, "bricks")
    done = [0]

    def slab_done() -> None:
        bar.update()
        if tick is not None:
            done[0] += 1
            tick(done[0], nslabs)

    for info, r in zip(chosen, rows, strict=True):
        # Built in a function of its own: while this generator waits at the yield it
        # holds neither the brick nor a slab's temporaries (one brick in memory, not two).
        yield _with_levels(volume, meta, world, info, r, slab_done, slab_texels)
    bar.close()


def prepare(
    volume: Volume,
    workers: int,
    brick: BrickSpec = 256,
    progress: bool = True,
    curvature: bool = False,
    levels: int = 0,
) -> Prepared:
    """Prepare a volume in memory: meta plus every brick (see :func:`prepare_file` for big ones).

    ``curvature``: every brick also holds per-texel curvatures (cluster.volume.curvature);
    ``levels``: and that many coarser levels (cluster.volume.pyramid).
    """
    pyramid = check_levels(levels, volume.shape_zyx)
    meta = build_meta(volume, workers, brick, progress)
    meta.curvature = bool(curvature)
    meta.pyramid = pyramid
    prepared = Prepared(meta, list(iter_bricks(volume, meta, progress)))
    joint_histogram(prepared)  # meta.histogram2d, as the file stores it
    return prepared

"""Preparing a time series: shared tables from a sample of steps, then one step at a time.

::

    VolumeSeries --sample_steps--> up to 8 evenly spaced steps (first and last included)
        --stats of each sampled step, merged--> value range, Lloyd-Max table,
                                                 magnitude scale (one for every step)
        --kd_split of the grid--> one tree and brick geometry
        --per step: read it, iter_bricks with the shared meta--> write_series

One step's voxels and one brick are in memory at a time, whatever T is; the
statistics hold one sampled step plus a bounded share of the magnitude
lattice (MAGNITUDE_SAMPLES values over the whole sample).
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from cluster.errors import check_writable

from .bricksize import BrickSpec
from .kdtree import World
from .prepare import MAGNITUDE_SAMPLES, check_params, iter_bricks, meta_from_stats
from .series import VolumeSeries
from .series_file import Layout, SeriesStep, write_series
from .stream import (
    STREAM_SLAB_TEXELS,
    Report,
    SlabStats,
    check_range,
    count_pass,
    finish_stats,
    one_pass,
    range_pass,
    slab_ranges,
)
from .types import Volume, VolumeMeta

#: Steps the shared tables are estimated from (at most).
SAMPLE_STEPS = 8


def sample_steps(steps: int, count: int = SAMPLE_STEPS) -> list[int]:
    """Up to ``count`` evenly spaced step indices, the first and the last included."""
    n = max(1, min(int(steps), int(count)))
    return sorted({int(round(v)) for v in np.linspace(0, steps - 1, n)})


def grid_volume(series: VolumeSeries) -> Volume:
    """A voxel-less stand-in with the series' grid (shape, dtype, spacing, names)."""
    empty = np.broadcast_to(np.zeros((), series.dtype), series.shape_zyx)
    return Volume(empty, series.spacing_zyx, series.name, series.source, series.dataset)


def series_stats(
    series: VolumeSeries, sample: list[int]
) -> tuple[tuple[float, float], dict[str, Any], float]:
    """Value range, quantiser and magnitude scale over the sampled steps.

    Histogram counts add over the steps (so the Lloyd-Max table fits the
    pooled histogram); the value range is their union; the magnitude scale is
    the percentile over the steps' lattices, each thinned to its share of
    MAGNITUDE_SAMPLES. Integers of <= 2 bytes read each sampled step once,
    other dtypes twice (the pooled range first, then the counts).
    """
    vrange = None
    if not one_pass(series.dtype):
        r = SlabStats()
        for t in sample:
            r.merge(step_range(series, t))
        vrange = pooled_range(series, r)
    merged = SlabStats()
    for i in range(len(sample)):
        merged.merge(step_counts(series, sample, i, vrange))
    return finish_series(series, merged, vrange)


def step_range(series: VolumeSeries, t: int) -> SlabStats:
    """Min and max of step ``t`` (the first pass for dtypes counted over a range)."""
    return range_pass(series.step(t), slab_ranges(series.shape_zyx), lambda: None)


def pooled_range(series: VolumeSeries, merged: SlabStats) -> tuple[float, float]:
    check_range(grid_volume(series), merged.lo, merged.hi)
    return (merged.lo, merged.hi)


def step_counts(
    series: VolumeSeries, sample: list[int], i: int, vrange: tuple[float, float] | None
) -> SlabStats:
    """Counts and thinned lattice magnitudes of sampled step ``sample[i]`` (any order of
    ``i`` merges to the same statistics: counts add, the percentile ignores order)."""
    world = World(series.shape_zyx, series.spacing_zyx)
    step = series.step(sample[i])
    part = count_pass(step, slab_ranges(series.shape_zyx), world, vrange, lambda: None)
    mags = np.concatenate(part.mags)
    share = len(sample)
    if share > 1 and len(mags) * share > MAGNITUDE_SAMPLES:
        mags = mags[i::share].copy()  # a view would keep the step's whole lattice
    part.mags = [mags]
    return part


def finish_series(
    series: VolumeSeries, merged: SlabStats, vrange: tuple[float, float] | None
) -> tuple[tuple[float, float], dict[str, Any], float]:
    world = World(series.shape_zyx, series.spacing_zyx)
    return finish_stats(grid_volume(series), world, merged, vrange)


def series_meta(
    series: VolumeSeries, workers: int, brick: BrickSpec, sample: list[int]
) -> VolumeMeta:
    """The meta every step shares (statistics over ``sample``; no step held after)."""
    check_params(workers, brick)
    vrange, q, scale = series_stats(series, sample)
    return meta_from_stats(grid_volume(series), workers, brick, vrange, q, scale)


def step_bricks(series: VolumeSeries, meta: VolumeMeta, t: int) -> SeriesStep:
    """Step ``t`` read, its value range, and its bricks computed one at a time when iterated."""
    volume = series.step(t)
    vrange = (float(volume.data.min()), float(volume.data.max()))
    return SeriesStep(vrange, iter_bricks(volume, meta, slab_texels=STREAM_SLAB_TEXELS))


def _steps(
    series: VolumeSeries, meta: VolumeMeta, bar: Any, report: Report | None
) -> Iterator[SeriesStep]:
    for t in range(series.steps):
        yield step_bricks(series, meta, t)  # the writer consumes its bricks before the next
        bar.update()
        if report is not None:
            report(0.1 + 0.9 * (t + 1) / series.steps, "preparing the series: steps")


def prepare_series(
    series: VolumeSeries,
    path: str | Path,
    workers: int,
    brick: BrickSpec = 256,
    progress: bool = True,
    report: Report | None = None,
    layout: Layout | None = None,
) -> Path:
    """Prepare every step of ``series`` into one file at ``path`` (docs/format.md)."""
    from tqdm import tqdm

    check_params(workers, brick)
    check_writable(path)
    sample = sample_steps(series.steps)
    if report is not None:
        report(0.0, f"preparing the series: statistics of steps {sample}")
    meta = series_meta(series, workers, brick, sample)
    bar = tqdm(total=series.steps, desc="steps", disable=not progress, leave=False, unit="step")
    try:
        return write_series(
            path, meta, series.times, _steps(series, meta, bar, report), sample, layout
        )
    finally:
        bar.close()

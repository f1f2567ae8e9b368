"""Histograms and the Lloyd-Max (MSE-optimal) scalar quantiser.

Everything works on a histogram, never per voxel: a *fine* histogram of the
input (one bin per integer value for integer data spanning at most 65536
values, else 65536 equal bins over the value range) stands in for the data,
each bin's mass sitting at its centre.

:func:`lloyd_max` finds the optimal partition exactly by dynamic programming
over (at most ``DP_BINS``) histogram bins, then polishes it with Lloyd
iterations on the full fine histogram. Small histograms (the tests' brute-force
cases) are therefore solved exactly.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
from numpy.typing import ArrayLike

FINE_BINS = 65536
DP_BINS = 512
LLOYD_ITERATIONS = 300


def _centres(counts: np.ndarray, edges: np.ndarray | None) -> np.ndarray:
    if edges is None:
        return np.arange(len(counts), dtype=np.float64)
    edges = np.asarray(edges, dtype=np.float64)
    if edges.shape != (len(counts) + 1,):
        raise ValueError(f"edges must have {len(counts) + 1} entries, got {edges.shape}")
    return np.asarray((edges[:-1] + edges[1:]) / 2)


Sums = tuple[np.ndarray, np.ndarray, np.ndarray]


def _cluster_sums(w: np.ndarray, x: np.ndarray) -> Sums:
    cw = np.concatenate([[0.0], np.cumsum(w)])
    cwx = np.concatenate([[0.0], np.cumsum(w * x)])
    cwxx = np.concatenate([[0.0], np.cumsum(w * x * x)])
    return cw, cwx, cwxx


def _dp_partition(w: np.ndarray, x: np.ndarray, levels: int) -> np.ndarray:
    """Optimal split of bins 0..n-1 into ``levels`` contiguous runs; returns run starts."""
    n = len(w)
    cw, cwx, cwxx = _cluster_sums(w, x)
    i = np.arange(n + 1)[:, None]
    j = np.arange(n + 1)[None, :]
    with np.errstate(invalid="ignore", divide="ignore"):
        sw = cw[j] - cw[i]
        swx = cwx[j] - cwx[i]
        cost = (cwxx[j] - cwxx[i]) - np.where(sw > 0, swx * swx / sw, 0.0)
    cost = np.where(j > i, np.maximum(cost, 0.0), np.inf)  # cost[i, j]: bins i..j-1
    best = cost[0].copy()  # one run covering bins 0..j-1
    back = np.zeros((levels, n + 1), dtype=np.int32)
    for level in range(1, levels):
        total = best[:, None] + cost  # last run starts at i
        arg = np.argmin(total, axis=0)
        best = total[arg, np.arange(n + 1)]
        back[level] = arg
    starts = np.empty(levels, dtype=np.int64)
    end = n
    for level in range(levels - 1, 0, -1):
        starts[level] = back[level, end]
        end = starts[level]
    starts[0] = 0
    return starts


def _levels_from_thresholds(
    w: np.ndarray, x: np.ndarray, sums: Sums, thresholds: np.ndarray
) -> np.ndarray:
    """Centroid of each cell; an empty cell gets the middle of its interval."""
    cw, cwx, _ = sums
    bounds = np.concatenate([[0], np.searchsorted(x, thresholds, side="right"), [len(x)]])
    mass = cw[bounds[1:]] - cw[bounds[:-1]]
    moment = cwx[bounds[1:]] - cwx[bounds[:-1]]
    lo = np.concatenate([[x[0]], thresholds])
    hi = np.concatenate([thresholds, [x[-1]]])
    with np.errstate(invalid="ignore", divide="ignore"):
        new = np.where(mass > 0, moment / np.where(mass > 0, mass, 1.0), (lo + hi) / 2)
    return np.asarray(new)


def lloyd_max(
    histogram: np.ndarray, levels: int = 256, edges: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Lloyd-Max quantiser of a histogram.

    Parameters
    ----------
    histogram : (n,) counts (any non-negative weights).
    levels : number of reconstruction levels.
    edges : (n + 1,) bin edges in data units; default: bin ``i`` is the value ``i``.

    Returns
    -------
    levels : (levels,) float64, strictly increasing reconstruction values.
    thresholds : (levels - 1,) float64, midpoints between neighbouring levels;
        a value ``v`` gets index ``searchsorted(thresholds, v, side="right")``.
    """
    counts = np.asarray(histogram, dtype=np.float64)
    if counts.ndim != 1 or counts.size == 0:
        raise ValueError("histogram must be a non-empty 1-D array")
    if levels < 2:
        raise ValueError(f"levels must be >= 2, got {levels}")
    centres = _centres(counts, edges)
    nz = counts > 0
    w, x = counts[nz], centres[nz]
    if w.size == 0:
        raise ValueError("histogram has no mass")
    if w.size <= levels:
        lv = _pad_levels(x, levels, centres)
        return lv, (lv[:-1] + lv[1:]) / 2

    # Exact DP on (a coarsened copy of) the occupied bins.
    if w.size > DP_BINS:
        # Coarse groups: half cut evenly by bin, half by equal mass, so dense
        # peaks keep fine resolution where the optimum needs it.
        half = DP_BINS // 2
        by_bin = (np.arange(half) * w.size) // half
        cum = np.cumsum(w)
        by_mass = np.searchsorted(cum, np.linspace(0, cum[-1], half, endpoint=False), "right")
        starts_ = np.unique(np.concatenate([by_bin, by_mass, [0]]))
        starts_ = starts_[starts_ < w.size]
        cw_ = np.add.reduceat(w, starts_)
        cx_ = np.add.reduceat(w * x, starts_) / cw_
    else:
        cw_, cx_ = w, x
    starts = _dp_partition(cw_, cx_, levels)
    lv = np.add.reduceat(cw_ * cx_, starts) / np.add.reduceat(cw_, starts)

    # Polish on the full histogram (Lloyd never increases the error).
    sums = _cluster_sums(w, x)
    lv = _lloyd(w, x, sums, lv)
    uni = _lloyd(w, x, sums, uniform_levels(x[0], x[-1], levels), iterations=50)
    if mse(w, x, uni, _mid(uni)) < mse(w, x, lv, _mid(lv)):
        lv = uni
    return lv, _mid(lv)


def _mid(lv: np.ndarray) -> np.ndarray:
    return np.asarray((lv[:-1] + lv[1:]) / 2)


def _lloyd(
    w: np.ndarray, x: np.ndarray, sums: Sums, lv: ArrayLike, iterations: int = LLOYD_ITERATIONS
) -> np.ndarray:
    lv = np.asarray(lv, dtype=np.float64)
    prev = None
    for _ in range(iterations):
        t = _mid(lv)
        bounds = np.searchsorted(x, t, side="right")
        if prev is not None and np.array_equal(bounds, prev):
            break
        prev = bounds
        lv = _levels_from_thresholds(w, x, sums, t)
    lv = np.maximum.accumulate(lv)
    # Keep levels strictly increasing (empty cells may tie their neighbours).
    for i in range(1, len(lv)):
        if lv[i] <= lv[i - 1]:
            lv[i] = np.nextafter(lv[i - 1], np.inf)
    return np.asarray(lv)


def _pad_levels(x: np.ndarray, levels: int, centres: np.ndarray) -> np.ndarray:
    """Few distinct values: each gets its own level; the rest extend above the top."""
    span = centres[-1] - centres[0]
    step = span / (levels - 1) if span > 0 else 1.0
    extra = x[-1] + step * np.arange(1, levels - len(x) + 1)
    return np.concatenate([x, extra])


def uniform_levels(lo: float, hi: float, levels: int = 256) -> np.ndarray:
    """Centres of ``levels`` equal cells over ``[lo, hi]``."""
    if hi <= lo:
        return lo + np.arange(levels, dtype=np.float64)
    step = (hi - lo) / levels
    return lo + (np.arange(levels) + 0.5) * step


def mse(
    counts: np.ndarray, centres: np.ndarray, levels: np.ndarray, thresholds: ArrayLike
) -> float:
    """Mean squared error of quantising the histogram's mass (at bin centres)."""
    counts = np.asarray(counts, dtype=np.float64)
    idx = np.searchsorted(thresholds, centres, side="right")
    err = (centres - levels[idx]) ** 2
    total = counts.sum()
    return float((counts * err).sum() / total) if total > 0 else 0.0


# ---------------------------------------------------------------- histograms


def slabs(n: int, size: int) -> Iterator[tuple[int, int]]:
    for z0 in range(0, n, size):
        yield z0, min(n, z0 + size)


def value_range(data: np.ndarray, slab: int = 16) -> tuple[float, float]:
    """Min and max over the volume, slab by slab (no full-volume temporaries)."""
    lo, hi = np.inf, -np.inf
    for z0, z1 in slabs(data.shape[0], slab):
        part = np.asarray(data[z0:z1])
        lo = min(lo, float(part.min()))
        hi = max(hi, float(part.max()))
    return lo, hi


def fine_histogram(
    data: np.ndarray, vrange: tuple[float, float], slab: int = 16
) -> tuple[np.ndarray, np.ndarray]:
    """Counts and edges of the fine histogram (see module docstring)."""
    lo, hi = vrange
    integer = np.issubdtype(data.dtype, np.integer)
    if integer and hi - lo + 1 <= FINE_BINS:
        n = int(hi - lo) + 1
        counts = np.zeros(n, dtype=np.int64)
        for z0, z1 in slabs(data.shape[0], slab):
            part = np.asarray(data[z0:z1]).ravel()
            if lo != 0:
                part = part.astype(np.int64) - int(lo)
            counts += np.bincount(part, minlength=n)
        edges = np.arange(n + 1, dtype=np.float64) + (lo - 0.5)
        return counts, edges
    top = hi if hi > lo else lo + 1.0
    counts = np.zeros(FINE_BINS, dtype=np.int64)
    for z0, z1 in slabs(data.shape[0], slab):
        part = np.asarray(data[z0:z1], dtype=np.float64).ravel()
        counts += np.histogram(part, bins=FINE_BINS, range=(lo, top))[0]
    return counts, np.linspace(lo, top, FINE_BINS + 1)

"""Histogram thresholds for presets: two- and three-class Otsu.

Works on any binned histogram: ``counts[i]`` voxels with value ``values[i]``
(for a prepared volume, its 256-entry index histogram with the Lloyd-Max
reconstruction levels as values, i.e. Otsu over the quantised data).
"""

from __future__ import annotations

import numpy as np


def _moments(counts: np.ndarray, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    p = counts / counts.sum()
    # Cumulative weight and first moment, with a leading 0: W[a] = sum(p[:a]).
    w = np.concatenate([[0.0], np.cumsum(p)])
    m = np.concatenate([[0.0], np.cumsum(p * values)])
    return w, m


def otsu3(counts: np.ndarray, values: np.ndarray) -> tuple[int, int]:
    """Bins ``(a, b)`` splitting into classes ``[0, a)``, ``[a, b)``, ``[b, n)``.

    Maximises the between-class variance ``sum_c w_c mu_c^2`` over all
    ``0 < a < b < n`` (exhaustive, vectorised: n <= a few hundred bins).
    """
    counts = np.asarray(counts, dtype=np.float64)
    values = np.asarray(values, dtype=np.float64)
    n = len(counts)
    if n < 3 or counts.sum() <= 0:
        raise ValueError("otsu3 needs at least 3 bins and a non-empty histogram")
    w, m = _moments(counts, values)
    a = np.arange(1, n)[:, None]
    b = np.arange(1, n)[None, :]
    with np.errstate(divide="ignore", invalid="ignore"):
        w0, m0 = w[a], m[a]
        w1, m1 = w[b] - w[a], m[b] - m[a]
        w2, m2 = w[n] - w[b], m[n] - m[b]
        score = m0**2 / w0 + m1**2 / w1 + m2**2 / w2
    valid = (b > a) & (w0 > 0) & (w1 > 0) & (w2 > 0)
    score = np.where(valid & np.isfinite(score), score, -np.inf)
    if not np.isfinite(score).any():
        raise ValueError("histogram has fewer than 3 occupied bins")
    ia, ib = np.unravel_index(int(np.argmax(score)), score.shape)
    return int(ia) + 1, int(ib) + 1


def otsu2(counts: np.ndarray, values: np.ndarray) -> int:
    """Bin ``a`` splitting into ``[0, a)`` and ``[a, n)`` with maximal between-class variance."""
    counts = np.asarray(counts, dtype=np.float64)
    values = np.asarray(values, dtype=np.float64)
    n = len(counts)
    w, m = _moments(counts, values)
    a = np.arange(1, n)
    with np.errstate(divide="ignore", invalid="ignore"):
        score = m[a] ** 2 / w[a] + (m[n] - m[a]) ** 2 / (w[n] - w[a])
    ok = (w[a] > 0) & (w[n] - w[a] > 0) & np.isfinite(score)
    if not ok.any():
        raise ValueError("histogram has fewer than 2 occupied bins")
    return int(a[np.argmax(np.where(ok, score, -np.inf))])

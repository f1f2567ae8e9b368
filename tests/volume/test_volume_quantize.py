"""Lloyd-Max quantiser: exact optimum on small histograms, never worse than uniform."""

from __future__ import annotations

import itertools

import h5py
import numpy as np
import pytest

from cluster.volume import lloyd_max
from cluster.volume.quantize import fine_histogram, mse, uniform_levels, value_range
from testkit import need


def _brute_force(counts: np.ndarray, levels: int) -> float:
    """Exhaustive search over every split of the bins into ``levels`` contiguous runs."""
    x = np.arange(len(counts), dtype=np.float64)
    best = np.inf
    for cuts in itertools.combinations(range(1, len(counts)), levels - 1):
        bounds = (0, *cuts, len(counts))
        err = 0.0
        for a, b in itertools.pairwise(bounds):
            w = counts[a:b]
            if w.sum() > 0:
                m = (w * x[a:b]).sum() / w.sum()
                err += (w * (x[a:b] - m) ** 2).sum()
        best = min(best, err)
    return best / counts.sum()


@pytest.mark.parametrize("seed", range(6))
def test_matches_brute_force_on_small_histograms(seed):
    rng = np.random.default_rng(seed)
    counts = rng.integers(0, 40, 20).astype(np.float64)
    counts[rng.integers(0, 20, 5)] = 0
    levels, thresholds = lloyd_max(counts, levels=4)
    got = mse(counts, np.arange(20.0), levels, thresholds)
    assert got == pytest.approx(_brute_force(counts, 4), rel=1e-9, abs=1e-12)
    assert np.all(np.diff(levels) > 0)
    np.testing.assert_allclose(thresholds, (levels[:-1] + levels[1:]) / 2)


def test_edges_give_data_units():
    counts = np.array([5.0, 0, 0, 5.0])
    edges = np.array([100.0, 110, 120, 130, 140])
    levels, _ = lloyd_max(counts, levels=2, edges=edges)
    np.testing.assert_allclose(levels, [105.0, 135.0])


def test_few_distinct_values_are_exact():
    counts = np.zeros(1000)
    counts[[3, 500, 999]] = [10, 20, 30]
    levels, thresholds = lloyd_max(counts, levels=256)
    assert len(levels) == 256 and np.all(np.diff(levels) > 0)
    assert mse(counts, np.arange(1000.0), levels, thresholds) == 0.0


def test_bimodal_beats_uniform_by_far():
    x = np.arange(4096.0)
    counts = 1e5 * np.exp(-(((x - 1000) / 30) ** 2)) + 1e4 * np.exp(-(((x - 3000) / 20) ** 2))
    levels, thresholds = lloyd_max(counts, 256)
    uni = uniform_levels(0, 4095, 256)
    assert mse(counts, x, levels, thresholds) < 0.5 * mse(counts, x, uni, (uni[1:] + uni[:-1]) / 2)


@pytest.mark.parametrize(
    "name", ["headsq_quarter_ct.h5", "bunny_ct.h5", "vhf_head_ct.h5", "carotid_mra.h5"]
)
def test_real_volumes_beat_uniform(shared_data, name):
    path = shared_data / name
    if not path.is_file():
        need("data", f"{name} not in ../shared/data")
    with h5py.File(path, "r") as fh:
        data = fh["volume"][()]
    vr = value_range(data)
    counts, edges = fine_histogram(data, vr)
    assert counts.sum() == data.size
    centres = (edges[:-1] + edges[1:]) / 2
    levels, thresholds = lloyd_max(counts, 256, edges)
    uni = uniform_levels(*vr, 256)
    lm = mse(counts, centres, levels, thresholds)
    assert lm <= mse(counts, centres, uni, (uni[1:] + uni[:-1]) / 2)
    # The histogram MSE is the per-voxel MSE (integer data, one bin per value).
    idx = np.searchsorted(thresholds, data.ravel(), side="right")
    direct = float(np.mean((data.ravel() - levels[idx]) ** 2))
    assert lm == pytest.approx(direct, rel=1e-9)

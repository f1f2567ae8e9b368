"""Presets: valid styles with non-trivial transfer functions on varied histograms."""

from __future__ import annotations

from types import SimpleNamespace

import h5py
import numpy as np
import pytest

from cluster.style import Style, StyleError, View, build_palettes, load_style, presets
from cluster.style.thresholds import otsu2, otsu3
from testkit import need

pytestmark = pytest.mark.timeout(60)


def _levels_and_indices(values):
    """Stand-in quantiser (equal-population levels), independent of cluster.volume."""
    v = np.asarray(values, dtype=np.float64).ravel()
    if np.issubdtype(np.asarray(values).dtype, np.integer) and v.max() <= 255 and v.min() >= 0:
        return np.arange(256.0), v.astype(np.int64)
    edges = np.unique(np.quantile(v, np.linspace(0, 1, 257)))
    idx = np.clip(np.searchsorted(edges, v, side="right") - 1, 0, len(edges) - 2)
    levels = np.array(
        [v[idx == i].mean() if np.any(idx == i) else edges[i] for i in range(len(edges) - 1)]
    )
    levels = np.concatenate([levels, levels[-1] + np.arange(1, 257 - len(levels))])
    return levels, idx


def meta_from(values, n_long):
    levels, idx = _levels_and_indices(values)
    rng = np.random.default_rng(0)
    d = rng.normal(size=(240, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return SimpleNamespace(
        levels=levels,
        index_histogram=np.bincount(idx, minlength=256),
        directions=d,
        dref=1 / n_long,
        radius=0.8,
    )


def phantom_like(n=40, seed=0):
    """Background 0, a shell (~1200) around a soft interior (300), a dense core (2200-3500)."""
    rng = np.random.default_rng(seed)
    c = (np.arange(n) + 0.5) / n * 2 - 1
    z, y, x = np.meshgrid(c, c, c, indexing="ij")
    r = np.sqrt(x**2 + 1.3 * y**2 + z**2)
    v = np.zeros_like(r)
    v[r < 0.9] = 1200
    v[r < 0.8] = 300
    v[r < 0.35] = 2200
    v[np.abs(x - 0.3) + np.abs(y) < 0.05] = 3000  # a vessel
    return v + rng.normal(0, 20, v.shape).clip(-40, 40) + 40


def check_preset_set(meta, style):
    pal = build_palettes(style, View(), meta)
    h = meta.index_histogram / meta.index_histogram.sum()
    fractions = [(h * (pal.tf[k, :, 3] > 1e-4)).sum() for k in range(pal.count)]
    for f in fractions:
        assert 0.001 < f < 0.9, fractions
    return pal, fractions


def test_otsu_on_three_separated_modes():
    values = np.arange(12, dtype=float)
    counts = np.array([50, 80, 50, 0, 0, 20, 30, 20, 0, 0, 5, 7])
    a, b = otsu3(counts, values)
    assert (a, b) in {(3, 8), (4, 8), (5, 8), (3, 9), (4, 9), (5, 10), (3, 10), (4, 10)}
    assert 3 <= a <= 5 and 8 <= b <= 10
    assert 3 <= otsu2(counts, values) <= 5


@pytest.mark.parametrize("name", presets.names())
def test_presets_on_a_phantom_histogram(name):
    meta = meta_from(phantom_like(), 40)
    style = presets.get(name, meta)
    assert isinstance(style, Style)
    assert Style.from_dict(style.to_dict()) == style
    check_preset_set(meta, style)


def test_preset_sequence_adds_features_in_figure_8_order():
    meta = meta_from(phantom_like(), 40)
    plain, tone, sil, depth, ill = (presets.get(n, meta) for n in presets.names()[:5])
    assert presets.names()[:5] == ["plain", "tone", "tone-silhouette", "depth-cue", "illustration"]
    s = plain.sets[0]
    assert not (s.tone.enabled or s.silhouette.enabled or s.specular.enabled)
    assert not plain.depth_cue.enabled and not s.position.enabled
    assert tone.sets[0].tone.enabled and not tone.sets[0].silhouette.enabled
    assert sil.sets[0].silhouette.enabled and not sil.depth_cue.enabled
    assert depth.depth_cue.enabled
    inner, shell = ill.sets
    assert inner.silhouette.enabled and inner.tone.enabled and not inner.position.enabled
    assert shell.position.enabled and shell.position.space == "view" and shell.specular.enabled
    # Thresholds: the shell set's material lies below the inner set's.
    pal = build_palettes(ill, View(), meta)

    def alpha(k, value):  # TF alpha of set k at a data value (through the levels)
        return np.interp(value, meta.levels, pal.tf[k, :, 3])

    # Materials sit at background 40, interior 340, shell 1240, core 2240, vessel 3040.
    assert alpha(1, 1240) > 0 and alpha(0, 1240) == 0
    assert alpha(0, 2240) > 0 and alpha(0, 3040) > 0 and alpha(1, 2240) == 0
    for k in (0, 1):
        assert alpha(k, 40) == 0 and alpha(k, 340) == 0
    # Position fade: the nearest material (u = 0) is more transparent than the farthest.
    assert pal.pos[1, 0, 3] < 0.2 < pal.pos[1, 255, 3]


def test_later_style_presets_use_their_features_as_the_volume_allows():
    assert presets.names()[5:] == ["technical", "cartoon"]
    values = phantom_like()
    meta = meta_from(values, 40)
    # The 2-D histogram of index x magnitude byte, as prep stores it.
    _, idx = _levels_and_indices(values)
    grad = np.linalg.norm(np.gradient(values), axis=0)
    mag = np.clip(grad / grad.max() * 255, 0, 255).astype(np.int64)
    meta.histogram2d = np.bincount(idx.ravel() * 256 + mag.ravel(), minlength=65536).reshape(
        256, 256
    )
    for curvature in (False, True):
        meta.curvature = curvature
        tech, cartoon = presets.get("technical", meta), presets.get("cartoon", meta)
        (boundary,) = tech.sets
        assert len(boundary.transfer.primitives) == 2 and tech.halo.enabled
        # Boundaries: high gradient magnitudes only (the interiors' are near zero).
        assert all(p.gradient[0] >= 0.02 for p in boundary.transfer.primitives)
        assert cartoon.sets[0].tone.bands == 3
        for s in (boundary, cartoon.sets[0]):
            assert s.silhouette.enabled
            assert (s.silhouette.thickness is not None) == curvature
        check_preset_set(meta, tech)
    # The boundary table shows a fraction of the texels its value ranges hold.
    pal = build_palettes(presets.get("technical", meta), View(), meta)
    rows = pal.tf2d.shape[2]
    joint = meta.histogram2d.reshape(256, rows, 256 // rows).sum(axis=2)
    shown = (joint * (pal.tf2d[0, :, :, 3] > 0)).sum()
    in_range = (joint * (pal.tf[0, :, 3] > 0)[:, None]).sum()
    assert 0 < shown < 0.6 * in_range


def test_presets_on_a_constant_volume_do_not_fail():
    meta = meta_from(np.full((8, 8, 8), 7, dtype=np.uint8), 8)
    for name in presets.names():
        presets.get(name, meta)


REAL = ["headsq_quarter_ct.h5", "carotid_mra.h5", "neghip_sim.h5"]


@pytest.mark.parametrize("filename", REAL)
def test_presets_on_real_data(shared_data, filename):
    path = shared_data / filename
    if not path.is_file():
        need("data", f"{filename} not in ../shared/data")
    with h5py.File(path, "r") as f:
        data = f["volume"][...]
    meta = meta_from(data, max(data.shape))
    for name in presets.names():
        check_preset_set(meta, presets.get(name, meta))


def test_load_style_forms(tmp_path):
    meta = meta_from(phantom_like(), 40)
    assert load_style("preset:tone", meta) == presets.get("tone", meta)
    with pytest.raises(StyleError, match="unknown preset 'nope'"):
        load_style("preset:nope", meta)
    with pytest.raises(StyleError, match="not found"):
        load_style(tmp_path / "none.json", meta)

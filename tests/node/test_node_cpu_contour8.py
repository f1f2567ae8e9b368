"""The 8-wide contour (cluster.node.cpu.contour8), compiled as the kernels are (fastmath),
against the contract's silhouette curve (cluster.style.palettes.silhouette_curve)."""

from __future__ import annotations

import numpy as np
import pytest
from numba import njit

from cluster.node.cpu.contour8 import contour8
from cluster.node.cpu.layout import FASTMATH
from cluster.style.palettes import silhouette_curve


@njit(cache=False, fastmath=FASTMATH)
def _call(a, k1, k2, ev, inv, wt, st, sf, op):
    f = np.float32
    return contour8(
        (f(a[0]), f(a[1]), f(a[2]), f(a[3]), f(a[4]), f(a[5]), f(a[6]), f(a[7])),
        (f(k1[0]), f(k1[1]), f(k1[2]), f(k1[3]), f(k1[4]), f(k1[5]), f(k1[6]), f(k1[7])),
        (f(k2[0]), f(k2[1]), f(k2[2]), f(k2[3]), f(k2[4]), f(k2[5]), f(k2[6]), f(k2[7])),
        (f(ev[0]), f(ev[1]), f(ev[2]), f(ev[3]), f(ev[4]), f(ev[5]), f(ev[6]), f(ev[7])),
        (f(inv[0]), f(inv[1]), f(inv[2]), f(inv[3]), f(inv[4]), f(inv[5]), f(inv[6]), f(inv[7])),
        (f(wt[0]), f(wt[1]), f(wt[2]), f(wt[3]), f(wt[4]), f(wt[5]), f(wt[6]), f(wt[7])),
        f(st), f(sf), f(op),
    )  # fmt: skip


def _expected(a, k1, k2, ev, inv, wt, st, sf, op):
    """docs/contract.md#curvature-contours, texel by texel, in float64."""
    akv = np.abs(k2 + (k1 - k2) * np.clip(ev * ev * inv, 0, 1))

    def width(scale):
        tau = np.clip(scale * akv, 0.0, 1.0)
        return np.sqrt(tau * (2.0 - tau))

    w = width(st)
    return float(np.sum(wt * silhouette_curve(a, w, width(sf) - w, op)))


@pytest.mark.parametrize("seed", range(6))
def test_contour8_is_the_weighted_sum_of_each_texels_contour(seed):
    rng = np.random.default_rng(seed)
    a = rng.uniform(0, 1, 8)
    a[:2] = [0.0, 1.0]  # on the silhouette, and facing the viewer
    k1, k2 = rng.normal(0, 60, 8), rng.normal(0, 60, 8)
    k1[2] = k2[2] = 0.0  # flat: no line but where |N . V| is 0
    ev, inv = rng.uniform(-1, 1, 8), rng.uniform(1, 50, 8)
    wt = rng.dirichlet(np.ones(8))
    wt[3] = 0.0  # a texel without a normal
    st, sf, op = 0.004, 0.0045, 0.8
    got = _call(a, k1, k2, ev, inv, wt, st, sf, op)
    want = _expected(a, k1, k2, ev, inv, wt, st, sf, op)
    assert got == pytest.approx(want, abs=2e-5)
    assert 0.0 <= got <= op + 1e-6


def test_contour8_draws_the_whole_line_where_the_curvature_saturates():
    # |kv| so large that both widths are 1 (a ball thinner than the line): every
    # texel draws the line's full opacity, the one facing V too.
    a = np.array([0, 0.2, 0.5, 0.9, 0.99, 0.3, 0.1, 1.0])
    big = np.full(8, 1e6)
    wt = np.full(8, 1 / 8)
    got = _call(a, big, big, np.zeros(8), np.ones(8), wt, 0.01, 0.02, 0.5)
    assert got == pytest.approx(0.5, abs=1e-6)


def test_contour8_takes_a_negative_pixel_size_as_zero():
    # (a pixel's size rounded below 0 near a perspective eye: no line width, no NaN)
    a = np.array([0, 0.2, 0.5, 0.9, 0.99, 0.3, 0.1, 1.0])
    k = np.full(8, 50.0)
    wt = np.full(8, 1 / 8)
    got = _call(a, k, k, np.zeros(8), np.ones(8), wt, -1e-7, -1e-7, 0.5)
    assert got == pytest.approx(_expected(a, k, k, np.zeros(8), np.ones(8), wt, 0, 0, 0.5))
    assert got == pytest.approx(0.5 / 8)  # only |N . V| = 0 lies within a width of 0

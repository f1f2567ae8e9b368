"""The 240-direction codebook: error bounds, determinism, exact O(1) lookup."""

from __future__ import annotations

import numpy as np
import pytest

from cluster.volume import NO_GRADIENT, codebook_errors, direction_index, directions
from cluster.volume.codebook import build_codebook, random_directions


def test_shape_and_unit_length():
    d = directions()
    assert d.shape == (240, 3) and d.dtype == np.float64
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0, atol=1e-12)
    assert len(np.unique(np.round(d, 6), axis=0)) == 240


def test_error_bounds_over_random_directions():
    mean, worst = codebook_errors(n=300_000)
    assert mean <= 5.5
    assert worst <= 10.5


def test_covering_radius_exact():
    """Worst case over the whole sphere: circumradius of the Delaunay triangles."""
    from scipy.spatial import ConvexHull

    d = directions()
    tri = d[ConvexHull(d).simplices]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    n *= np.sign((n * tri[:, 0]).sum(1))[:, None]
    worst = np.degrees(np.arccos((n * tri[:, 0]).sum(1))).max()
    assert worst <= 10.5


def test_construction_is_deterministic():
    a = build_codebook(iterations=2, samples=20_000)
    b = build_codebook(iterations=2, samples=20_000)
    assert a.shape == (240, 3)
    np.testing.assert_array_equal(a, b)


def test_index_equals_brute_force_nearest():
    v = np.random.default_rng(3).normal(size=(100_000, 3)) * 5.0
    got = direction_index(v)
    want = np.argmax(v @ directions().T, axis=1)
    assert got.dtype == np.uint8
    np.testing.assert_array_equal(got, want)


def test_index_float32_and_shapes():
    v = random_directions(4000, seed=9).reshape(10, 20, 20, 3).astype(np.float32)
    got = direction_index(v)
    assert got.shape == (10, 20, 20)
    want = np.argmax(v.reshape(-1, 3).astype(np.float64) @ directions().T, axis=1)
    assert np.mean(got.ravel() == want) > 0.999  # float32 rounding may flip exact ties only


def test_codebook_vectors_map_to_themselves_and_zero_is_no_gradient():
    d = directions()
    np.testing.assert_array_equal(direction_index(d), np.arange(240))
    out = direction_index(np.zeros((3, 3)))
    assert np.all(out == NO_GRADIENT)


def test_axis_and_cube_edge_directions():
    """Vectors on cube-map face boundaries still get the exact nearest."""
    pts = []
    for s in (-1.0, 1.0):
        for a in range(3):
            e = np.zeros(3)
            e[a] = s
            pts.append(e)
    pts += [[1, 1, 0], [1, -1, 0], [0, 1, 1], [1, 1, 1], [-1, -1, -1], [1, 1, -1]]
    v = np.array(pts, dtype=np.float64)
    np.testing.assert_array_equal(direction_index(v), np.argmax(v @ directions().T, axis=1))


def test_bad_shape():
    with pytest.raises(ValueError, match="shape"):
        direction_index(np.zeros((4, 2)))

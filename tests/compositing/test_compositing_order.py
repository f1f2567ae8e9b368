"""Visibility order from the k-d tree: analytic cases and a ray-cast check."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from cluster.compositing import visibility_order


def camera(projection: str, eye=(0.0, 0.0, 3.0), forward=None) -> SimpleNamespace:
    """Stand-in with the three fields the order reads (duck typing)."""
    eye = np.asarray(eye, float)
    if forward is None:
        forward = -eye / np.linalg.norm(eye)
    forward = np.asarray(forward, float)
    forward = forward / np.linalg.norm(forward)
    return SimpleNamespace(eye=eye, forward=forward, projection=projection)


def split(axis: int, pos: float, left, right) -> dict:
    return {"axis": axis, "pos": pos, "left": left, "right": right}


def leaf(i: int) -> dict:
    return {"brick": i}


X_SPLIT = split(0, 0.0, leaf(0), leaf(1))


def test_single_brick() -> None:
    assert visibility_order(leaf(4), camera("orthographic")) == [4]


@pytest.mark.parametrize(
    ("forward", "expected"),
    [((1, 0, 0), [0, 1]), ((-1, 0, 0), [1, 0]), ((0.3, 0.2, -1), [0, 1]), ((-0.3, 5, 1), [1, 0])],
)
def test_orthographic_uses_sign_of_forward(forward, expected) -> None:
    # The eye position is irrelevant for orthographic views: put it anywhere.
    cam = camera("orthographic", eye=(5.0, 0.0, 0.0), forward=forward)
    assert visibility_order(X_SPLIT, cam) == expected


@pytest.mark.parametrize(
    ("eye", "expected"),
    [((-2, 0, 0), [0, 1]), ((2, 0, 0), [1, 0]), ((-0.1, 0, 3), [0, 1]), ((0.1, 0, 3), [1, 0])],
)
def test_perspective_uses_side_of_eye(eye, expected) -> None:
    # Forward deliberately points away from the plane normal's sign.
    cam = camera("perspective", eye=eye, forward=(0, 0, -1))
    assert visibility_order(X_SPLIT, cam) == expected


def test_perspective_eye_between_planes() -> None:
    # Slabs along y: 0 below -0.2, 1 between, 2 above 0.2; the eye sits in 1.
    tree = split(1, -0.2, leaf(0), split(1, 0.2, leaf(1), leaf(2)))
    cam = camera("perspective", eye=(0, 0.0, 3), forward=(0, 0, -1))
    order = visibility_order(tree, cam)
    assert order[0] == 1  # the slab holding the eye is in front of both others
    assert sorted(order) == [0, 1, 2]
    # An orthographic camera looking up sees them bottom to top.
    assert visibility_order(tree, camera("orthographic", forward=(0, 1, 0))) == [0, 1, 2]
    assert visibility_order(tree, camera("orthographic", forward=(0, -1, 0))) == [2, 1, 0]


def test_three_levels_from_each_octant() -> None:
    # Eight octant bricks, brick index = 4 z + 2 y + x (bit set = upper side).
    def octants(axis: int, prefix: int):
        if axis < 0:
            return leaf(prefix)
        return split(axis, 0.0, octants(axis - 1, prefix), octants(axis - 1, prefix | 1 << axis))

    tree = octants(2, 0)
    for signs in np.ndindex(2, 2, 2):
        forward = np.where(np.array(signs) == 1, 1.0, -1.0)
        order = visibility_order(tree, camera("orthographic", forward=forward))
        # The octant nearest the camera first, the farthest last.
        near = sum(1 << a for a in range(3) if forward[a] < 0)
        assert order[0] == near and order[-1] == 7 - near
        # Every brick comes after all bricks that are nearer on every axis.
        pos = {b: i for i, b in enumerate(order)}
        for a in range(8):
            for b in range(8):
                nearer = all(
                    ((a >> k) & 1) == ((b >> k) & 1) or ((a >> k) & 1) == (near >> k) & 1
                    for k in range(3)
                )
                if a != b and nearer:
                    assert pos[a] < pos[b]


def random_tree(rng, lo, hi, bricks: list, depth: int) -> dict:
    """A random k-d tree over box [lo, hi]; bricks collects (lo, hi) per leaf."""
    if depth == 0 or rng.uniform() < 0.2:
        bricks.append((lo.copy(), hi.copy()))
        return leaf(len(bricks) - 1)
    axis = int(rng.integers(0, 3))
    margin = 0.1 * (hi[axis] - lo[axis])
    pos = float(rng.uniform(lo[axis] + margin, hi[axis] - margin))
    upper_lo, lower_hi = lo.copy(), hi.copy()
    upper_lo[axis] = lower_hi[axis] = pos
    left = random_tree(rng, lo, lower_hi, bricks, depth - 1)
    right = random_tree(rng, upper_lo, hi, bricks, depth - 1)
    return split(axis, pos, left, right)


def entry_distances(origins, dirs, lo, hi) -> np.ndarray:
    """Slab test: distance along each ray to where it enters the box (inf: misses)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (lo - origins) / dirs
        t2 = (hi - origins) / dirs
    tmin = np.nanmax(np.minimum(t1, t2), axis=1)
    tmax = np.nanmin(np.maximum(t1, t2), axis=1)
    tmin = np.maximum(tmin, 0.0)
    return np.where(tmax > tmin + 1e-9, tmin, np.inf)


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("projection", ["orthographic", "perspective"])
def test_order_agrees_with_ray_casting(seed: int, projection: str) -> None:
    """Every ray must meet the bricks it crosses in the order returned."""
    rng = np.random.default_rng(seed)
    bricks: list = []
    tree = random_tree(rng, np.full(3, -0.5), np.full(3, 0.5), bricks, depth=4)
    for trial in range(8):
        if projection == "perspective" and trial % 2:
            eye = rng.uniform(-0.45, 0.45, 3)  # inside the volume, between planes
        else:
            d = rng.normal(size=3)
            eye = 2.5 * d / np.linalg.norm(d)
        forward = -eye + rng.normal(scale=0.2, size=3)
        cam = camera(projection, eye=eye, forward=forward)
        order = visibility_order(tree, cam)
        assert sorted(order) == list(range(len(bricks)))
        n = 4000
        if projection == "orthographic":
            right = np.cross(cam.forward, [0.3, 1.0, 0.1])
            right /= np.linalg.norm(right)
            up = np.cross(right, cam.forward)
            uv = rng.uniform(-1, 1, (n, 2))
            origins = cam.eye + uv[:, :1] * right + uv[:, 1:] * up
            dirs = np.broadcast_to(cam.forward, (n, 3))
        else:
            origins = np.broadcast_to(cam.eye, (n, 3))
            dirs = rng.normal(size=(n, 3))
        t = np.stack([entry_distances(origins, dirs, lo, hi) for lo, hi in bricks], axis=1)
        # Columns in visibility order: along each ray, the entry distances of
        # the bricks it meets must then never decrease.
        t = t[:, order]
        met = np.isfinite(t)
        before = np.maximum.accumulate(np.where(met, t, -np.inf), axis=1)
        before = np.concatenate([np.full((n, 1), -np.inf), before[:, :-1]], axis=1)
        bad = met & (t < before - 1e-9)
        assert not bad.any(), f"a ray meets the bricks out of the order {order}"


def test_real_camera() -> None:
    from cluster import style

    view = style.View.from_dict({"eye": [3, 0.5, 0.2], "projection": "perspective"})
    cam = style.Camera.from_view(view)
    assert visibility_order(X_SPLIT, cam) == [1, 0]
    view = style.View.from_dict({"eye": [-3, 0.5, 0.2]})
    assert visibility_order(X_SPLIT, style.Camera.from_view(view)) == [0, 1]


@pytest.mark.parametrize(
    ("tree", "cam", "message"),
    [
        (X_SPLIT, SimpleNamespace(eye=(0, 0, 3), forward=(0, 0, 1), projection="fisheye"), "fish"),
        (split(3, 0.0, leaf(0), leaf(1)), camera("orthographic"), "axis"),
        ({"axis": 0, "pos": 0.0, "left": leaf(0)}, camera("orthographic"), "right"),
        (split(0, 0.0, leaf(0), leaf(0)), camera("orthographic"), "more than once"),
        (split(0, 0.0, leaf(0), [1]), camera("orthographic"), "dict"),
    ],
)
def test_bad_trees_and_cameras(tree, cam, message) -> None:
    with pytest.raises(ValueError, match=message):
        visibility_order(tree, cam)

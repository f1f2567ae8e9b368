"""Helpers for the brick renderer tests: tiny volumes and bricks, views, styles, diff images.

``gl_frame`` builds ``cluster.node.BrickRenderer`` at call time, so a module that
adopts the GL tests with the CPU backend standing in (``testkit.stand_in``) gets
the CPU renderer there.
"""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np

from cluster.node.core.occupancy import block_range
from cluster.style import Style
from cluster.volume import Brick, Volume, prepare
from cluster.volume.bricksize import BrickSize

# Two small views of the blob that the clip and sampling tests render.
ORTHO = {"eye": [0.6, 0.5, 2.7], "size": [36, 32]}
PERSP = {"eye": [-1.1, 0.8, 2.0], "size": [36, 32], "projection": "perspective"}
# A soft index transfer function: split renders stay within 1e-4 of the whole one.
SOFT_POINTS = [[0, 1, 1, 1, 0], [90, 0.9, 0.6, 0.4, 0.0], [255, 1, 0.9, 0.8, 0.7]]


def lit_style(sampling: float, points: list | None = None) -> Style:
    """One set with silhouettes, specular and depth cue on over index ``points``."""
    return Style.from_dict(
        {
            "sampling": sampling,
            "depth_cue": {"enabled": True},
            "sets": [
                {
                    "transfer": {"space": "index", "points": points or SOFT_POINTS},
                    "silhouette": {"enabled": True, "width": 0.3, "opacity": 0.8},
                    "specular": {"enabled": True, "strength": 0.5, "shininess": 8},
                }
            ],
        }
    )


def gl_frame(ctx, brick, meta, pal, cam, seed=0) -> np.ndarray:
    """One brick rendered by the GL renderer, as a full premultiplied RGBA frame."""
    from cluster.node import BrickRenderer

    with BrickRenderer(brick, meta, ctx) as r:
        return r.render(pal, cam, seed=seed).to_full()


#: One brick per worker, whatever the volume's size (the pyramid's and native bricks' tests).
NATIVE = BrickSize("native", 1 << 30)
#: The pyramid tests' volume: odd sides ``(z, y, x)``, so the lattice overhangs the
#: upper faces, and anisotropic spacing (:func:`blob_volume`).
PYRAMID_SHAPE, PYRAMID_SPACING = (35, 33, 37), (1.3, 1.0, 0.8)


def blob_volume(shape_zyx=(14, 12, 16), spacing=(1.0, 1.0, 1.0)) -> Volume:
    """A soft ellipsoid on a gentle ramp: bright core, dim halo, varied normals."""
    z, y, x = (np.arange(n, dtype=np.float64) for n in shape_zyx)
    z, y, x = np.meshgrid(z, y, x, indexing="ij")
    cz, cy, cx = ((n - 1) / 2 for n in shape_zyx)
    r2 = ((x - cx) / (0.35 * shape_zyx[2])) ** 2 + ((y - cy) / (0.3 * shape_zyx[1])) ** 2
    r2 += ((z - cz) / (0.33 * shape_zyx[0])) ** 2
    data = 1000.0 * np.exp(-r2) + 8.0 * x
    return Volume(data.astype(np.float32), spacing, "blob", "test")


def sub_brick(brick: Any, index: int, i0: int, i1: int, lo_x: float, hi_x: float) -> Brick:
    """Texels ``[i0, i1)`` along x of ``brick`` as a brick owning ``[lo_x, hi_x]``."""
    s = brick.scalar[:, :, i0:i1]
    bmin, bmax = block_range(s, 8)
    lo = np.array(brick.lo_xyz, np.float64)
    hi = np.array(brick.hi_xyz, np.float64)
    lo[0], hi[0] = lo_x, hi_x
    origin = np.array(brick.origin_xyz, np.float64)
    origin[0] += i0 * brick.step_xyz[0]
    return Brick(
        index=index,
        scalar=np.ascontiguousarray(s),
        direction=np.ascontiguousarray(brick.direction[:, :, i0:i1]),
        magnitude=np.ascontiguousarray(brick.magnitude[:, :, i0:i1]),
        origin_xyz=origin,
        step_xyz=np.array(brick.step_xyz, np.float64),
        lo_xyz=lo,
        hi_xyz=hi,
        block_min=bmin,
        block_max=bmax,
    )


def texel_box(brick: Any, index: int, c0_xyz, c1_xyz) -> Brick:
    """The part of ``brick`` owning texel intervals ``[c0, c1)`` per axis (x, y, z).

    Interval ``c`` of a brick spans ``lo + c * step .. lo + (c + 1) * step``; the
    part keeps texels ``[c0, c1 + 2)`` (one ghost each side), so it shares the
    whole brick's texel grid and a split render composites exactly to the whole.
    """
    c0 = np.asarray(c0_xyz, np.int64)
    c1 = np.asarray(c1_xyz, np.int64)
    zyx = tuple(slice(int(c0[a]), int(c1[a]) + 2) for a in (2, 1, 0))
    s = np.ascontiguousarray(brick.scalar[zyx])
    bmin, bmax = block_range(s, 8)
    step = np.array(brick.step_xyz, np.float64)
    lo_b = np.array(brick.lo_xyz, np.float64)
    hi_b = np.array(brick.hi_xyz, np.float64)
    full = np.array(brick.scalar.shape[::-1]) - 2
    lo = np.where(c0 == 0, lo_b, lo_b + c0 * step)
    hi = np.where(c1 == full, hi_b, lo_b + c1 * step)
    return Brick(
        index=index,
        scalar=s,
        direction=np.ascontiguousarray(brick.direction[zyx]),
        magnitude=np.ascontiguousarray(brick.magnitude[zyx]),
        origin_xyz=np.array(brick.origin_xyz, np.float64) + c0 * step,
        step_xyz=step,
        lo_xyz=lo,
        hi_xyz=hi,
        block_min=bmin,
        block_max=bmax,
    )


def kd_split(brick: Any, workers: int) -> tuple[list[Brick], dict]:
    """``brick`` cut into ``workers`` parts on its own texel grid, and their k-d tree.

    Cuts as the preparation does (longest side, ``floor(P / 2) / P`` of it to
    the lower side), but on texel interval boundaries, so a split render must
    equal the unsplit one (to float rounding of the texel coordinates).
    """
    bricks: list[Brick] = []
    step = np.array(brick.step_xyz, np.float64)
    lo_b = np.array(brick.lo_xyz, np.float64)

    def node(c0: np.ndarray, c1: np.ndarray, p: int) -> dict:
        if p == 1:
            bricks.append(texel_box(brick, len(bricks), c0, c1))
            return {"brick": len(bricks) - 1}
        axis = int(np.argmax((c1 - c0) * step))
        cut = int(c0[axis] + round((c1[axis] - c0[axis]) * (p // 2) / p))
        lo_c1, hi_c0 = c1.copy(), c0.copy()
        lo_c1[axis] = hi_c0[axis] = cut
        left = node(c0, lo_c1, p // 2)
        right = node(hi_c0, c1, p - p // 2)
        pos = float(lo_b[axis] + cut * step[axis])
        return {"axis": axis, "pos": pos, "left": left, "right": right}

    full = np.array(brick.scalar.shape[::-1], np.int64) - 2
    tree = node(np.zeros(3, np.int64), full, workers)
    return bricks, tree


def prepared(volume: Volume, workers: int = 1, brick: int = 16):
    return prepare(volume, workers, brick=brick, progress=False)


def soft_ball(n: int, radius: float) -> SimpleNamespace:
    """A ball of high values, radius ``radius`` voxels, in an ``n``^3 grid, its edge a
    logistic of width 1.5 voxels; prepared as one native brick (``meta``, ``brick``)
    beside its ``data``."""
    c = (n - 1) / 2
    z, y, x = np.meshgrid(*(np.arange(n) - c,) * 3, indexing="ij")
    r = np.sqrt(x * x + y * y + z * z)
    data = np.rint(255.0 / (1.0 + np.exp((r - radius) / 1.5))).astype(np.uint8)
    prep = prepare(Volume(data, (1.0, 1.0, 1.0), "ball", "test"), 1, n + 2, progress=False)
    return SimpleNamespace(meta=prep.meta, brick=prep.bricks[0], data=data)


def save_diff(folder: Path, name: str, got: np.ndarray, want: np.ndarray) -> Path:
    """Side by side: got | want | 8 x |difference|, over white, as a PNG."""
    from PIL import Image

    def rgb(a):
        return a[..., :3] + (1.0 - a[..., 3:4])

    diff = np.abs(got - want)[..., :3] * 8.0
    row = np.concatenate([rgb(got), rgb(want), diff], axis=1)
    path = folder / f"{name}.png"
    Image.fromarray((np.clip(row, 0, 1) * 255 + 0.5).astype(np.uint8)).save(path)
    return path


#: Eyes of the split-vs-unsplit checks (oblique, from behind, along +z).
SPLIT_EYES = [(2.5, 0.4, 1.0), (-1.5, 0.7, 2.0), (0.0, 0.0, 3.0)]


def split_halves(whole: Brick) -> tuple[Brick, Brick, dict]:
    """An 18-texel brick cut into two at texel 8 of its 16 owned intervals, and its tree."""
    step = whole.step_xyz[0]
    mid = float(whole.lo_xyz[0] + 8 * step)
    left = sub_brick(whole, 0, 0, 10, float(whole.lo_xyz[0]), mid)
    right = sub_brick(whole, 1, 8, 18, mid, float(whole.hi_xyz[0]))
    tree = {"axis": 0, "pos": mid, "left": {"brick": 0}, "right": {"brick": 1}}
    return left, right, tree


def assert_split_matches(make, whole, pal, cam, artifacts: Path, name: str, seed: int = 0):
    """The two halves of ``whole``, composited, equal ``whole``'s frame within 1e-4.

    ``make(brick)`` opens a renderer (a context manager) for one brick.
    """
    from cluster.compositing import composite_serial, visibility_order

    left, right, tree = split_halves(whole)
    with make(whole) as r:
        want = r.render(pal, cam, seed=seed).to_full()
    parts = []
    for b in (left, right):
        with make(b) as r:
            parts.append(r.render(pal, cam, seed=seed))
    got = composite_serial(parts, visibility_order(tree, cam)).to_full()
    err = float(np.abs(got - want).max())
    if err > 1e-4:
        save_diff(artifacts, name, got, want)
    assert want[..., 3].max() > 0.3
    assert err <= 1e-4, f"{name}: split differs by {err}"

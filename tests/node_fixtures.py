"""Helpers for the GL renderer tests: a shared EGL context and tiny volumes."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from conftest import need

from cluster.node.packing import block_range
from cluster.volume import Brick, Volume, prepare


@pytest.fixture(scope="session")
def ctx():
    """One headless context for the session; each test must leave no GL error."""
    from cluster.node import RendererError, create_context

    try:
        context = create_context()
    except RendererError as exc:
        need("gl", f"no headless GL here: {exc}")
    yield context
    context.release()


@pytest.fixture
def gl(ctx):
    """The session context, checked for GL errors after the test."""
    assert ctx.error == "GL_NO_ERROR"
    yield ctx
    err = ctx.error
    assert err == "GL_NO_ERROR", f"the test left a GL error: {err}"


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


def prepared(volume: Volume, workers: int = 1, brick: int = 16):
    return prepare(volume, workers, brick=brick, progress=False)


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

"""The grids the exact reference frame samples, and which of prep's error sources are on.

::

    input_grid(data, spacing)   the input's own voxels (float64, central differences)
    brick_grid(data, meta, i)   brick i's texels before quantisation (prep's resampling)
    Grid.prepared_bytes(meta)   the bytes prep would store for them (cached per quantiser)
    Sources                     the switches of :mod:`cluster.reference.exact`
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

from cluster.volume.bricksize import texels_zyx
from cluster.volume.kdtree import World
from cluster.volume.prepare import quantise_texels
from cluster.volume.resample import brick_taps, resample_fields, texel_geometry

SOURCES = ("scalars", "magnitude", "codebook", "resampling", "spacing")


@dataclass(frozen=True)
class Sources:
    """Which error sources are on (done as the product does them)."""

    scalars: bool = False
    magnitude: bool = False
    codebook: bool = False
    resampling: bool = False
    spacing: bool = False

    @classmethod
    def product(cls) -> Sources:
        return cls(*(True for _ in SOURCES))

    @classmethod
    def only(cls, name: str) -> Sources:
        return dataclasses.replace(cls(), **{name: True})

    def without(self, name: str) -> Sources:
        return dataclasses.replace(self, **{name: False})


@dataclass
class Grid:
    """Float samples on a regular lattice: voxel ``(k, j, i)`` at ``origin + (i, j, k) * step``."""

    value: np.ndarray  # (nz, ny, nx)
    gradient: np.ndarray  # (nz, ny, nx, 3) xyz, data units per physical length
    origin_xyz: np.ndarray
    step_xyz: np.ndarray
    lo_xyz: np.ndarray  # the box whose samples are drawn
    hi_xyz: np.ndarray
    _bytes: dict[Any, Any] = dataclasses.field(default_factory=dict, repr=False, compare=False)
    _units: dict[Any, Any] = dataclasses.field(default_factory=dict, repr=False, compare=False)

    def forget(self) -> None:
        """Drop the cached unit outputs (they hold several bytes per voxel and variant)."""
        self._units.clear()

    def prepared_bytes(self, meta: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Scalar index, direction index and magnitude byte of every voxel, as prep makes them.

        Computed once per grid and quantiser: they do not depend on the style or view.
        """
        key = (float(meta.magnitude_scale), np.asarray(meta.thresholds).tobytes())
        if key not in self._bytes:
            thresholds = np.asarray(meta.thresholds, dtype=np.float32)
            self._bytes[key] = quantise_texels(
                self.value.astype(np.float32),
                self.gradient.astype(np.float32),
                thresholds,
                float(meta.magnitude_scale),
            )
        out: tuple[np.ndarray, np.ndarray, np.ndarray] = self._bytes[key]
        return out


def input_grid(data: np.ndarray, spacing_zyx: tuple[float, float, float]) -> Grid:
    """The input's own voxels, float64, with central differences (clamped at the faces)."""
    world = World(tuple(int(n) for n in data.shape), spacing_zyx)  # type: ignore[arg-type]
    f = np.asarray(data, dtype=np.float64)
    p = np.pad(f, 1, mode="edge")
    core = (slice(1, -1),) * 3
    grads = []
    for axis in (2, 1, 0):  # x, y, z
        hi, lo = list(core), list(core)
        hi[axis], lo[axis] = slice(2, None), slice(None, -2)
        grads.append((p[tuple(hi)] - p[tuple(lo)]) / (2.0 * spacing_zyx[axis]))
    half = world.world_size_xyz / 2
    step = world.spacing_xyz * world.scale
    return Grid(f, np.stack(grads, axis=-1), -half + step / 2, step, -half, half)


def brick_grid(data: np.ndarray, meta: Any, index: int = 0) -> Grid:
    """Brick ``index``'s texels before quantisation (prep's own resampling, float32)."""
    info = meta.bricks[index]
    lo, hi = np.array(info["lo_xyz"], float), np.array(info["hi_xyz"], float)
    world = World(tuple(meta.shape_zyx), tuple(meta.spacing_zyx))
    shape = texels_zyx(meta, info)
    taps = brick_taps(world, lo, hi, shape[::-1])
    f, g = resample_fields(data, tuple(meta.spacing_zyx), taps, (0, shape[0]))
    origin, step = texel_geometry(lo, hi, shape[::-1])
    return Grid(f, g, origin, step, lo, hi)

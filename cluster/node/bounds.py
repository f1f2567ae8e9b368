"""What both brick renderers (GL and CPU) decide before they cast a ray (pure numpy).

::

    Brick + VolumeMeta --BrickBounds.of--> owned box (outer faces widened)
    Palettes + block min/max --BrickFrames._begin--> occupied blocks -> walk box
                                             -> screen rectangle of the frame

One implementation, so the two backends keep exactly the same samples: the
owned box decides which brick a sample on a shared face belongs to, and the
walk box and screen rectangle bound the work of one frame.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from cluster.node import packing
from cluster.volume.types import OUTER_FACE_EPS, Brick, VolumeMeta

Box = tuple[np.ndarray, np.ndarray]
Rect = tuple[int, int, int, int]


def screen_rect(camera: Any, lo: np.ndarray, hi: np.ndarray) -> Rect:
    """``(x0, y0, w, h)`` pixels (y0 from the top) whose rays may meet box [lo, hi].

    The hull of the projected corners, grown by a pixel and clipped to the
    frame; the whole frame when a corner lies behind a perspective eye.
    """
    W, H = int(camera.width), int(camera.height)
    corners = np.array(
        [[(lo, hi)[(c >> a) & 1][a] for a in range(3)] for c in range(8)], dtype=np.float64
    )
    rel = corners - np.asarray(camera.eye, np.float64)
    x = rel @ np.asarray(camera.right, np.float64)
    y = rel @ np.asarray(camera.up, np.float64)
    half_w, half_h = camera.half_extent()
    if camera.projection == "perspective":
        depth = rel @ np.asarray(camera.forward, np.float64)
        if np.any(depth <= 1e-6):
            return (0, 0, W, H)
        nx = x / (depth * half_w)
        ny = y / (depth * half_h)
    else:
        nx = x / half_w
        ny = y / half_h
    px = (nx + 1.0) / 2.0 * W - 0.5
    py = (1.0 - ny) / 2.0 * H - 0.5
    x0 = max(0, int(np.floor(px.min())) - 1)
    x1 = min(W, int(np.ceil(px.max())) + 2)
    y0 = max(0, int(np.floor(py.min())) - 1)
    y1 = min(H, int(np.ceil(py.max())) + 2)
    if x1 <= x0 or y1 <= y0:
        return (0, 0, 0, 0)
    return (x0, y0, x1 - x0, y1 - y0)


class EmptyDistance:
    """The empty-block distance field of the last occupancy, rebuilt when it changes.

    Occupancy follows the transfer functions, not the view, so an orbit
    reuses one field; ``update`` returns the new field only when it changed.
    """

    def __init__(self) -> None:
        self.occupied: np.ndarray | None = None

    def update(self, occupied: np.ndarray) -> np.ndarray | None:
        if occupied is self.occupied:  # BrickFrames hands back its cached array
            return None
        if self.occupied is not None and np.array_equal(occupied, self.occupied):
            return None
        self.occupied = occupied
        return packing.empty_distance(occupied)


@dataclass(frozen=True)
class BrickBounds:
    """A brick's world box, texel grid and owned box (float64, x, y, z order).

    ``own_lo`` / ``own_hi`` are the brick's box with the faces on the
    volume's outer boundary widened by ``OUTER_FACE_EPS``; ``outer_hi`` says
    per axis whether the upper face is the volume's (samples there are kept
    with ``<=``, elsewhere ``<``).
    """

    lo: np.ndarray
    hi: np.ndarray
    origin: np.ndarray
    step: np.ndarray
    own_lo: np.ndarray
    own_hi: np.ndarray
    outer_hi: np.ndarray

    @classmethod
    def of(cls, brick: Brick, meta: VolumeMeta) -> BrickBounds:
        lo = np.asarray(brick.lo_xyz, np.float64)
        hi = np.asarray(brick.hi_xyz, np.float64)
        half = np.asarray(meta.world_size_xyz, np.float64) / 2.0
        tol = 1e-6 * max(1.0, float(np.max(np.abs(half))))
        outer_lo = np.abs(lo + half) <= tol
        outer_hi = np.abs(hi - half) <= tol
        return cls(
            lo=lo,
            hi=hi,
            origin=np.asarray(brick.origin_xyz, np.float64),
            step=np.asarray(brick.step_xyz, np.float64),
            own_lo=np.where(outer_lo, lo - OUTER_FACE_EPS, lo),
            own_hi=np.where(outer_hi, hi + OUTER_FACE_EPS, hi),
            outer_hi=outer_hi,
        )

    def walk_box(self, occupied: np.ndarray, block: int) -> Box | None:
        """World box of the blocks that may be visible, within the owned box."""
        box = packing.occupied_texel_box(occupied, block)
        if box is None:
            return None
        t_lo, t_hi = box
        lo = np.maximum(self.origin + t_lo * self.step, self.own_lo)
        hi = np.minimum(self.origin + t_hi * self.step, self.own_hi)
        if np.any(hi < lo):
            return None
        return lo, hi


class BrickFrames:
    """The start of a frame, shared by the GL and CPU brick renderers.

    A renderer sets ``bounds``, ``block``, ``block_min``, ``block_max``,
    ``stats`` and ``_released``; :meth:`_begin` checks the call and finds the
    frame's occupancy, walk box and screen rectangle.
    """

    bounds: BrickBounds
    block: int
    block_min: np.ndarray
    block_max: np.ndarray
    stats: dict[str, Any]
    _released: bool
    #: (the TFs' visible indices as bytes, occupancy, walk box) of the last frame.
    _occupancy: tuple[bytes, np.ndarray, Box | None] | None = None

    def _begin(self, palettes: Any, camera: Any, seed: int) -> tuple[np.ndarray, Box | None, Rect]:
        if self._released:
            raise RuntimeError(f"{type(self).__name__}.render() after release()")
        if not isinstance(seed, int | np.integer) or seed < 0:
            raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
        # Occupancy and walk box follow the transfer functions' visible indices
        # alone: an orbit or a drag reuses them (a few ms per frame otherwise).
        visible = packing.visible_indices(palettes)
        key = visible.tobytes()
        cached = self._occupancy
        if cached is None or cached[0] != key:
            occ = packing.block_occupancy(visible, self.block_min, self.block_max)
            cached = (key, occ, self.bounds.walk_box(occ, self.block))
            self._occupancy = cached
        _, occ, walk = cached
        rect = (0, 0, 0, 0) if walk is None else screen_rect(camera, *walk)
        self.stats["last_rect"] = rect
        return occ, walk, rect

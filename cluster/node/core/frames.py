"""What both brick renderers (GL and CPU) decide before and after they cast a frame's rays.

::

    Brick + VolumeMeta --BrickFrames._setup_frames--> block min / max, owned box
    Palettes + Camera  --BrickFrames._begin--> occupied blocks -> walk box
                                          -> screen rectangle of the frame
    a renderer's pixels --BrickFrames._image / _empty_frame--> SparseImage, stats

One implementation, so the two backends keep exactly the same samples: the
owned box decides which brick a sample on a shared face belongs to, and the
walk box and screen rectangle bound the work of one frame.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, Self

import numpy as np

from cluster.compositing.sparse import SparseImage
from cluster.node.core.occupancy import (
    EmptyDistance,
    block_occupancy,
    block_range,
    occupied_texel_box,
    visible_indices,
)
from cluster.volume.types import OUTER_FACE_EPS, Brick, VolumeMeta

Box = tuple[np.ndarray, np.ndarray]
Rect = tuple[int, int, int, int]

BLOCKS = (1, 2, 4, 8, 16, 32)
SKIP_BLOCK = 4
"""Edge of the empty-space-skipping blocks, in texels (both renderers' default).
The brick's own 8^3 ``block_min``/``block_max`` are used when this is 8; finer
blocks are computed once from the texels and cut the transparent samples shaded
near surfaces."""

STOP_ALPHA = 1.0 - 1.0 / 2048.0
"""Rays stop once this opaque: what lies behind changes a channel by < 1/2048."""


def check_block(block: int) -> None:
    """Raise ValueError unless ``block`` is a skipping-block edge both renderers take."""
    if block not in BLOCKS:
        raise ValueError(f"block must be a power of two in 1..32, got {block!r}")


def clip_planes(camera: Any) -> np.ndarray:
    """The camera's clip planes as C-contiguous ``(n, 4)`` float64 (none: ``(0, 4)``).

    Rows ``[nx, ny, nz, d]``; a sample ``p`` is kept where ``n . p <= d``.
    """
    clip = getattr(camera, "clip", None)
    if clip is None:
        return np.zeros((0, 4), np.float64)
    return np.ascontiguousarray(clip, np.float64).reshape(-1, 4)


def frame_stats(**extra: Any) -> dict[str, Any]:
    """A renderer's ``stats`` before its upload: the keys both backends keep, then ``extra``.

    ``voxel_bytes_uploaded`` and ``bytes_uploaded_total`` (the brick once, then
    every frame's tables); per frame ``last_frame_bytes`` (palette + occupancy +
    uniform bytes), ``last_readback_s``, ``last_render_s`` (the whole call),
    ``last_rect`` (the screen rectangle); ``frames`` rendered.
    """
    return {
        "voxel_bytes_uploaded": 0,
        "bytes_uploaded_total": 0,
        "last_frame_bytes": 0,
        "last_frame_palette_bytes": 0,
        "last_frame_occupancy_bytes": 0,
        "last_frame_uniform_bytes": 0,
        "last_readback_s": 0.0,
        "frames": 0,
        "last_render_s": 0.0,
        "last_rect": (0, 0, 0, 0),
        **extra,
    }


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
        box = occupied_texel_box(occupied, block)
        if box is None:
            return None
        t_lo, t_hi = box
        lo = np.maximum(self.origin + t_lo * self.step, self.own_lo)
        hi = np.minimum(self.origin + t_hi * self.step, self.own_hi)
        if np.any(hi < lo):
            return None
        return lo, hi


@dataclass(frozen=True)
class PreparedStep:
    """A brick of another step, made ready for a renderer's :meth:`BrickFrames.swap_brick`."""

    brick: Brick
    blocks: tuple[np.ndarray, np.ndarray]  # min, max per skipping block
    packed: Any  # the voxels as the renderer holds them


def block_ranges(brick: Brick, block: int) -> tuple[np.ndarray, np.ndarray]:
    """Min and max of ``brick`` per ``block``-texel skipping block (prep stores them at 8)."""
    if block == 8:
        return (
            np.ascontiguousarray(brick.block_min, np.uint8),
            np.ascontiguousarray(brick.block_max, np.uint8),
        )
    return block_range(brick.scalar, block)


class BrickFrames:
    """The frame set-up and bookkeeping shared by the GL and CPU brick renderers.

    A renderer checks its ``block`` (:func:`check_block`), calls
    :meth:`_setup_frames` once, keeps ``stats`` from :func:`frame_stats` and
    ``_released``; per frame :meth:`_begin` checks the call and finds the
    occupancy, walk box and screen rectangle, and :meth:`_image` or
    :meth:`_empty_frame` closes the frame's stats and wraps the pixels.
    """

    bounds: BrickBounds
    lo: np.ndarray
    hi: np.ndarray
    block: int
    block_min: np.ndarray
    block_max: np.ndarray
    stats: dict[str, Any]
    _released: bool
    _empty: EmptyDistance
    _meta: VolumeMeta
    _shape: tuple[int, ...]
    #: (the TFs' visible indices as bytes, occupancy, walk box) of the last frame.
    _occupancy: tuple[bytes, np.ndarray, Box | None] | None = None

    def _setup_frames(
        self,
        brick: Brick,
        meta: VolumeMeta,
        block: int,
        blocks: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> None:
        """The brick's skipping blocks (``block`` texels a side; ``blocks`` when
        already summarised) and owned box."""
        self._meta, self._shape = meta, tuple(brick.scalar.shape)
        self.block = block
        self.block_min, self.block_max = blocks or block_ranges(brick, block)
        self._empty = EmptyDistance()
        self.bounds = BrickBounds.of(brick, meta)
        self.lo, self.hi = self.bounds.lo, self.bounds.hi

    def prepare_step(self, brick: Brick) -> PreparedStep:
        """What :meth:`swap_brick` needs of ``brick``, computed here (any thread).

        The voxels packed for this renderer and the skipping blocks: the costly
        part of a swap, which a worker's step reader does ahead of time.
        """
        return PreparedStep(brick, block_ranges(brick, self.block), self._pack(brick))

    def swap_brick(self, brick: Brick | PreparedStep) -> None:
        """Render ``brick`` from now on: the same brick of another step of a time series.

        Its geometry must be the held brick's (every step of a series has the
        same split); the voxels and skipping blocks are replaced, nothing is
        rebuilt. A :class:`PreparedStep` (:meth:`prepare_step`) swaps in at once.
        """
        if self._released:
            raise RuntimeError(f"{type(self).__name__}.swap_brick() after release()")
        new = brick.brick if isinstance(brick, PreparedStep) else brick
        bounds = BrickBounds.of(new, self._meta)
        same = tuple(new.scalar.shape) == self._shape and all(
            np.array_equal(getattr(bounds, k), getattr(self.bounds, k))
            for k in ("origin", "step", "own_lo", "own_hi")
        )
        if not same:
            raise ValueError(f"brick {new.index} differs in geometry from the held brick")
        step = brick if isinstance(brick, PreparedStep) else self.prepare_step(new)
        self._setup_frames(step.brick, self._meta, self.block, step.blocks)
        self._occupancy = None
        self._swap_voxels(step.brick, step.packed)

    def _pack(self, brick: Brick) -> Any:
        raise NotImplementedError

    def _swap_voxels(self, brick: Brick, packed: Any) -> None:
        raise NotImplementedError

    def _count_upload(self, voxel_bytes: int) -> None:
        """Count the brick's one upload: its voxels and block summaries."""
        extra = self.block_min.nbytes + self.block_max.nbytes
        self.stats["voxel_bytes_uploaded"] += voxel_bytes
        self.stats["bytes_uploaded_total"] += voxel_bytes + extra

    def _begin(self, palettes: Any, camera: Any, seed: int) -> tuple[np.ndarray, Box | None, Rect]:
        if self._released:
            raise RuntimeError(f"{type(self).__name__}.render() after release()")
        if not isinstance(seed, int | np.integer) or seed < 0:
            raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
        # Occupancy and walk box follow the transfer functions' visible indices
        # alone: an orbit or a drag reuses them (a few ms per frame otherwise).
        visible = visible_indices(palettes)
        key = visible.tobytes()
        cached = self._occupancy
        if cached is None or cached[0] != key:
            occ = block_occupancy(visible, self.block_min, self.block_max)
            cached = (key, occ, self.bounds.walk_box(occ, self.block))
            self._occupancy = cached
        _, occ, walk = cached
        rect = (0, 0, 0, 0) if walk is None else screen_rect(camera, *walk)
        self.stats["last_rect"] = rect
        return occ, walk, rect

    def _image(
        self,
        camera: Any,
        rect: Rect,
        data: np.ndarray,
        t0: float,
        table_bytes: tuple[int, int, int] = (0, 0, 0),
        /,
        **seconds: float,
    ) -> SparseImage:
        """The frame's SparseImage; counts it in ``stats``.

        ``table_bytes``: the palette, occupancy and uniform bytes sent this
        frame; ``seconds``: the backend's own timings (``last_readback_s=...``);
        ``t0``: the frame's start (``time.perf_counter()``).
        """
        pal, occ, uni = table_bytes
        s = self.stats
        s.update(seconds)
        s["last_frame_palette_bytes"] = pal
        s["last_frame_occupancy_bytes"] = occ
        s["last_frame_uniform_bytes"] = uni
        s["last_frame_bytes"] = pal + occ + uni
        s["bytes_uploaded_total"] += pal + occ + uni
        s["frames"] += 1
        s["last_render_s"] = time.perf_counter() - t0
        shape = (int(camera.height), int(camera.width))
        if data.shape[-1] == 5:  # RGBA and the depth (cluster.style.halo)
            depth = np.ascontiguousarray(data[..., 4])
            return SparseImage(shape, rect, np.ascontiguousarray(data[..., :4]), depth)
        return SparseImage(full_shape=shape, rect=rect, data=data)

    def _empty_frame(
        self, camera: Any, t0: float, depth: bool = False, **seconds: float
    ) -> SparseImage:
        """A frame in which the brick shows nothing: an empty rectangle, no work counted.

        ``depth``: of a frame with depth (cluster.style.halo).
        """
        empty = np.zeros((0, 0, 5 if depth else 4), np.float32)
        return self._image(camera, (0, 0, 0, 0), empty, t0, **seconds)

    def release(self) -> None:
        raise NotImplementedError

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()

"""``CpuBrickRenderer``: the brick ray caster as threaded native code (numba).

Same interface, sample contract and output as the GL
:class:`~cluster.node.renderer.BrickRenderer`, for nodes without a GPU, where
GL would be a software rasteriser (docs/performance.md says why)::

    Brick --(once)--> uint32 per voxel (scalar | direction << 8 | magnitude << 16)
                      + 4^3 block min/max
    Palettes --(per frame)--> one 64-byte row per (set, index) + occupancy distance field
    Camera --(per frame)--> cpu_kernels.render_rect over the brick's screen rectangle
                         --> SparseImage

Threads: ``threads`` if given, else ``NUMBA_NUM_THREADS``, else
``LP_NUM_THREADS`` (the per-rank thread count the deploy scripts already
set for llvmpipe), else every core numba sees. MPI ranks on one node share
its cores, so each rank should get its share.
"""

from __future__ import annotations

import os
import time
from typing import Any

import numba
import numpy as np

from cluster.node import cpu_kernels as K
from cluster.node import packing
from cluster.node.bounds import BrickBounds, BrickFrames, EmptyDistance

STOP_ALPHA = 1.0 - 1.0 / 2048.0
"""Rays stop once this opaque (the GL renderer's value)."""

SKIP_BLOCK = 4
COUNT_NAMES = ("steps", "jumps", "texel_reads", "shaded", "rays_walked")
"""Per-frame work counts in ``stats["last_counts"]`` (summed over rays)."""


def max_threads() -> int:
    """The most threads numba will run (its pool size, NUMBA_NUM_THREADS or the cores)."""
    return int(numba.config.NUMBA_NUM_THREADS)  # type: ignore[attr-defined]


def default_threads() -> int:
    """Threads for one renderer: see the module docstring."""
    for name in ("NUMBA_NUM_THREADS", "LP_NUM_THREADS"):
        raw = os.environ.get(name, "").strip()
        if raw.isdigit() and int(raw) > 0:
            return min(int(raw), max_threads())
    return max_threads()


_warm = False


def warm_up() -> None:
    """Load (the first time on a machine: compile, ~15 s) the kernel with an empty frame.

    Renderers call this when built, so the compile never lands inside a
    timed or watched frame.
    """
    global _warm
    if _warm:
        return
    K.render_rect(
        np.zeros((0, 0, 4), np.float32),
        np.zeros((0, len(COUNT_NAMES)), np.int64),
        np.zeros(1, np.uint32),
        np.zeros(1, np.uint8),
        np.zeros((1, 256, K.COLS), np.float32),
        np.zeros((1, 256, K.POS_COLS), np.float32),
        np.zeros(256, np.uint8),
        np.zeros((1, K.N_SETV), np.float64),
        np.ones(K.N_GEO, np.float64),
        np.zeros(K.N_IPAR, np.int64),
        np.zeros((0, 4), np.float64),
        np.zeros((0, 0, 2), np.float64),
    )
    K.depth_bounds(
        np.zeros((0, 0, 2), np.float64),
        np.zeros((0, 6), np.float64),
        np.ones(K.N_GEO, np.float64),
        np.zeros(K.N_IPAR, np.int64),
    )
    _warm = True


def _sparse_image(full_shape: tuple[int, int], rect: tuple[int, int, int, int], data: np.ndarray):
    from cluster.compositing import SparseImage

    return SparseImage(full_shape=full_shape, rect=rect, data=data)


def pack_tables(pal: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, bool]:
    """Per-frame tables of the kernel: ``(pal, pos, any_alpha, setv, depth_on)``.

    ``pal`` is ``(K, 256, 16)`` float32, one cache line per (set, index) in
    the column groups of :data:`cpu_kernels.COLS`; ``pos`` is ``(K, 256, 8)``:
    each entry's rgba and the step to the next one (a linear blend is one
    multiply-add); ``setv`` holds per set the position axis scaled to the
    table's coordinate, whether Pos varies (a constant one is read once, not
    interpolated per sample), that constant and the silhouette colour;
    ``any_alpha`` is ``(256,)`` uint8, bit ``k`` set where set ``k``'s TF alpha
    is above 0 (a sample skips the sets none of its 8 corners can show).
    """
    tf = np.asarray(pal.tf, np.float32)
    k = tf.shape[0]
    if not 1 <= k <= 8:
        raise ValueError(f"palettes must hold 1..8 sets, got {k}")
    table = np.zeros((k, 256, K.COLS), np.float32)
    table[:, :, K.C_TF : K.C_TF + 4] = tf
    table[:, :, K.C_TONE : K.C_TONE + 3] = pal.tone
    table[:, :, K.C_SIL] = pal.sil
    table[:, :, K.C_SPEC : K.C_SPEC + 3] = pal.spec
    table[:, :, K.C_G1] = pal.g1
    table[:, :, K.C_G2] = pal.g2
    entries = np.asarray(pal.pos, np.float32)
    pos = np.zeros((k, 256, K.POS_COLS), np.float32)
    pos[:, :, :4] = entries
    pos[:, :255, 4:] = entries[:, 1:] - entries[:, :-1]
    setv = np.zeros((k, K.N_SETV), np.float64)
    axis = np.asarray(pal.pos_axis, np.float64).reshape(k, 3)
    setv[:, K.S_AXIS : K.S_AXIS + 3] = axis * (255.0 / (2.0 * float(pal.radius)))
    setv[:, K.S_POS_ON] = [float(np.any(entries[i] != entries[i, :1])) for i in range(k)]
    setv[:, K.S_POS : K.S_POS + 4] = entries[:, 0]
    setv[:, K.S_SIL : K.S_SIL + 3] = np.asarray(pal.sil_color, np.float64).reshape(k, 3)
    # bit k of any_alpha[i]: set k's TF alpha at index i is above 0
    any_alpha = np.zeros(256, np.uint8)
    for i in range(k):
        any_alpha |= (tf[i, :, 3] > 0).astype(np.uint8) << np.uint8(i)
    depth_on = bool(np.any(np.asarray(pal.depth_near) != np.asarray(pal.depth_far)))
    return table, pos, any_alpha, setv, depth_on


def super_boxes(occupied: np.ndarray, bounds: BrickBounds, block: int) -> np.ndarray:
    """World boxes ``(n, 6)`` of the occupied super-blocks (``SUPER`` blocks a side).

    Each is a texel wider than its blocks on every side, so it holds every
    sample the kernel reads in those blocks (a sample's block is its cell's
    lower corner, clamped to the grid).
    """
    s = K.SUPER
    nz, ny, nx = occupied.shape
    pad = np.zeros((-(-nz // s) * s, -(-ny // s) * s, -(-nx // s) * s), bool)
    pad[:nz, :ny, :nx] = occupied
    sz, sy, sx = (d // s for d in pad.shape)
    pooled = pad.reshape(sz, s, sy, s, sx, s).any(axis=(1, 3, 5))
    zyx = np.argwhere(pooled)
    if zyx.size == 0:
        return np.zeros((0, 6), np.float64)
    xyz = zyx[:, ::-1].astype(np.float64)
    lo_t = xyz * (s * block) - 1.0
    hi_t = np.minimum((xyz + 1.0) * (s * block), np.array([nx, ny, nz], np.float64) * block) + 1.0
    step = np.abs(bounds.step)
    a = bounds.origin + lo_t * bounds.step
    b = bounds.origin + hi_t * bounds.step
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    # The owned box may reach past the grid's first or last texel: widen the
    # boxes on the grid's faces to it (those samples clamp to the edge blocks).
    first = zyx[:, ::-1] == 0
    last = zyx[:, ::-1] == np.array([sx, sy, sz]) - 1
    lo = np.where(first, np.minimum(lo, bounds.own_lo - step), lo)
    hi = np.where(last, np.maximum(hi, bounds.own_hi + step), hi)
    return np.ascontiguousarray(np.hstack([lo, hi]), np.float64)


class CpuBrickRenderer(BrickFrames):
    """Renders one brick with the NPR model on the CPU; same interface as ``BrickRenderer``.

    Parameters
    ----------
    brick, meta
        A :class:`cluster.volume.Brick` and the volume's ``VolumeMeta``.
    threads
        Threads per frame (see the module docstring for the default).
    block
        Edge of the empty-space-skipping blocks, in texels (as the GL one).
    """

    backend = "cpu"

    def __init__(
        self, brick: Any, meta: Any, threads: int | None = None, block: int = SKIP_BLOCK
    ) -> None:
        if block not in (1, 2, 4, 8, 16, 32):
            raise ValueError(f"block must be a power of two in 1..32, got {block!r}")
        if threads is not None and (not isinstance(threads, int) or threads < 1):
            raise ValueError(f"threads must be a positive integer, got {threads!r}")
        self.threads = min(threads or default_threads(), max_threads())
        self.block = block
        self._released = False
        if block == 8:
            self.block_min = np.ascontiguousarray(brick.block_min, np.uint8)
            self.block_max = np.ascontiguousarray(brick.block_max, np.uint8)
        else:
            self.block_min, self.block_max = packing.block_range(brick.scalar, block)
        self._vox = K.pack_voxels(
            np.ascontiguousarray(brick.scalar, np.uint8),
            np.ascontiguousarray(brick.direction, np.uint8),
            np.ascontiguousarray(brick.magnitude, np.uint8),
        )
        self._empty = EmptyDistance()
        self._dist = np.zeros(self.block_min.shape, np.uint8)
        self._boxes = np.zeros((0, 6), np.float64)
        nz, ny, nx = self._vox.shape
        bz, by, bx = self.block_min.shape

        self.bounds = bounds = BrickBounds.of(brick, meta)
        self.lo, self.hi = bounds.lo, bounds.hi
        self._geo = np.zeros(K.N_GEO, np.float64)
        g = self._geo
        g[K.G_ORIGIN : K.G_ORIGIN + 3] = bounds.origin
        g[K.G_INV_STEP : K.G_INV_STEP + 3] = 1.0 / bounds.step
        g[K.G_STEP : K.G_STEP + 3] = bounds.step
        g[K.G_OWN_LO : K.G_OWN_LO + 3] = bounds.own_lo
        g[K.G_OWN_HI : K.G_OWN_HI + 3] = bounds.own_hi
        g[K.G_STOP] = STOP_ALPHA
        self._ipar = np.zeros(K.N_IPAR, np.int64)
        ip = self._ipar
        ip[K.I_DIM : K.I_DIM + 3] = (nx, ny, nz)
        ip[K.I_NB : K.I_NB + 3] = (bx, by, bz)
        ip[K.I_SHIFT] = int(block).bit_length() - 1
        ip[K.I_HI_INCL : K.I_HI_INCL + 3] = bounds.outer_hi.astype(np.int64)
        warm_up()
        nbytes = self._vox.nbytes + self.block_min.nbytes + self.block_max.nbytes
        self.stats: dict[str, Any] = {
            "voxel_bytes_uploaded": self._vox.nbytes,
            "bytes_uploaded_total": nbytes,
            "last_frame_bytes": 0,
            "last_frame_palette_bytes": 0,
            "last_frame_occupancy_bytes": 0,
            "last_frame_uniform_bytes": 0,
            "last_readback_s": 0.0,
            "frames": 0,
            "last_render_s": 0.0,
            "last_kernel_s": 0.0,
            "last_rect": (0, 0, 0, 0),
            "threads": self.threads,
        }

    def render(self, palettes: Any, camera: Any, seed: int = 0):
        """The brick's premultiplied RGBA over its screen rectangle, as a SparseImage.

        ``seed`` selects the sample-lattice jitter (:mod:`cluster.style.sampling`;
        0: none). Clip planes are read from ``camera.clip`` when the camera has
        them: rows ``[nx, ny, nz, d]``, keeping samples with ``n . p <= d``.
        """
        t0 = time.perf_counter()
        occ, walk, rect = self._begin(palettes, camera, seed)
        W, H = int(camera.width), int(camera.height)
        x0, y0, w, h = rect
        if walk is None or w == 0 or h == 0:
            self._count(0, 0, t0, 0.0)
            return _sparse_image((H, W), (0, 0, 0, 0), np.zeros((0, 0, 4), np.float32))

        table, pos, any_alpha, setv, depth_on = pack_tables(palettes)
        occ_bytes = 0
        dist = self._empty.update(occ)
        if dist is not None:
            self._dist = dist
            self._boxes = super_boxes(occ, self.bounds, self.block)
            occ_bytes = dist.nbytes
        clip = _clip_planes(camera)

        g, ip = self._geo, self._ipar
        g[K.G_WALK_LO : K.G_WALK_LO + 3] = walk[0]
        g[K.G_WALK_HI : K.G_WALK_HI + 3] = walk[1]
        g[K.G_EYE : K.G_EYE + 3] = camera.eye
        g[K.G_FWD : K.G_FWD + 3] = camera.forward
        g[K.G_RIGHT : K.G_RIGHT + 3] = camera.right
        g[K.G_UP : K.G_UP + 3] = camera.up
        g[K.G_VIEW : K.G_VIEW + 3] = palettes.view_dir
        g[K.G_NEAR : K.G_NEAR + 3] = palettes.depth_near
        g[K.G_FAR : K.G_FAR + 3] = palettes.depth_far
        persp = camera.projection == "perspective"
        g[K.G_HALF_X], g[K.G_HALF_Y] = camera.half_extent()
        g[K.G_W], g[K.G_H] = W, H
        g[K.G_DS] = float(palettes.ds)
        g[K.G_CORR] = float(palettes.corr_exponent)
        g[K.G_RADIUS] = float(palettes.radius)
        ip[K.I_PERSP] = int(persp)
        ip[K.I_RECT : K.I_RECT + 4] = rect
        ip[K.I_SEED] = int(seed)
        ip[K.I_DEPTH] = int(depth_on)
        ip[K.I_THREADS] = self.threads

        data = np.zeros((h, w, 4), np.float32)
        counts = np.zeros((h, len(COUNT_NAMES)), np.int64)
        depth = np.empty((h, w, 2), np.float64)
        t_k = time.perf_counter()
        previous = numba.get_num_threads()
        numba.set_num_threads(self.threads)
        try:
            K.depth_bounds(depth, self._boxes, g, ip)
            K.render_rect(
                data,
                counts,
                self._vox.reshape(-1),
                self._dist.reshape(-1),
                table,
                pos,
                any_alpha,
                setv,
                g,
                ip,
                clip,
                depth,
            )
        finally:
            numba.set_num_threads(previous)
        kernel_s = time.perf_counter() - t_k
        self.stats["last_counts"] = dict(zip(COUNT_NAMES, counts.sum(axis=0).tolist(), strict=True))
        pal_bytes = table.nbytes + pos.nbytes + any_alpha.nbytes + setv.nbytes
        self._count(pal_bytes, occ_bytes, t0, kernel_s)
        return _sparse_image((H, W), rect, data)

    def _count(self, pal: int, occ: int, t0: float, kernel_s: float) -> None:
        s = self.stats
        s["last_frame_palette_bytes"] = pal
        s["last_frame_occupancy_bytes"] = occ
        s["last_frame_uniform_bytes"] = 0
        s["last_frame_bytes"] = pal + occ
        s["bytes_uploaded_total"] += pal + occ
        s["last_readback_s"] = 0.0  # the image is written in place: nothing to read back
        s["last_kernel_s"] = kernel_s
        s["frames"] += 1
        s["last_render_s"] = time.perf_counter() - t0

    def release(self) -> None:
        """Drop the voxels; idempotent."""
        if self._released:
            return
        self._released = True
        self._vox = np.zeros((0, 0, 0), np.uint32)
        self._dist = np.zeros((0, 0, 0), np.uint8)

    def __enter__(self) -> CpuBrickRenderer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()


def _clip_planes(camera: Any) -> np.ndarray:
    """The camera's clip planes as ``(n, 4)`` float64 (none: ``(0, 4)``)."""
    clip = getattr(camera, "clip", None)
    if clip is None:
        return np.zeros((0, 4), np.float64)
    arr = np.ascontiguousarray(clip, np.float64).reshape(-1, 4)
    if not np.all(np.isfinite(arr)):
        raise ValueError("camera.clip holds a non-finite value")
    return arr

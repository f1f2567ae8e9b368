"""``CpuBrickRenderer``: the brick ray caster as threaded native code (numba).

Same interface, sample contract and output as the GL
:class:`~cluster.node.gl.renderer.BrickRenderer`, for nodes without a GPU, where
GL would be a software rasteriser (docs/performance.md says why)::

    Brick --(once)--> uint32 per voxel (scalar | direction << 8 | magnitude << 16)
                      + block min / max (``block`` texels a side, 4 by default)
    Palettes --(per frame)--> one 64-byte row per (set, index) + occupancy distance field
    Camera --(per frame)--> kernels.render_rect over the brick's screen rectangle
                         --> SparseImage

Threads: ``threads`` if given, else ``NUMBA_NUM_THREADS``, else
``LP_NUM_THREADS`` (the per-rank thread count the deploy scripts already
set for llvmpipe), else every core numba sees. MPI ranks on one node share
its cores, so each rank should get its share.
"""

from __future__ import annotations

import contextlib
import dataclasses
import fcntl
import os
import time
from collections.abc import Iterator
from typing import Any

import numba
import numpy as np

from cluster.compositing.sparse import SparseImage
from cluster.node.core.frames import (
    SKIP_BLOCK,
    STOP_ALPHA,
    BrickFrames,
    PreparedStep,
    check_block,
    clip_planes,
    frame_stats,
)
from cluster.node.cpu import cache_guard, kernels
from cluster.node.cpu import layout as L
from cluster.node.cpu.contours import contour_inputs, curvature_texels
from cluster.node.cpu.tables import pack_tables, super_boxes, tf2d_offset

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
LOCK_NAME = "compile.lock"


@contextlib.contextmanager
def compile_lock() -> Iterator[None]:
    """Held by one process of a machine at a time, beside numba's cache files.

    The workers of a fresh node all start cold: without it each compiles the
    kernels at once (about a minute of one core each, P of them sharing the
    cores); with it the first compiles and the others, asleep in ``flock``,
    then load its cache. Where the lock file cannot be made (a read-only
    install), nothing is held.
    """
    try:
        f = open(cache_guard.cache_folder() / LOCK_NAME, "a")  # noqa: SIM115 - held below
    except OSError:
        yield
        return
    with f:
        fcntl.flock(f, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


def warm_up() -> None:
    """Load (the first time on a machine: compile, about a minute) the kernels with an
    empty frame, one process of the machine at a time (:func:`compile_lock`).

    Renderers call this when built, so the compile never lands inside a
    timed or watched frame.
    """
    global _warm
    if _warm:
        return
    with compile_lock():
        _load_kernels()
        cache_guard.recheck()  # (sources edited while compiling: drop what was written)
    _warm = True


def _load_kernels() -> None:
    kernels.render_rect(
        np.zeros((0, 0, 4), np.float32),
        np.zeros((0, len(COUNT_NAMES)), np.int64),
        np.zeros(1, np.uint32),
        np.zeros(1, np.uint8),
        np.zeros((1, 256, L.COLS), np.float32),
        np.zeros((1, 256, L.POS_COLS), np.float32),
        np.zeros(256, np.uint8),
        np.zeros((1, L.N_SETV), np.float64),
        np.ones(L.N_GEO, np.float64),
        np.zeros(L.N_IPAR, np.int64),
        np.zeros((0, 4), np.float64),
        np.zeros((0, 0, 2), np.float64),
        np.zeros(16, np.float32),
    )
    kernels.depth_bounds(
        np.zeros((0, 0, 2), np.float64),
        np.zeros((0, 6), np.float64),
        np.ones(L.N_GEO, np.float64),
        np.zeros(L.N_IPAR, np.int64),
    )
    tiny = np.zeros((1, 1, 1), np.uint8)
    kernels.pack_voxels(tiny, tiny, tiny)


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
        check_block(block)
        if threads is not None and (not isinstance(threads, int) or threads < 1):
            raise ValueError(f"threads must be a positive integer, got {threads!r}")
        self.threads = min(threads or default_threads(), max_threads())
        self._released = False
        self._setup_frames(brick, meta, block)
        warm_up()  # (before the packing: pack_voxels compiles under the lock too)
        self._vox = self._pack(brick)
        self._curv = curvature_texels(brick)
        self._dist = np.zeros(self.block_min.shape, np.uint8)
        self._boxes = np.zeros((0, 6), np.float64)
        nz, ny, nx = self._vox.shape
        bz, by, bx = self.block_min.shape

        bounds = self.bounds
        self._geo = np.zeros(L.N_GEO, np.float64)
        g = self._geo
        g[L.G_ORIGIN : L.G_ORIGIN + 3] = bounds.origin
        g[L.G_INV_STEP : L.G_INV_STEP + 3] = 1.0 / bounds.step
        g[L.G_STEP : L.G_STEP + 3] = bounds.step
        g[L.G_OWN_LO : L.G_OWN_LO + 3] = bounds.own_lo
        g[L.G_OWN_HI : L.G_OWN_HI + 3] = bounds.own_hi
        g[L.G_STOP] = STOP_ALPHA
        self._ipar = np.zeros(L.N_IPAR, np.int64)
        ip = self._ipar
        ip[L.I_DIM : L.I_DIM + 3] = (nx, ny, nz)
        ip[L.I_NB : L.I_NB + 3] = (bx, by, bz)
        ip[L.I_SHIFT] = int(block).bit_length() - 1
        ip[L.I_HI_INCL : L.I_HI_INCL + 3] = bounds.outer_hi.astype(np.int64)
        # (texel coordinates of the owned box; the samples inside it stay inside)
        own = (np.array([bounds.own_lo, bounds.own_hi]) - bounds.origin) / bounds.step
        ip[L.I_UNCLAMPED] = int(
            np.all(own[0] >= 0) and np.all(own[1] <= np.array([nx, ny, nz]) - 1)
        )
        self.stats: dict[str, Any] = frame_stats(last_kernel_s=0.0, threads=self.threads)
        self._count_upload(self._vox.nbytes)

    def render(self, palettes: Any, camera: Any, seed: int = 0) -> SparseImage:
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
            times0 = {"last_readback_s": 0.0, "last_kernel_s": 0.0}
            return self._empty_frame(camera, t0, depth=palettes.hit_alpha > 0, **times0)

        table, pos, any_alpha, setv, itp, depth_on = pack_tables(palettes)
        occ_bytes = 0
        dist = self._empty.update(occ)
        if dist is not None:
            self._dist = dist
            self._boxes = super_boxes(occ, self.bounds, self.block)
            occ_bytes = dist.nbytes
        clip = clip_planes(camera)
        # fastmath kernels: a NaN or an infinity would be undefined there
        if not np.all(np.isfinite(clip)):
            raise ValueError("camera.clip holds a non-finite value")

        g, ip = self._geo, self._ipar
        g[L.G_WALK_LO : L.G_WALK_LO + 3] = walk[0]
        g[L.G_WALK_HI : L.G_WALK_HI + 3] = walk[1]
        g[L.G_EYE : L.G_EYE + 3] = camera.eye
        g[L.G_FWD : L.G_FWD + 3] = camera.forward
        g[L.G_RIGHT : L.G_RIGHT + 3] = camera.right
        g[L.G_UP : L.G_UP + 3] = camera.up
        g[L.G_VIEW : L.G_VIEW + 3] = palettes.view_dir
        g[L.G_NEAR : L.G_NEAR + 3] = palettes.depth_near
        g[L.G_FAR : L.G_FAR + 3] = palettes.depth_far
        g[L.G_HALF_X], g[L.G_HALF_Y] = camera.half_extent()
        g[L.G_W], g[L.G_H] = W, H
        g[L.G_DS] = float(palettes.ds)
        g[L.G_CORR] = float(palettes.corr_exponent)
        g[L.G_RADIUS] = float(palettes.radius)
        g[L.G_HIT] = float(palettes.hit_alpha)
        ip[L.I_PERSP] = int(camera.projection == "perspective")
        ip[L.I_RECT : L.I_RECT + 4] = rect
        ip[L.I_SEED] = int(seed)
        ip[L.I_DEPTH] = int(depth_on)
        ip[L.I_THREADS] = self.threads
        ip[L.I_INTERP] = int(bool(palettes.interpolated))
        ip[L.I_TF2D] = tf2d_offset(palettes, itp)
        ctab = contour_inputs(palettes, self._curv, ip)  # (held through the kernel call)

        # (a fifth channel: the depth, cluster.style.halo; inf where no ray is cast)
        data = np.zeros((h, w, 5 if palettes.hit_alpha > 0 else 4), np.float32)
        data[..., 4:] = np.inf
        counts = np.zeros((h, len(COUNT_NAMES)), np.int64)
        depth = np.empty((h, w, 2), np.float64)
        t_k = time.perf_counter()
        previous = numba.get_num_threads()
        numba.set_num_threads(self.threads)
        try:
            kernels.depth_bounds(depth, self._boxes, g, ip)
            kernels.render_rect(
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
                itp,
            )
        finally:
            numba.set_num_threads(previous)
            del ctab
        kernel_s = time.perf_counter() - t_k
        if data.shape[2] > 4:  # the kernel's "no hit" (finite, for fastmath): inf
            data[..., 4][data[..., 4] >= 1e38] = np.inf
        self.stats["last_counts"] = dict(zip(COUNT_NAMES, counts.sum(axis=0).tolist(), strict=True))
        pal_bytes = table.nbytes + pos.nbytes + any_alpha.nbytes + setv.nbytes + itp.nbytes
        sent = (pal_bytes, occ_bytes, 0)
        # The image is written in place: nothing to read back.
        times = {"last_readback_s": 0.0, "last_kernel_s": kernel_s}
        return self._image(camera, rect, data, t0, sent, **times)

    def prepare_step(self, brick: Any) -> PreparedStep:
        """As :meth:`BrickFrames.prepare_step`; the step keeps no texels but the packed ones."""
        step = super().prepare_step(brick)
        none = np.broadcast_to(np.uint8(0), brick.scalar.shape)  # the shape, no memory
        light = dataclasses.replace(brick, scalar=none, direction=none, magnitude=none)
        return dataclasses.replace(step, brick=light)

    def _pack(self, brick: Any) -> np.ndarray:
        return kernels.pack_voxels(
            np.ascontiguousarray(brick.scalar, np.uint8),
            np.ascontiguousarray(brick.direction, np.uint8),
            np.ascontiguousarray(brick.magnitude, np.uint8),
        )

    def _swap_voxels(self, brick: Any, packed: np.ndarray) -> None:
        self._vox = packed
        self._dist = np.zeros(self.block_min.shape, np.uint8)
        self._boxes = np.zeros((0, 6), np.float64)
        self._count_upload(self._vox.nbytes)

    def release(self) -> None:
        """Drop the voxels; idempotent."""
        if self._released:
            return
        self._released = True
        self._vox = np.zeros((0, 0, 0), np.uint32)
        self._dist = np.zeros((0, 0, 0), np.uint8)

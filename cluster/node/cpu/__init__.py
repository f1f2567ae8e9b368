"""The CPU brick renderer: the GL renderer's ray caster as threaded numba code.

::

    renderer  CpuBrickRenderer(brick, meta, threads=None, block=4), warm_up()
    tables    palettes -> the kernels' per-frame tables; occupancy -> super-block boxes
    kernels   depth_bounds, render_rect (a frame's calls), pack_voxels
    ray       shade_ray: one ray's owned samples, shaded and composited
    layout    offsets into the kernels' flat parameter arrays
    simd      vector multiply-adds (LLVM intrinsics) for the palette blend
    cache_guard  numba's cache of the kernels dropped when their sources change

Importing this package imports numba; the kernels are compiled (or loaded from
numba's cache beside them) on first use, which :func:`warm_up` does when a
renderer is built. :func:`cluster.node.create_renderer` imports this package
only when the CPU backend is chosen. numba checks a cached kernel against
its own file only, so :mod:`cache_guard` first drops the package's cache when
any source the kernels compile from (inlined functions, frozen constants)
changed.
"""

from cluster.node.cpu import cache_guard

cache_guard.drop_stale()

from cluster.node.cpu.renderer import (  # noqa: E402  (after the cache check)
    CpuBrickRenderer,
    default_threads,
    max_threads,
    warm_up,
)

__all__ = ["CpuBrickRenderer", "default_threads", "max_threads", "warm_up"]

"""The CPU brick renderer: the GL renderer's ray caster as threaded numba code.

::

    renderer  CpuBrickRenderer(brick, meta, threads=None, block=4), warm_up()
    tables    palettes -> the kernels' per-frame tables; occupancy -> super-block boxes
    kernels   depth_bounds, render_rect (a frame's calls), pack_voxels
    ray       shade_ray: one ray's owned samples, shaded and composited
    layout    offsets into the kernels' flat parameter arrays
    simd      vector multiply-adds (LLVM intrinsics) for the palette blend

Importing this package imports numba; the kernels are compiled (or loaded from
numba's cache beside them) on first use, which :func:`warm_up` does when a
renderer is built. :func:`cluster.node.create_renderer` imports this package
only when the CPU backend is chosen.
"""

from cluster.node.cpu.renderer import CpuBrickRenderer, default_threads, max_threads, warm_up

__all__ = ["CpuBrickRenderer", "default_threads", "max_threads", "warm_up"]

"""The CPU brick renderer: the GL renderer's ray caster as threaded numba code.

::

    renderer  CpuBrickRenderer(brick, meta, threads=None, block=4), warm_up()
    tables    palettes -> the kernels' per-frame tables; occupancy -> super-block boxes
    kernels   depth_bounds, render_rect (a frame's calls), pack_voxels
    ray       shade_ray: one ray's owned samples, shaded and composited
    layout    offsets into the kernels' flat parameter arrays
    simd      vector multiply-adds (LLVM intrinsics) for the palette blend

Importing this package imports numba (and loads the compiled kernels);
:func:`cluster.node.create_renderer` imports it only when the CPU backend is chosen.
"""

from cluster.node.cpu.renderer import CpuBrickRenderer, default_threads, max_threads, warm_up

__all__ = ["CpuBrickRenderer", "default_threads", "max_threads", "warm_up"]

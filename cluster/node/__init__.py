"""The GL renderer of one brick: the only package that imports moderngl.

::

    create_context()  -- EGL, GL >= 4.3 (llvmpipe is the target)
    BrickRenderer(brick, meta, ctx)
        voxels -> RGBA8 3-D texture (once)       block min/max -> occupancy (per frame)
        palettes -> float table (per frame)      camera -> uniforms
        render(palettes, camera) -> SparseImage  (fragment-shader ray caster on the
                                                  global sample-plane lattice)

GLSL sources live in ``glsl/`` and are composed by :mod:`cluster.node.shaders`.

    create_renderer(brick, meta, backend="auto"|"gl"|"cpu", ctx=None)
        the GL renderer, or CpuBrickRenderer (cluster.node.cpu: the same caster
        as numba-compiled threaded code) where GL is a software rasteriser
"""

from cluster.node.backend import BACKENDS, choose_backend, create_renderer
from cluster.node.bounds import BrickBounds, screen_rect
from cluster.node.context import RendererError, create_context
from cluster.node.renderer import BrickRenderer

__all__ = [
    "BACKENDS",
    "BrickBounds",
    "BrickRenderer",
    "RendererError",
    "choose_backend",
    "create_context",
    "create_renderer",
    "screen_rect",
]

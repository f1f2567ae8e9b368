"""The GL renderer of one brick: the only package that imports moderngl.

::

    create_context()  -- EGL, GL >= 4.3 (llvmpipe is the target)
    BrickRenderer(brick, meta, ctx)
        voxels -> RGBA8 3-D texture (once)       block min/max -> occupancy (per frame)
        palettes -> float table (per frame)      camera -> uniforms
        render(palettes, camera) -> SparseImage  (fragment-shader ray caster on the
                                                  global sample-plane lattice)

GLSL sources live in ``glsl/`` and are composed by :mod:`cluster.node.shaders`.
"""

from cluster.node.context import RendererError, create_context
from cluster.node.renderer import BrickRenderer, screen_rect

__all__ = ["BrickRenderer", "RendererError", "create_context", "screen_rect"]

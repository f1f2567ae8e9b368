"""The GL brick renderer: the only package that imports moderngl.

::

    create_context()  -- EGL, GL >= 4.3 (llvmpipe is the target)
    BrickRenderer(brick, meta, ctx)
        voxels -> RGBA8 3-D texture (once)       block min/max -> occupancy (per frame)
               + float16 filtered textures (first interpolated frame)
        palettes -> float table (per frame)      camera -> uniforms
        render(palettes, camera) -> SparseImage  (fragment-shader ray caster on the
                                                  global sample-plane lattice)

GLSL sources live in ``glsl/`` and are composed by :mod:`cluster.node.gl.shaders`;
``packing`` lays palettes and voxels out as the textures take them.
"""

from cluster.node.gl.context import create_context, describe
from cluster.node.gl.renderer import BrickRenderer

__all__ = ["BrickRenderer", "create_context", "describe"]

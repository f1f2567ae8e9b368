"""One brick's renderers: ``gl/`` and ``cpu/`` over a shared ``core/``.

::

    create_renderer(brick, meta, backend="auto"|"gl"|"cpu", ctx=None)   (backend.py)
        |-- gl/   BrickRenderer(brick, meta, ctx): fragment-shader ray caster over EGL,
        |         create_context() (GL >= 4.3; llvmpipe is the target). The only
        |         package that imports moderngl.
        |-- cpu/  CpuBrickRenderer(brick, meta, threads): the same caster as numba-compiled
        |         threaded code, for nodes where GL is a software rasteriser
        '-- core/ what both decide alike: owned box, occupancy and empty-space
                  distances, walk box, screen rectangle, frame stats (BrickFrames)

    renderer.render(palettes, camera, seed=0) -> SparseImage   (either backend)

Both cast rays on the global sample-plane lattice (docs/contract.md#sampling),
so split renders composite to the whole. Importing this package loads moderngl
but not numba: ``cluster.node.cpu`` is imported when the CPU backend is chosen.
"""

from cluster.node.backend import BACKENDS, choose_backend, create_renderer
from cluster.node.core.errors import RendererError
from cluster.node.core.frames import BrickBounds, screen_rect
from cluster.node.gl import BrickRenderer, create_context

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

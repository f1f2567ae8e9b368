"""Independent renderers of the rendering model (docs/contract.md#rendering-model).

Owns :func:`render_brick` (``render.py``, numpy), used by tests to check both
brick renderers on small volumes and images::

    Brick texels --post-classify (palettes at 8 neighbours, trilinear)--> units
        --the two passes per set, P2_K over P1_K ... over P1_1--> sample
        --front to back over the global plane lattice--> SparseImage

and the exact float64 frame of the quality benchmark (``exact.py``: grids and
error-source switches in ``exact_grid.py``, unit classification in
``exact_classify.py``, the ray loop in numpy or compiled with numba in
``exact_kernel.py``, imported only when that loop runs), and the float64
frame of the continuous interpolated model that both classifications are
scored against (``continuous.py``, its numba loop in ``continuous_kernel.py``,
imported alike). They share only
:mod:`cluster.style` (palettes, camera, opacity correction) with the renderers.
"""

from cluster.reference.render import classify, render_brick, shade

__all__ = ["classify", "render_brick", "shade"]

"""Independent numpy renderer of the rendering model (docs/contract.md#rendering-model).

Owns :func:`render_brick`, used by tests to check the GL renderer on small
volumes and images::

    Brick texels --post-classify (palettes at 8 neighbours, trilinear)--> units
        --the two passes per set, P2_K over P1_K ... over P1_1--> sample
        --front to back over the global plane lattice--> SparseImage

It shares only :mod:`cluster.style` (palettes, camera) with the GL renderer.
"""

from cluster.reference.render import classify, render_brick, shade

__all__ = ["classify", "render_brick", "shade"]

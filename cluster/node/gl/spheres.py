"""The GL renderer's lit spheres (docs/contract.md#lit-sphere): one float texture, uniforms.

In the interpolated classification a set with a lit sphere reads its tone
from its table (``glsl/sphere.glsl``, compiled in with ``SPHERES``): the
tables stacked as ``K * SIZE`` rows of ``SIZE`` RGBA float texels (row 0 of
set k at row ``k * SIZE``), fetched texel by texel and blended in the shader.
The corners classification needs none of this: its tone palette already
holds the sphere per direction.
"""

from __future__ import annotations

from typing import Any

import moderngl
import numpy as np

from cluster.node.gl import textures
from cluster.style.palettes import Palettes
from cluster.style.spheres import SIZE

#: The texture unit of ``u_sphere``.
UNIT = 5


def wanted(pal: Palettes) -> bool:
    """Whether the frame's program needs the lookup (interpolated, some set with a sphere)."""
    return bool(pal.interpolated) and bool(np.any(pal.sphere_on))


def rows(pal: Palettes) -> np.ndarray:
    """The texture's texels, ``(K * SIZE, SIZE, 4)`` float32."""
    tables = np.asarray(pal.sphere, np.float32)
    out = np.zeros((tables.shape[0] * SIZE, SIZE, 4), np.float32)
    out[..., :3] = tables.reshape(-1, SIZE, 3)
    return out


def uniforms(pal: Palettes) -> dict[str, Any]:
    return {
        "u_sphere_on": np.ascontiguousarray(pal.sphere_on, np.float32),
        "u_sphere_axes": np.ascontiguousarray(pal.sphere_axes, np.float32).reshape(2, 3),
    }


class SphereTexture:
    """The per-frame sphere texture of one renderer (kept while its size holds)."""

    def __init__(self, ctx: moderngl.Context) -> None:
        self.ctx = ctx
        self.tex: moderngl.Texture | None = None

    def upload(self, pal: Palettes) -> int:
        """Write the frame's tables and bind them to :data:`UNIT`; returns bytes sent."""
        data = rows(pal)
        size = (SIZE, data.shape[0])
        self.tex = textures.sized(self.ctx, self.tex, size)
        self.tex.write(data.tobytes())
        self.tex.use(UNIT)
        return int(data.nbytes)

    def release(self) -> None:
        if self.tex is not None:
            self.tex.release()
            self.tex = None

"""The GL renderer's 2-D transfer functions (docs/contract.md#2-d-transfer-functions).

With ``TF2D`` compiled in, every set reads its TF from one float texture of
256 columns (the scalar index) and ``K * TF2D_ROWS`` rows (set ``k``'s
magnitude row ``j`` at row ``k * TF2D_ROWS + j``): ``Palettes.tf2d`` as it is.
The corners classification fetches each corner's (index, magnitude row),
the interpolated one blends the four entries around the blended index and
magnitude (``glsl/shade_set.glsl``, ``glsl/units_interpolated.glsl``). The
palette table's TF rows keep ``Palettes.tf`` (each entry's maximum over the
rows), so the shader's skipping reads what it always did.
"""

from __future__ import annotations

import moderngl
import numpy as np

from cluster.node.gl import textures
from cluster.style.palettes import Palettes
from cluster.style.transfer2d import MAG_ENTRIES

#: The texture unit of ``u_tf2d``.
UNIT = 6
ROWS = MAG_ENTRIES


def wanted(pal: Palettes) -> bool:
    """Whether the frame's program reads the 2-D table."""
    return pal.tf2d is not None


def texels(pal: Palettes) -> np.ndarray:
    """The texture's texels, ``(K * ROWS, 256, 4)`` float32 (row-major: GL's rows)."""
    table = np.asarray(pal.tf2d, np.float32)  # (K, 256, ROWS, 4)
    return np.ascontiguousarray(table.transpose(0, 2, 1, 3).reshape(-1, 256, 4))


class Tf2dTexture:
    """The 2-D TF texture of one renderer, written again only when the table changes."""

    def __init__(self, ctx: moderngl.Context) -> None:
        self.ctx = ctx
        self.tex: moderngl.Texture | None = None
        self._table: object = None

    def upload(self, pal: Palettes) -> int:
        """Bind the frame's table to :data:`UNIT` (writing it if new); returns bytes sent."""
        sent = 0
        if self.tex is None or pal.tf2d is not self._table:
            data = texels(pal)
            size = (256, data.shape[0])
            self.tex = textures.sized(self.ctx, self.tex, size)
            self.tex.write(data.tobytes())
            self._table = pal.tf2d  # (the palettes' tables are cached and read-only)
            sent = int(data.nbytes)
        self.tex.use(UNIT)
        return sent

    def release(self) -> None:
        if self.tex is not None:
            self.tex.release()
            self.tex = None
        self._table = None

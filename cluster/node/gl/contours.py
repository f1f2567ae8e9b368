"""The GL renderer's curvature contours (docs/contract.md#curvature-contours).

With ``CONTOURS`` compiled in (``glsl/contours.glsl``) the shader reads the
brick's curvature texels from an RGB8 3-D texture (kappa1, kappa2 and e1
bytes; uploaded on the first frame that draws contours) and a 256 x 2 float
table per frame: a byte's curvature over ``dref`` and ``N_j . V`` of the
codebook (the same table as the CPU kernels': cluster.node.cpu.contours).
"""

from __future__ import annotations

from typing import Any

import moderngl
import numpy as np

from cluster.node.cpu.contours import MISSING, contour_table
from cluster.node.gl import textures
from cluster.style.palettes import Palettes

#: Texture units of ``u_curv`` and ``u_ctab``.
UNIT_CURV, UNIT_TABLE = 7, 8
DEFINES = {"CONTOURS": "1"}


def wanted(pal: Palettes) -> bool:
    """Whether the frame draws some set's silhouette as curvature contours."""
    return bool(np.any(np.asarray(pal.sil_thickness) > 0))


def uniforms(pal: Palettes) -> dict[str, Any]:
    """The frame's contour uniforms."""
    k = int(np.shape(pal.tf)[0])
    params = np.zeros((k, 3), np.float32)
    params[:, 0] = np.asarray(pal.sil_thickness, np.float32)
    params[:, 1:] = np.asarray(pal.sil_params, np.float32)[:, 1:]
    return {
        "u_curv": UNIT_CURV,
        "u_ctab": UNIT_TABLE,
        "u_pix": tuple(float(x) for x in pal.pixel_world),
        "u_contour": params,
    }


class ContourTextures:
    """One renderer's curvature texture (made on first use) and per-frame table."""

    def __init__(self, ctx: moderngl.Context) -> None:
        self.ctx = ctx
        self.curv: moderngl.Texture3D | None = None
        self.table: moderngl.Texture | None = None
        self._texels: np.ndarray | None = None

    def keep(self, brick: Any) -> None:
        """Hold the brick's curvature texels for a later frame (None: prepared without)."""
        curv = getattr(brick, "curvature", None)
        self._texels = None if curv is None else np.ascontiguousarray(curv, np.uint8)
        if self.curv is not None:  # (a new step: the texture written again when drawn)
            self.curv.release()
            self.curv = None

    def upload(self, pal: Palettes) -> int:
        """Bind both textures (the curvature texture written once); returns bytes sent."""
        sent = 0
        if self.curv is None:
            if self._texels is None:
                raise ValueError(MISSING)
            nz, ny, nx = self._texels.shape[:3]
            data = self._texels.tobytes()
            self.curv = self.ctx.texture3d((nx, ny, nz), 3, data, alignment=1, dtype="f1")
            self.curv.filter = (moderngl.NEAREST, moderngl.NEAREST)
            sent += len(data)
        table = contour_table(pal)[:512].reshape(2, 256)
        self.table = textures.sized(self.ctx, self.table, (256, 2), 1)
        self.table.write(np.ascontiguousarray(table, np.float32).tobytes())
        self.curv.use(UNIT_CURV)
        self.table.use(UNIT_TABLE)
        return sent + int(table.nbytes)

    def objects(self) -> list[Any]:
        """The GL objects to release."""
        return [self.curv, self.table]

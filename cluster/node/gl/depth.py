"""The GL renderer's depth (cluster.style.halo): a second colour attachment, read back.

The shader always writes ``frag_depth`` (location 1): ``dot(p, forward)`` of
the ray's first sample whose own opacity is above ``u_hit_alpha``, ``3e38``
where none is. Only a frame with depth renders into a framebuffer that has
that attachment (an R32F texture beside the RGBA one); otherwise the output
goes nowhere and costs nothing but the shader's compare per sample.
"""

from __future__ import annotations

import moderngl
import numpy as np

#: The shader's "no hit" (finite: the kernel never writes an infinity).
NO_HIT = 1e38


class DepthTarget:
    """A framebuffer with an RGBA attachment and (``with_depth``) the depth one, kept
    while its size holds."""

    def __init__(self, ctx: moderngl.Context, with_depth: bool = True) -> None:
        self.ctx = ctx
        self.has_depth = with_depth
        self.fbo: moderngl.Framebuffer | None = None
        self.color: moderngl.Texture | None = None
        self.depth: moderngl.Texture | None = None
        self.size = (0, 0)

    def fbo_for(self, w: int, h: int) -> moderngl.Framebuffer:
        if self.fbo is None or self.size[0] < w or self.size[1] < h:
            self.release()
            size = (max(w, self.size[0]), max(h, self.size[1]))
            self.color = self.ctx.texture(size, 4, dtype="f4")
            self.depth = self.ctx.texture(size, 1, dtype="f4") if self.has_depth else None
            attachments = [self.color] if self.depth is None else [self.color, self.depth]
            self.fbo = self.ctx.framebuffer(color_attachments=attachments)
            self.size = size
        return self.fbo

    def with_depth(self, rgba: np.ndarray, w: int, h: int) -> np.ndarray:
        """``(h, w, 5)``: the frame's ``rgba`` (row 0 on top) and its depth (``inf``: none)."""
        assert self.fbo is not None
        raw = self.fbo.read(viewport=(0, 0, w, h), components=1, dtype="f4", attachment=1)
        depth = np.frombuffer(raw, np.float32).reshape(h, w)[::-1]
        out = np.empty((h, w, 5), np.float32)
        out[..., :4] = rgba
        out[..., 4] = np.where(depth >= NO_HIT, np.float32(np.inf), depth)
        return out

    def release(self) -> None:
        for obj in (self.fbo, self.color, self.depth):
            if obj is not None:
                obj.release()
        self.fbo = self.color = self.depth = None

"""The GL renderer's small float lookup textures: nearest-filtered, kept while their size holds."""

from __future__ import annotations

import moderngl


def sized(
    ctx: moderngl.Context,
    tex: moderngl.Texture | None,
    size: tuple[int, int],
    components: int = 4,
) -> moderngl.Texture:
    """``tex`` if it has ``size``, else a new nearest-filtered float texture (``tex`` released)."""
    if tex is not None and tex.size == size:
        return tex
    if tex is not None:
        tex.release()
    out = ctx.texture(size, components, dtype="f4")
    out.filter = (moderngl.NEAREST, moderngl.NEAREST)
    return out

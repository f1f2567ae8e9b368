"""One brick's renderers at every level of its pyramid (``serve --draft-levels``).

::

    brick (+ brick.levels, read with PreparedFile.brick(i, levels=True))
        --create_renderer per level (level k under cluster.volume.pyramid.level_meta)-->
    LevelRenderer.choose(quality): a draft? (a still, a refinement pass: level 0)
    LevelRenderer.render(palettes, camera, seed)
        --draft_level(palettes.ds, pixel_footprint(camera), level-0 texel)--> k
        -> level k's SparseImage

Every level's renderer samples the same world positions with the same
palettes (level 0's tables and world): only the texels differ. The GL
renderers of one brick share the context of level 0's.
"""

from __future__ import annotations

import math
from typing import Any

from cluster.node.backend import create_renderer
from cluster.protocol.quality import DRAFT
from cluster.volume.pyramid import draft_level, level_brick, level_meta, texel_size


def pixel_footprint(camera: Any) -> float:
    """World size of one pixel of the camera's ray grid at its centre (the view's target)."""
    if camera.projection == "perspective":
        distance = math.dist(tuple(camera.center), tuple(camera.eye))
        height = 2.0 * distance * math.tan(math.radians(float(camera.fov_y)) / 2.0)
    else:
        height = float(camera.ortho_height)
    return height / max(1, int(camera.height))


class LevelRenderer:
    """Renderers of levels 0..N of one brick, drawing each frame at the level chosen for it."""

    def __init__(self, brick: Any, meta: Any, backend: str = "auto", ctx: Any = None) -> None:
        self.renderers: list[Any] = []
        self.level = 0  # of the last frame
        self.draft = False
        self.texel = texel_size(meta)
        try:
            for k in range(len(brick.levels) + 1):
                r = create_renderer(level_brick(brick, k), level_meta(meta, k), backend, ctx)
                ctx = ctx if ctx is not None else getattr(r, "ctx", None)
                self.renderers.append(r)
        except BaseException:
            self.release()
            raise

    @property
    def ctx(self) -> Any:
        return getattr(self.renderers[0], "ctx", None) if self.renderers else None

    @property
    def stats(self) -> dict[str, Any]:
        stats: dict[str, Any] = self.renderers[self.level].stats
        return stats

    @property
    def levels(self) -> int:
        """Coarser levels held beside level 0."""
        return len(self.renderers) - 1

    def choose(self, quality: Any) -> None:
        """The next frames are at ``quality``: a draft's level follows its sampling, a
        still and every refinement pass are level 0's (docs/contract.md#sampling)."""
        self.draft = quality.kind == DRAFT

    def level_of(self, palettes: Any, camera: Any) -> int:
        """The level a frame of these palettes and camera samples (at the chosen quality)."""
        if not self.draft:
            return 0
        return draft_level(float(palettes.ds), pixel_footprint(camera), self.texel, self.levels)

    def render(self, palettes: Any, camera: Any, seed: int = 0) -> Any:
        self.level = self.level_of(palettes, camera)
        return self.renderers[self.level].render(palettes, camera, seed=seed)

    def release(self) -> None:
        for r in reversed(self.renderers):  # level 0's last: it may own the context
            r.release()
        self.renderers.clear()

    def __enter__(self) -> LevelRenderer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()


def renderer_for(brick: Any, meta: Any, backend: str, ctx: Any) -> Any:
    """The renderer of one brick: a :class:`LevelRenderer` when it carries coarser levels,
    else the backend's brick renderer."""
    if brick.levels:
        return LevelRenderer(brick, meta, backend, ctx)
    return create_renderer(brick, meta, backend, ctx)


def choose_level(renderer: Any, quality: Any) -> None:
    """:meth:`LevelRenderer.choose` on ``renderer``, or on each of a brick set's renderers
    (anything else: level 0 only, nothing to choose)."""
    inner = getattr(renderer, "renderers", None)
    targets = inner.values() if isinstance(inner, dict) else [renderer]
    for r in targets:
        if isinstance(r, LevelRenderer):
            r.choose(quality)

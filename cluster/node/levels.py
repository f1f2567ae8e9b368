"""One brick's renderers at every level of its pyramid (``serve --draft-levels``).

::

    brick (+ brick.levels, read with PreparedFile.brick(i, levels=True))
        --create_renderer per level (level k under cluster.volume.pyramid.level_meta)-->
    LevelRenderer.choose(quality) --draft_level(ratio, spacing)--> k (a still, a pass: 0)
    LevelRenderer.render(palettes, camera, seed) -> level k's SparseImage

Every level's renderer samples the same world positions with the same
palettes (level 0's tables and world): only the texels differ. The GL
renderers of one brick share the context of level 0's.
"""

from __future__ import annotations

from typing import Any

from cluster.node.backend import create_renderer
from cluster.protocol.quality import DRAFT
from cluster.volume.pyramid import draft_level, level_brick, level_meta


class LevelRenderer:
    """Renderers of levels 0..N of one brick, drawing each frame at the level chosen for it."""

    def __init__(self, brick: Any, meta: Any, backend: str = "auto", ctx: Any = None) -> None:
        self.renderers: list[Any] = []
        self.level = 0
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

    def choose(self, quality: Any) -> int:
        """The level of the next frames at ``quality`` (docs/contract.md#sampling)."""
        draft = quality.kind == DRAFT
        level = draft_level(float(quality.ratio), float(quality.spacing), self.levels)
        self.level = level if draft else 0
        return self.level

    def render(self, palettes: Any, camera: Any, seed: int = 0) -> Any:
        return self.renderers[self.level].render(palettes, camera, seed=seed)

    def release(self) -> None:
        for r in reversed(self.renderers):  # level 0's last: it may own the context
            r.release()
        self.renderers.clear()

    def __enter__(self) -> LevelRenderer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()


def choose_level(renderer: Any, quality: Any) -> None:
    """:meth:`LevelRenderer.choose` on ``renderer``, or on each of a brick set's renderers
    (anything else: level 0 only, nothing to choose)."""
    inner = getattr(renderer, "renderers", None)
    targets = inner.values() if isinstance(inner, dict) else [renderer]
    for r in targets:
        if isinstance(r, LevelRenderer):
            r.choose(quality)

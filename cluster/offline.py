"""The offline render pipeline: every brick of a prepared file, rendered in turn and composited.

::

    prepared .h5 --open_prepared--> bricks --cluster.node.create_renderer--> one renderer each
    style + view + quality --frame_inputs--> palettes, camera
        --each renderer--> SparseImage per brick --composite_serial (visibility order)-->
        one pass --Refinement (style.passes jittered passes)--> the still

A prepared time series renders one step at a time (``time=t``,
:meth:`OfflineRenderer.set_time`): the bricks of that step under the
series' shared meta.

The path of ``npr-cluster render``, the gallery, the quality and refinement
benchmarks and the tests that compare a served frame with an offline one. GL
renderers share one context (node, compositing and style together: a
pipeline, so it lives above them).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from cluster import node
from cluster.compositing import composite_serial, visibility_order
from cluster.node.levels import choose_level, renderer_for
from cluster.style.halo import frame_with_halo
from cluster.style.refinement import Refinement
from cluster.style.sampling import frame_inputs
from cluster.volume import open_prepared, open_prepared_series


class OfflineRenderer:
    """All bricks of one prepared file, rendered in turn.

    ``backend`` picks the brick renderer (:func:`cluster.node.create_renderer`);
    GL renderers share one context (``ctx``, or one made here). ``time``: the
    step of a prepared series to render (``prepared_path`` names a series file).
    ``draft_levels``: drafts sample the file's coarser levels where it has them
    (cluster.node.levels; stills and refinement passes: level 0).
    """

    def __init__(
        self,
        prepared_path: str | Path,
        ctx: Any = None,
        backend: str = "auto",
        time: int | None = None,
        draft_levels: bool = False,
    ) -> None:
        self._own_ctx = ctx is None
        self.draft_levels = draft_levels
        self.ctx = ctx
        self.path, self.backend = prepared_path, backend
        self.time: int | None = None
        if ctx is None and backend != "cpu":
            try:
                # (looked up on the package at call time, so a test can stand in for GL)
                self.ctx = node.create_context()
            except node.RendererError:
                if backend == "gl":
                    raise
        self.renderers: list[Any] = []
        try:
            if time is not None:
                self.set_time(time)
            else:
                with open_prepared(prepared_path) as pf:
                    self.meta = pf.meta
                    levels = draft_levels and pf.meta.pyramid > 0
                    self.renderers = self._create(pf.meta, lambda k: pf.brick(k, levels))
        except Exception:
            self.release()
            raise

    def set_time(self, t: int) -> None:
        """Render step ``t`` of the series from now on (its bricks replace the held ones)."""
        with open_prepared_series(self.path) as ps:
            t = ps.check_step(t)
            fresh = self._create(ps.meta, lambda k: ps.brick(k, t))
            meta = ps.meta
        for r in self.renderers:
            r.release()
        self.renderers, self.meta, self.time = fresh, meta, t

    def _create(self, meta: Any, brick: Callable[[int], Any]) -> list[Any]:
        """One renderer per brick ``brick(k)`` of ``meta`` (none left held on failure)."""
        made: list[Any] = []
        try:
            for k in range(meta.workers):
                made.append(renderer_for(brick(k), meta, self.backend, self.ctx))
        except Exception:
            for r in made:
                r.release()
            raise
        return made

    def render_pass(self, style: Any, view: Any, quality: Any) -> tuple[np.ndarray, Any]:
        """One pass at ``quality``: composited premultiplied RGBA and the frame's palettes.

        The image is ``(H, W, 4)`` float32 at the frame's grid (reduced for a draft),
        with the style's halo (:func:`cluster.style.halo.frame_with_halo`) when on.
        """
        pal, cam = frame_inputs(style, view, self.meta, quality)
        for r in self.renderers:
            choose_level(r, quality)
        images = [r.render(pal, cam, seed=quality.seed) for r in self.renderers]
        order = visibility_order(self.meta.tree, cam)
        frame = composite_serial(images, order)
        image = frame.to_full()
        return frame_with_halo(image, frame.depth_full(), style, pal.radius, view.width), pal

    def render(self, style: Any, view: Any) -> tuple[np.ndarray, Any]:
        """The refined still (mean of ``style.passes`` jittered passes) and its palettes.

        The same :class:`~cluster.style.refinement.Refinement` the service's host
        uses, so an offline still equals the served final still.
        """
        refinement = Refinement(style.passes)
        while not refinement.done:
            image, pal = self.render_pass(style, view, refinement.next_quality())
            mean = refinement.add(image)
        return mean, pal

    def release(self) -> None:
        for r in self.renderers:
            r.release()
        self.renderers.clear()
        if self._own_ctx and self.ctx is not None:
            self.ctx.release()
            self.ctx = None

    def __enter__(self) -> OfflineRenderer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()

"""A worker's bricks: one, or the leaves of one subtree composited locally.

A prepared file of ``B`` bricks serves on any ``P <= B`` workers
(docs/compositing.md#bricks-per-worker): :func:`cluster.compositing.assign_bricks`
gives each worker the bricks of one whole k-d subtree. With one brick the
worker's renderer is the brick renderer itself; with several it is a
:class:`BrickSet`, which renders each brick (GL renderers share one context),
composites them front to back in the subtree's visibility order and hands
the loop one :class:`~cluster.compositing.SparseImage`, as one brick would.
The workers then composite among themselves in the order of the assignment's
worker tree.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from cluster import node
from cluster.compositing import SparseImage, assign_bricks, composite_serial, visibility_order
from cluster.errors import UserError
from cluster.node.levels import renderer_for
from cluster.service.steps import StepWindow, slow_steps
from cluster.volume import is_prepared_series, open_prepared, open_prepared_series

#: Per-frame renderer statistics a BrickSet sums over its bricks.
SUMMED_STATS = ("last_readback_s", "last_frame_bytes")


class BrickSet:
    """Several bricks' renderers behaving as one: ``render``, ``stats``, release.

    ``subtree`` is the k-d subtree holding exactly these bricks (their local
    visibility order); ``ctx`` a GL context the renderers share, released
    with them.
    """

    def __init__(self, renderers: Mapping[int, Any], subtree: Mapping[str, Any], ctx: Any) -> None:
        self.renderers = dict(renderers)
        self.subtree = subtree
        self.ctx = ctx
        self.stats: dict[str, Any] = dict.fromkeys(SUMMED_STATS, 0.0)

    def render(self, palettes: Any, camera: Any, seed: int = 0) -> SparseImage:
        images = {k: r.render(palettes, camera, seed=seed) for k, r in self.renderers.items()}
        for key in SUMMED_STATS:
            self.stats[key] = float(sum(r.stats.get(key, 0.0) for r in self.renderers.values()))
        return composite_serial(images, visibility_order(self.subtree, camera))

    def release(self) -> None:
        for r in self.renderers.values():
            r.release()
        self.renderers.clear()
        if self.ctx is not None:
            self.ctx.release()
            self.ctx = None

    def __enter__(self) -> BrickSet:
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()


def load_bricks(
    path: str, worker: int, workers: int, prefetch: int, levels: bool = False
) -> tuple[Any, dict[int, Any], Mapping[str, Any], Mapping[str, Any], StepWindow | None]:
    """``(meta, {brick: Brick}, subtree, worker tree, window)`` of worker ``worker`` (0-based).

    ``levels``: each brick with the coarser levels of the file's pyramid, if it has one.

    A time series holds one brick per worker (its window, step 0 loaded); a
    3-D file of ``B >= workers`` bricks gives this worker its subtree's
    bricks. A damaged file raises a UserError naming file and brick; a file of
    fewer bricks than workers, or a series of more, a UserError naming both.
    """
    if is_prepared_series(path):
        with open_prepared_series(path) as series:
            have = series.meta.workers
        if have != workers:
            raise UserError(
                f"prepared series {path} has {have} bricks but {workers} workers are "
                "running: a time series is served with one brick per worker"
            )
        window = StepWindow(path, worker, prefetch, slow_steps())
        meta = window.meta
        return meta, {worker: window.get(0)}, meta.tree, meta.tree, window
    with open_prepared(path) as prepared:
        meta = prepared.meta
        if meta.workers < workers:
            raise UserError(
                f"prepared file {path} has {meta.workers} bricks, fewer than the "
                f"{workers} workers running"
            )
        plan = assign_bricks(meta.tree, workers)
        bricks = {k: prepared.brick(k, levels) for k in plan.bricks[worker]}
    return meta, bricks, plan.subtrees[worker], plan.tree, None


def create_renderers(
    bricks: Mapping[int, Any], subtree: Mapping[str, Any], meta: Any, backend: str
) -> Any:
    """The brick renderer of one brick, or a :class:`BrickSet` of several (a brick read
    with its levels: a :class:`~cluster.node.levels.LevelRenderer`)."""
    if len(bricks) == 1:
        return renderer_for(next(iter(bricks.values())), meta, backend, None)
    ctx = None
    if backend != "cpu":
        try:
            ctx = node.create_context()
        except node.RendererError:
            if backend == "gl":
                raise
    made: dict[int, Any] = {}
    try:
        for k, brick in bricks.items():
            made[k] = renderer_for(brick, meta, backend, ctx)
    except BaseException:
        for r in made.values():
            r.release()
        if ctx is not None:
            ctx.release()
        raise
    if ctx is not None and not any(getattr(r, "ctx", None) is ctx for r in made.values()):
        ctx.release()  # "auto" chose the CPU renderer: the context is not used
        ctx = None
    return BrickSet(made, subtree, ctx)

"""Front-to-back order of the k-d bricks for one camera.

Every internal node of the tree is an axis-aligned plane; whatever lies on
the side the camera sees first occludes the other side and never the
reverse, so an in-order walk that visits the near child first gives a valid
visibility order for every pixel at once.

With more bricks than workers, :func:`assign_bricks` gives each worker one
whole subtree: its bricks are a box, so they are consecutive in that order
for every view, composite among themselves first, and the workers' own
order is the walk of the tree cut off at those subtrees.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike


class CameraLike(Protocol):
    """What the order needs from :class:`cluster.style.camera.Camera`."""

    @property
    def eye(self) -> ArrayLike: ...
    @property
    def forward(self) -> ArrayLike: ...
    @property
    def projection(self) -> str: ...


def _lower_side_first(node: Mapping[str, Any], camera: CameraLike, projection: str) -> bool:
    axis = node["axis"]
    if axis not in (0, 1, 2):
        raise ValueError(f"k-d node axis must be 0, 1 or 2 (x/y/z), got {axis!r}")
    if projection == "orthographic":
        # Looking toward +axis: the lower-coordinate side is met first.
        return float(np.asarray(camera.forward)[axis]) >= 0.0
    # Perspective: the side holding the eye is in front. An eye on the plane
    # sees each side along rays that never cross it, so either order works.
    return float(np.asarray(camera.eye)[axis]) <= float(node["pos"])


def visibility_order(tree: Mapping[str, Any], camera: CameraLike) -> list[int]:
    """Brick indices front to back.

    ``tree`` is the prepared file's k-d tree: ``{"axis", "pos", "left",
    "right"}`` nodes ("left" = lower coordinates, axis 0/1/2 = world x/y/z)
    and ``{"brick": i}`` leaves. ``camera`` needs ``eye``, ``forward`` and
    ``projection`` (``"orthographic"`` or ``"perspective"``).
    """
    projection = str(camera.projection)
    if projection not in ("orthographic", "perspective"):
        raise ValueError(
            f"camera.projection must be 'orthographic' or 'perspective', got {projection!r}"
        )
    order: list[int] = []
    # Explicit stack: the tree is shallow, but this keeps deep trees safe too.
    stack: list[Mapping[str, Any]] = [tree]
    while stack:
        node = stack.pop()
        if not isinstance(node, Mapping):
            raise ValueError(f"k-d tree node must be a dict, got {type(node).__name__}")
        if "brick" in node:
            order.append(int(node["brick"]))
            continue
        missing = [k for k in ("axis", "pos", "left", "right") if k not in node]
        if missing:
            raise ValueError(f"k-d tree node {dict(node)!r} lacks {', '.join(missing)}")
        if _lower_side_first(node, camera, projection):
            stack.extend((node["right"], node["left"]))
        else:
            stack.extend((node["left"], node["right"]))
    if len(set(order)) != len(order):
        raise ValueError(f"k-d tree names a brick more than once: {sorted(order)}")
    return order


@dataclass(frozen=True)
class Assignment:
    """Which bricks each worker holds, and the tree that orders the workers.

    ``bricks[w]``: worker ``w``'s bricks (the leaves of one subtree, lower
    side first); ``subtrees[w]``: that subtree (its own k-d tree, for the
    worker's local :func:`visibility_order`); ``tree``: the prepared tree cut
    off at those subtrees, whose leaves ``{"brick": w}`` name workers, so
    ``visibility_order(tree, camera)`` orders the workers front to back.
    """

    bricks: list[list[int]]
    subtrees: list[Mapping[str, Any]]
    tree: Mapping[str, Any]


def leaves(tree: Mapping[str, Any]) -> list[int]:
    """The brick numbers of a k-d tree's leaves, lower side first."""
    if "brick" in tree:
        return [int(tree["brick"])]
    return leaves(tree["left"]) + leaves(tree["right"])


def _left_share(workers: int, left: int, right: int) -> int:
    """Workers for the lower side: proportional to its leaves, at least one per side
    and never more workers than leaves on either side (``workers <= left + right``)."""
    share = int(np.floor(workers * left / (left + right) + 0.5))
    return min(max(share, 1, workers - right), workers - 1, left)


def assign_bricks(tree: Mapping[str, Any], workers: int) -> Assignment:
    """Give each of ``workers`` workers the leaves of one whole subtree of ``tree``.

    Top-down: a node held by ``p > 1`` workers gives its lower side
    ``round(p * leaves_left / leaves)`` of them (clamped so each side gets at
    least one worker and no more workers than leaves) and its upper side the
    rest; a node held by one worker is that worker's subtree. Workers are
    numbered in the tree's depth-first order, lower side first, so with one
    brick per worker worker ``w`` holds brick ``w`` and ``tree`` is the
    prepared tree itself. A subtree is a box, so its bricks are contiguous in
    the visibility order of every view. ValueError when the tree has fewer
    leaves than workers.
    """
    total = len(leaves(tree))
    if not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
    if workers > total:
        raise ValueError(f"{workers} workers but the k-d tree has only {total} bricks")
    bricks: list[list[int]] = []
    subtrees: list[Mapping[str, Any]] = []

    def cut(node: Mapping[str, Any], p: int) -> dict[str, Any]:
        if p == 1:
            bricks.append(leaves(node))
            subtrees.append(node)
            return {"brick": len(bricks) - 1}
        left_p = _left_share(p, len(leaves(node["left"])), len(leaves(node["right"])))
        left = cut(node["left"], left_p)
        right = cut(node["right"], p - left_p)
        return {"axis": node["axis"], "pos": node["pos"], "left": left, "right": right}

    return Assignment(bricks, subtrees, cut(tree, workers))

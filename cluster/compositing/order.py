"""Front-to-back order of the k-d bricks for one camera.

Every internal node of the tree is an axis-aligned plane; whatever lies on
the side the camera sees first occludes the other side and never the
reverse, so an in-order walk that visits the near child first gives a valid
visibility order for every pixel at once.
"""

from __future__ import annotations

from collections.abc import Mapping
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

"""Serial compositing: the offline render and the reference for the strategies."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from cluster.compositing.sparse import SparseImage, over


def composite_serial(
    images_by_brick: Mapping[int, SparseImage] | Sequence[SparseImage], order: Sequence[int]
) -> SparseImage:
    """``images[order[0]] over images[order[1]] over ...`` (front to back).

    ``images_by_brick`` is a dict or a list indexed by brick number; ``order``
    is :func:`~cluster.compositing.order.visibility_order`'s list.
    """
    if len(order) == 0:
        raise ValueError("composite_serial: the visibility order is empty")
    images = []
    for brick in order:
        try:
            images.append(images_by_brick[brick])
        except (KeyError, IndexError):
            raise ValueError(f"composite_serial: no image for brick {brick}") from None
    result = images[0]
    for image in images[1:]:
        result = over(result, image)
    return result

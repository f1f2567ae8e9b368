"""What a rank holds after compositing, and the per-frame statistics."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from cluster.compositing.sparse import EMPTY_RECT, Rect, SparseImage


@dataclass(frozen=True)
class Piece:
    """The final composite of ``region`` (this rank's share of the frame).

    ``image.rect`` lies inside ``region``; both may be empty (every non-root
    rank of the gather strategy, tiles of frames with fewer pixels than ranks).
    """

    region: Rect
    image: SparseImage

    @classmethod
    def nothing(cls, full_shape: tuple[int, int]) -> Piece:
        return cls(EMPTY_RECT, SparseImage.empty(full_shape))

    @property
    def full_shape(self) -> tuple[int, int]:
        return self.image.full_shape


def new_stats(stats: dict[str, Any] | None) -> dict[str, Any]:
    """Reset the compose fields of ``stats`` (or make a new dict)."""
    if stats is None:
        stats = {}
    stats["bytes_sent"] = 0
    stats["messages_sent"] = 0
    stats["rounds"] = []
    stats["compose_s"] = 0.0
    return stats

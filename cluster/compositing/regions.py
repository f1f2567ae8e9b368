"""Splitting the frame into the regions that ranks own while compositing."""

from __future__ import annotations

from cluster.compositing.sparse import Rect


def split_rect(rect: Rect, parts: int) -> list[Rect]:
    """Cut ``rect`` into ``parts`` tiles of near-equal area.

    The cut runs across the longer side, at a position proportional to
    ``parts // 2`` : ``parts - parts // 2``, recursively, so tiles stay close
    to square (good for the bounding rectangles of sparse images) and any
    count works. Tiles may be empty when the rect has fewer pixels than parts.
    The first tile is the lower-coordinate (left or top) one.
    """
    if parts < 1:
        raise ValueError(f"split_rect: parts must be >= 1, got {parts}")
    if parts == 1:
        return [rect]
    x0, y0, w, h = rect
    lo = parts // 2
    if w >= h:
        cut = (w * lo + parts // 2) // parts
        a: Rect = (x0, y0, cut, h)
        b: Rect = (x0 + cut, y0, w - cut, h)
    else:
        cut = (h * lo + parts // 2) // parts
        a = (x0, y0, w, cut)
        b = (x0, y0 + cut, w, h - cut)
    return split_rect(a, lo) + split_rect(b, parts - lo)

"""Sparse premultiplied images: a rectangle of pixels inside a full frame.

A :class:`SparseImage` is the part of a ``(H, W)`` frame that may hold
non-zero pixels; everything outside ``rect`` is transparent black
(premultiplied ``(0, 0, 0, 0)``). Rectangles are ``(x0, y0, w, h)`` in pixels,
x to the right, y down (row 0 = top). The empty rectangle is always written
``(0, 0, 0, 0)``.

A frame with depth (docs/compositing.md#depth) also carries ``depth``, one
float32 per pixel of ``rect`` (``inf``: no hit; outside ``rect`` every pixel
is ``inf``); ``over`` keeps the nearer of the two (``min``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

Rect = tuple[int, int, int, int]
EMPTY_RECT: Rect = (0, 0, 0, 0)


def rect_is_empty(rect: Rect) -> bool:
    return rect[2] <= 0 or rect[3] <= 0


def rect_intersection(a: Rect, b: Rect) -> Rect:
    """Largest rectangle inside both (EMPTY_RECT when they do not overlap)."""
    x0 = max(a[0], b[0])
    y0 = max(a[1], b[1])
    x1 = min(a[0] + a[2], b[0] + b[2])
    y1 = min(a[1] + a[3], b[1] + b[3])
    if x1 <= x0 or y1 <= y0:
        return EMPTY_RECT
    return (x0, y0, x1 - x0, y1 - y0)


def rect_union(a: Rect, b: Rect) -> Rect:
    """Smallest rectangle holding both (an empty one contributes nothing)."""
    if rect_is_empty(a):
        return b if not rect_is_empty(b) else EMPTY_RECT
    if rect_is_empty(b):
        return a
    x0 = min(a[0], b[0])
    y0 = min(a[1], b[1])
    x1 = max(a[0] + a[2], b[0] + b[2])
    y1 = max(a[1] + a[3], b[1] + b[3])
    return (x0, y0, x1 - x0, y1 - y0)


def _check_shape(full_shape: tuple[int, int]) -> tuple[int, int]:
    if len(full_shape) != 2:
        raise ValueError(f"full_shape must be (height, width), got {full_shape!r}")
    h, w = (int(v) for v in full_shape)
    if h < 0 or w < 0:
        raise ValueError(f"full_shape must be non-negative, got {full_shape!r}")
    return (h, w)


def _nonzero_mask(data: np.ndarray) -> np.ndarray:
    """Pixels with any non-zero bit, as fast as numpy allows.

    A pixel is 16 contiguous bytes (even in a cropped view), so two uint64
    words cover it: OR-ing them is ~30x faster than an abs/max over floats.
    Negative zero and NaN count as non-empty, which only keeps a pixel.
    """
    if data.strides[2] != data.itemsize:
        data = np.ascontiguousarray(data)
    words = data.view(np.uint64)
    return np.asarray((words[..., 0] | words[..., 1]) != 0)


@dataclass(frozen=True, eq=False)
class SparseImage:
    """Premultiplied RGBA pixels of ``rect`` inside a ``full_shape`` frame.

    ``data`` is ``(h, w, 4)`` float32 for ``rect = (x0, y0, w, h)``; it may be
    a view of a larger array (``crop`` returns views), so treat it as
    read-only unless you made it. ``depth``: None (the frame has none) or
    ``(h, w)`` float32, the pixels' depth (``inf``: none).
    """

    full_shape: tuple[int, int]
    rect: Rect
    data: np.ndarray
    depth: np.ndarray | None = None

    def __post_init__(self) -> None:
        full = _check_shape(self.full_shape)
        if len(self.rect) != 4:
            raise ValueError(f"rect must be (x0, y0, w, h), got {self.rect!r}")
        rect = tuple(int(v) for v in self.rect)
        x0, y0, w, h = rect
        if w < 0 or h < 0:
            raise ValueError(f"rect width/height must be >= 0, got {self.rect!r}")
        if w == 0 or h == 0:
            rect = EMPTY_RECT
        elif x0 < 0 or y0 < 0 or x0 + w > full[1] or y0 + h > full[0]:
            raise ValueError(f"rect {self.rect!r} lies outside the {full[1]}x{full[0]} frame")
        data = np.asarray(self.data)
        if data.dtype != np.float32:
            data = data.astype(np.float32)
        if rect == EMPTY_RECT:
            if data.size:
                raise ValueError(f"an empty rect {self.rect!r} cannot carry pixel data")
            data = np.zeros((0, 0, 4), np.float32)
        elif data.shape != (h, w, 4):
            raise ValueError(f"data shape must be (h, w, 4) = {(h, w, 4)}, got {data.shape}")
        object.__setattr__(self, "full_shape", full)
        object.__setattr__(self, "rect", rect)
        object.__setattr__(self, "data", data)
        if self.depth is not None:
            depth = np.asarray(self.depth, np.float32)
            if depth.shape != data.shape[:2]:
                raise ValueError(f"depth shape must be {data.shape[:2]}, got {depth.shape}")
            object.__setattr__(self, "depth", depth)

    # -- construction ---------------------------------------------------------

    @classmethod
    def empty(cls, full_shape: tuple[int, int], depth: bool = False) -> SparseImage:
        """A frame with no pixels at all (``depth``: of a frame with depth)."""
        none = np.zeros((0, 0), np.float32) if depth else None
        return cls(full_shape, EMPTY_RECT, np.zeros((0, 0, 4), np.float32), none)

    @classmethod
    def from_full(cls, array: np.ndarray, depth: np.ndarray | None = None) -> SparseImage:
        """Wrap a whole ``(H, W, 4)`` frame (no copy when already float32), and its depth."""
        array = np.asarray(array)
        if array.ndim != 3 or array.shape[2] != 4:
            raise ValueError(f"a full image must be (H, W, 4), got shape {array.shape}")
        h, w = array.shape[:2]
        return cls((h, w), (0, 0, w, h), array, depth)

    # -- queries --------------------------------------------------------------

    @property
    def is_empty(self) -> bool:
        return self.rect == EMPTY_RECT

    @property
    def has_depth(self) -> bool:
        return self.depth is not None

    @property
    def nbytes(self) -> int:
        return int(self.data.nbytes) + (0 if self.depth is None else int(self.depth.nbytes))

    def to_full(self) -> np.ndarray:
        """A new ``(H, W, 4)`` float32 frame with zeros outside ``rect``."""
        out = np.zeros((*self.full_shape, 4), np.float32)
        if not self.is_empty:
            x0, y0, w, h = self.rect
            out[y0 : y0 + h, x0 : x0 + w] = self.data
        return out

    def depth_full(self) -> np.ndarray | None:
        """A new ``(H, W)`` float32 depth, ``inf`` outside ``rect``; None without depth."""
        if self.depth is None:
            return None
        out = np.full(self.full_shape, np.inf, np.float32)
        if not self.is_empty:
            x0, y0, w, h = self.rect
            out[y0 : y0 + h, x0 : x0 + w] = self.depth
        return out

    # -- reshaping ------------------------------------------------------------

    def crop(self, rect: Rect) -> SparseImage:
        """The part of this image inside ``rect`` (a view; may be empty)."""
        rx, ry, rw, rh = (int(v) for v in rect)
        inter = rect_intersection(self.rect, (rx, ry, rw, rh))
        if rect_is_empty(inter):
            return SparseImage.empty(self.full_shape, self.has_depth)
        x0, y0, w, h = inter
        dx = x0 - self.rect[0]
        dy = y0 - self.rect[1]
        depth = None if self.depth is None else self.depth[dy : dy + h, dx : dx + w]
        return SparseImage(self.full_shape, inter, self.data[dy : dy + h, dx : dx + w], depth)

    def bounding(self, threshold: float = 0.0) -> SparseImage:
        """Shrink ``rect`` to the pixels with any channel above ``threshold``.

        With ``threshold = 0`` (the default) a pixel stays when any channel
        is non-zero, so nothing is lost: premultiplied colour can be
        non-zero at zero alpha, so every channel is looked at, not only alpha.
        (A pixel with a depth has alpha above 0, so no depth is lost either.)
        """
        if self.is_empty:
            return self
        mask = (
            _nonzero_mask(self.data)
            if threshold == 0
            else (np.abs(self.data).max(axis=2) > threshold)
        )
        rows = np.flatnonzero(mask.any(axis=1))
        if rows.size == 0:
            return SparseImage.empty(self.full_shape, self.has_depth)
        cols = np.flatnonzero(mask.any(axis=0))
        x0, y0 = self.rect[0], self.rect[1]
        sub = (
            x0 + int(cols[0]),
            y0 + int(rows[0]),
            int(cols[-1] - cols[0] + 1),
            int(rows[-1] - rows[0] + 1),
        )
        if sub == self.rect:
            return self
        return self.crop(sub)

    def __repr__(self) -> str:
        return f"SparseImage(full_shape={self.full_shape}, rect={self.rect})"


def over(front: SparseImage, back: SparseImage) -> SparseImage:
    """Premultiplied ``front + (1 - front.a) * back`` over the union of rects.

    With depth (both images must agree on having it): the nearer, ``min``.
    """
    if front.full_shape != back.full_shape:
        raise ValueError(f"over: frames differ, front {front.full_shape} vs back {back.full_shape}")
    if front.has_depth != back.has_depth:
        raise ValueError("over: one image has a depth and the other none (a halo on some ranks?)")
    if front.is_empty:
        return back
    if back.is_empty:
        return front
    if front.rect == back.rect:
        fd = front.data
        out = 1.0 - fd[..., 3:4]
        out = out * back.data
        out += fd
        depth = None
        if front.depth is not None and back.depth is not None:
            depth = np.minimum(front.depth, back.depth)
        return SparseImage(front.full_shape, front.rect, out, depth)
    union = rect_union(front.rect, back.rect)
    ux, uy, uw, uh = union
    out = np.zeros((uh, uw, 4), np.float32)
    bx, by, bw, bh = back.rect
    out[by - uy : by - uy + bh, bx - ux : bx - ux + bw] = back.data
    fx, fy, fw, fh = front.rect
    dst = out[fy - uy : fy - uy + fh, fx - ux : fx - ux + fw]
    fd = front.data
    dst *= 1.0 - fd[..., 3:4]
    dst += fd
    return SparseImage(front.full_shape, union, out, _union_depth(front, back, union))


def _union_depth(front: SparseImage, back: SparseImage, union: Rect) -> np.ndarray | None:
    """The nearer depth of two images over ``union`` (``inf`` where neither has a pixel)."""
    if front.depth is None or back.depth is None:
        return None
    ux, uy, uw, uh = union
    out = np.full((uh, uw), np.inf, np.float32)
    bx, by, bw, bh = back.rect
    out[by - uy : by - uy + bh, bx - ux : bx - ux + bw] = back.depth
    fx, fy, fw, fh = front.rect
    dst = out[fy - uy : fy - uy + fh, fx - ux : fx - ux + fw]
    np.minimum(dst, front.depth, out=dst)
    return out

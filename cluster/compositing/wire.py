"""Sparse images on the wire: a tiny header and the rectangle's pixels.

One image travels as two messages with consecutive tags:

- ``tag``: header, 6 int64 ``[H, W, x0, y0, w, h]`` (48 bytes); ``w = h = 0``
  means "nothing here" and ``H = W = -1`` means "no image at all" (the host's
  empty slot in :func:`~cluster.compositing.collect.gather`);
- ``tag + 1``: the ``h * w * 4`` float32 pixels, row-major, always sent (zero
  length when empty) so the receiver can post both receives at once; a frame
  with depth appends the ``h * w`` float32 depths to the same message (``c = 5``
  floats a pixel). Whether a frame has depth is the frame's style (its halo),
  which every rank knows, so the header does not say it.

The receiver sizes the pixel buffer by the most it can get (the region it
owns), so no probe or extra round trip is needed. Only buffer-based
(uppercase) mpi4py calls are used: no pickling of pixel data.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from cluster.compositing.sparse import SparseImage

HEADER_LEN = 6

# Tags reserved for compositing on whatever communicator is passed in; other
# traffic on the same communicator must stay clear of [TAG_BASE, TAG_BASE+1000).
TAG_BASE = 0x4E00
TAG_DIRECT = TAG_BASE + 4
TAG_GATHER = TAG_BASE + 6
TAG_COLLECT = TAG_BASE + 8
TAG_SWAP = TAG_BASE + 100  # + 2 * round


def header_of(image: SparseImage | None) -> np.ndarray:
    if image is None:
        return np.array([-1, -1, 0, 0, 0, 0], np.int64)
    return np.array([*image.full_shape, *image.rect], np.int64)


class MpiSends:
    """Keeps send buffers alive until their requests complete; counts bytes."""

    def __init__(self, comm: Any) -> None:
        self.comm = comm
        self.requests: list[Any] = []
        self._buffers: list[np.ndarray] = []
        self.bytes_sent = 0
        self.messages_sent = 0

    def send(self, image: SparseImage | None, dest: int, tag: int) -> None:
        header = header_of(image)
        if image is None or image.is_empty:
            data = np.zeros(0, np.float32)
        elif image.depth is not None:
            data = np.concatenate([image.data.reshape(-1), image.depth.reshape(-1)])
        else:
            data = np.ascontiguousarray(image.data)
        self.requests.append(self.comm.Isend(header, dest=dest, tag=tag))
        self.requests.append(self.comm.Isend(data, dest=dest, tag=tag + 1))
        self._buffers += [header, data]
        self.bytes_sent += header.nbytes + data.nbytes
        self.messages_sent += 2


class MpiReceives:
    """One posted receive of a sparse image from ``source``.

    With ``max_pixels`` both receives are posted at once, the pixel buffer
    sized for the most the sender may send. With ``max_pixels=None`` only
    the header is posted; call :meth:`post_pixels` once it has arrived to
    post a receive of exactly the announced size (for a receiver that cannot
    bound the size in advance, such as the host). ``depth``: the frame has
    depth (5 floats a pixel).
    """

    def __init__(
        self, comm: Any, source: int, tag: int, max_pixels: int | None, depth: bool = False
    ) -> None:
        self.comm = comm
        self.source = source
        self.tag = tag
        self.depth = depth
        self.channels = 5 if depth else 4
        self.header = np.zeros(HEADER_LEN, np.int64)
        self.requests = [comm.Irecv(self.header, source=source, tag=tag)]
        self.buffer = np.empty(0, np.float32)
        if max_pixels is not None:
            self.buffer = np.empty(max(int(max_pixels), 0) * self.channels, np.float32)
            self.requests.append(comm.Irecv(self.buffer, source=source, tag=tag + 1))

    def post_pixels(self) -> Any:
        """Post the pixel receive sized by the arrived header; returns its request."""
        w, h = int(self.header[4]), int(self.header[5])
        self.buffer = np.empty(max(w, 0) * max(h, 0) * self.channels, np.float32)
        request = self.comm.Irecv(self.buffer, source=self.source, tag=self.tag + 1)
        self.requests.append(request)
        return request

    def image(self, full_shape: tuple[int, int] | None) -> SparseImage | None:
        """The received image (after the requests completed).

        ``full_shape`` is what the sender's frame must be; None accepts any.
        Returns None when the sender had no image at all.
        """
        H, W, x0, y0, w, h = (int(v) for v in self.header)
        if H < 0:
            return None
        if full_shape is not None and (H, W) != tuple(full_shape):
            raise ValueError(
                f"rank {self.source} sent a {W}x{H} frame, expected "
                f"{full_shape[1]}x{full_shape[0]}: all ranks must render the same frame size"
            )
        if w == 0 or h == 0:
            return SparseImage.empty((H, W), self.depth)
        data = self.buffer[: h * w * 4].reshape(h, w, 4)
        depth = self.buffer[h * w * 4 : h * w * 5].reshape(h, w) if self.depth else None
        return SparseImage((H, W), (x0, y0, w, h), data, depth)

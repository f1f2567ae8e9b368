"""Collecting the pieces into one frame on the root (IceT's "collect").

Separate from compositing because it runs on a different communicator: in
the service the root is the host (rank 0 of the world), which renders
nothing and passes ``piece=None``; every worker passes its piece.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from cluster.compositing.piece import Piece
from cluster.compositing.sparse import SparseImage
from cluster.compositing.waiting import wait_all
from cluster.compositing.wire import TAG_COLLECT, MpiReceives, MpiSends


def gather(
    comm: Any,
    piece: Piece | SparseImage | None,
    root: int = 0,
    stats: dict[str, Any] | None = None,
    depth: bool | None = None,
) -> SparseImage | None:
    """Assemble every rank's piece into the full frame on ``root``.

    Every rank of ``comm`` must call it. ``piece`` may be None (a rank with
    nothing to add, such as the host). The root gets the full-frame image
    (rect = the whole frame); the others get None. Pieces must not overlap
    (later ranks would overwrite earlier ones). ``stats`` gains
    ``gather_bytes_sent`` and ``gather_s``. ``depth``: the frame has depth
    (None: as this rank's own piece says; the host, with no piece, passes it).
    """
    t0 = time.perf_counter()
    image = piece.image if isinstance(piece, Piece) else piece
    rank = comm.Get_rank()
    if rank != root:
        outbox = MpiSends(comm)
        outbox.send(image, root, TAG_COLLECT)
        wait_all(outbox.requests)
        if stats is not None:
            stats["gather_bytes_sent"] = outbox.bytes_sent
            stats["gather_s"] = time.perf_counter() - t0
        return None

    # Two phases: the host does not know the frame size, nor the rects, until
    # the headers arrive; then it posts receives of exactly the right sizes.
    if depth is None:
        depth = image is not None and image.has_depth
    others = [q for q in range(comm.Get_size()) if q != root]
    inboxes = [MpiReceives(comm, q, TAG_COLLECT, None, depth) for q in others]
    wait_all([box.requests[0] for box in inboxes])
    wait_all([box.post_pixels() for box in inboxes])

    parts = [] if image is None else [image]
    full_shape = None if image is None else image.full_shape
    for box in inboxes:
        got = box.image(full_shape)
        if got is not None:
            full_shape = got.full_shape
            parts.append(got)
    if full_shape is None:
        raise ValueError("gather: no rank passed a piece, so the frame size is unknown")
    frame = np.zeros((*full_shape, 4), np.float32)
    depths = np.full(full_shape, np.inf, np.float32) if depth else None
    for part in parts:
        if not part.is_empty:
            x0, y0, w, h = part.rect
            frame[y0 : y0 + h, x0 : x0 + w] = part.data
            if depths is not None and part.depth is not None:
                depths[y0 : y0 + h, x0 : x0 + w] = part.depth
    if stats is not None:
        stats["gather_bytes_sent"] = 0
        stats["gather_s"] = time.perf_counter() - t0
    return SparseImage.from_full(frame, depths)

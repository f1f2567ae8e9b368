"""Gather: every rank sends its whole image to rank 0, which composites.

The baseline the other strategies are measured against: rank 0 receives
``P - 1`` images (each only its non-empty bounding rectangle) and does all
the ``over`` work; the others end with empty pieces.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

from cluster.compositing.piece import Piece
from cluster.compositing.serial import composite_serial
from cluster.compositing.sparse import SparseImage
from cluster.compositing.waiting import wait_all
from cluster.compositing.wire import TAG_GATHER, MpiReceives, MpiSends

ROOT = 0


def compose_gather(
    comm: Any, image: SparseImage, order: Sequence[int], stats: dict[str, Any]
) -> Piece:
    t0 = time.perf_counter()
    size = comm.Get_size()
    rank = comm.Get_rank()
    full = image.full_shape
    height, width = full
    mine = image.bounding()
    if rank != ROOT:
        outbox = MpiSends(comm)
        outbox.send(mine, ROOT, TAG_GATHER)
        wait_all(outbox.requests)
        stats["bytes_sent"] += outbox.bytes_sent
        stats["messages_sent"] += outbox.messages_sent
        stats["rounds"].append(time.perf_counter() - t0)
        return Piece.nothing(full)
    inboxes = {
        q: MpiReceives(comm, q, TAG_GATHER, width * height, image.has_depth)
        for q in range(size)
        if q != ROOT
    }
    wait_all([r for box in inboxes.values() for r in box.requests])
    images: dict[int, SparseImage] = {ROOT: mine}
    for q, box in inboxes.items():
        received = box.image(full)
        assert received is not None
        images[q] = received
    result = composite_serial(images, order)
    stats["rounds"].append(time.perf_counter() - t0)
    return Piece((0, 0, width, height), result)

"""Direct send: every rank owns one tile and receives everybody's part of it.

The frame is cut into ``P`` near-square tiles (:func:`split_rect`); rank
``q`` owns tile ``q``. Each rank sends every other rank the non-empty
bounding rectangle of its image inside that rank's tile (one round, ``P - 1``
messages out and in per rank) and composites the ``P`` parts of its own tile
in visibility order. Simple and exact, so it is the reference strategy.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

from cluster.compositing.piece import Piece
from cluster.compositing.regions import split_rect
from cluster.compositing.serial import composite_serial
from cluster.compositing.sparse import SparseImage
from cluster.compositing.waiting import wait_all
from cluster.compositing.wire import TAG_DIRECT, MpiReceives, MpiSends


def compose_direct_send(
    comm: Any, image: SparseImage, order: Sequence[int], stats: dict[str, Any]
) -> Piece:
    t0 = time.perf_counter()
    size = comm.Get_size()
    rank = comm.Get_rank()
    full = image.full_shape
    height, width = full
    tiles = split_rect((0, 0, width, height), size)
    own = tiles[rank]
    mine = image.bounding()

    others = [q for q in range(size) if q != rank]
    inboxes = {
        q: MpiReceives(comm, q, TAG_DIRECT, own[2] * own[3], image.has_depth) for q in others
    }
    outbox = MpiSends(comm)
    for q in others:
        outbox.send(mine.crop(tiles[q]).bounding(), q, TAG_DIRECT)
    wait_all([r for box in inboxes.values() for r in box.requests] + outbox.requests)

    parts: dict[int, SparseImage] = {rank: mine.crop(own)}
    for q, box in inboxes.items():
        part = box.image(full)
        assert part is not None
        parts[q] = part
    result = composite_serial(parts, order)
    stats["bytes_sent"] += outbox.bytes_sent
    stats["messages_sent"] += outbox.messages_sent
    stats["rounds"].append(time.perf_counter() - t0)
    return Piece(own, result)

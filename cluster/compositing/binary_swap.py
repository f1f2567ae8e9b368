"""Binary swap (Ma et al. 1994) for any number of ranks, in mixed radix.

Ranks are taken in visibility order (position ``v`` in ``order``), not by
rank number, so every group that composites together is a run of
consecutive positions and ``over`` stays valid for any order.

``P`` is written as the product of its prime factors, smallest first,
``P = k_1 * k_2 * ... * k_m``, and a position as mixed-radix digits
``v = d_1 + k_1 * (d_2 + k_2 * (d_3 + ...))``. Round ``i`` groups the ranks
whose digits agree everywhere except ``d_i`` (``k_i`` ranks). Every member of
a group owns the same region; the region is cut into ``k_i`` near-square
parts (:func:`split_rect`), the member with digit ``d_i = j`` keeps part
``j``, sends each other member the non-empty bounding rectangle of its image
inside that member's part, and composites the ``k_i`` parts of its own in
digit order, which is visibility order.

Why it is right: before round ``i`` a rank holds, over its region, the
composite of the ``k_1 ... k_{i-1}`` consecutive positions that share its
digits ``d_i, d_{i+1}, ...``; its group's members hold the ``k_i`` blocks
next to each other in the order (``d_i = 0`` in front), so compositing them
in digit order gives the block of ``k_1 ... k_i`` positions. After the last
round each rank holds the whole order over its ``1 / P`` of the frame.

Traffic: round ``i`` sends ``(1 - 1/k_i)`` of a region of ``1 / (k_1 ...
k_{i-1})`` frames, and these telescope to ``1 - 1/P`` frames per rank for
dense images, for every ``P``. A power of two is classic binary swap
(``log2 P`` rounds, one message out and in per round); a prime ``P`` is a
single round of direct send (``P - 1`` messages), ``P = 6`` is a round of
pairs then a round of triples.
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
from cluster.compositing.wire import TAG_SWAP, MpiReceives, MpiSends


def radices(size: int) -> list[int]:
    """The prime factors of ``size``, smallest first (``[]`` for 1)."""
    if size < 1:
        raise ValueError(f"radices: size must be >= 1, got {size}")
    out = []
    rest, factor = size, 2
    while factor * factor <= rest:
        while rest % factor == 0:
            out.append(factor)
            rest //= factor
        factor += 1
    if rest > 1:
        out.append(rest)
    return out


def compose_binary_swap(
    comm: Any, image: SparseImage, order: Sequence[int], stats: dict[str, Any]
) -> Piece:
    size = comm.Get_size()
    pos = order.index(comm.Get_rank())
    full = image.full_shape
    height, width = full
    mine = image.bounding()
    outbox = MpiSends(comm)

    region = (0, 0, width, height)
    stride = 1  # k_1 * ... * k_{i-1}: the distance between group members
    for round_no, radix in enumerate(radices(size)):
        t0 = time.perf_counter()
        digit = (pos // stride) % radix
        base = pos - digit * stride
        members = [order[base + j * stride] for j in range(radix)]
        parts = split_rect(region, radix)
        keep = parts[digit]
        tag = TAG_SWAP + 2 * round_no
        inboxes = {
            j: MpiReceives(comm, members[j], tag, keep[2] * keep[3], image.has_depth)
            for j in range(radix)
            if j != digit
        }
        for j in range(radix):
            if j != digit:
                outbox.send(mine.crop(parts[j]).bounding(), members[j], tag)
        wait_all([r for box in inboxes.values() for r in box.requests] + outbox.requests)
        outbox.requests.clear()
        pieces: dict[int, SparseImage] = {digit: mine.crop(keep)}
        for j, box in inboxes.items():
            theirs = box.image(full)
            assert theirs is not None
            pieces[j] = theirs
        mine = composite_serial(pieces, range(radix))
        region = keep
        stride *= radix
        stats["rounds"].append(time.perf_counter() - t0)
    stats["bytes_sent"] += outbox.bytes_sent
    stats["messages_sent"] += outbox.messages_sent
    return Piece(region, mine)

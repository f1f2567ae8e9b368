"""Binary swap (Ma et al. 1994) for any number of ranks, by folding.

Ranks are taken in visibility order (position ``i`` in ``order``), not by
rank number, so every group that composites together is a run of
consecutive positions and ``over`` stays valid for any order.

Non-powers of two: with ``P = 2^k + e``, the first ``e`` pairs of positions
``(0, 1), (2, 3), ...`` fold first: the back rank of each pair sends its
whole (bounding-rectangle) image to the front one and sits the rest of the
frame out with an empty piece. The remaining ``2^k`` ranks swap as usual:
in round ``r`` the virtual ranks ``v`` and ``v ^ 2^r`` split their current
region in half across its longer side, each keeps one half (bit ``r`` of
``v`` clear: the lower half), sends the other half's non-empty bounding
rectangle to the partner and composites what it gets (the lower ``v`` is in
front). After ``k`` rounds each holds ``1 / 2^k`` of the frame.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

from cluster.compositing.piece import Piece
from cluster.compositing.regions import halves
from cluster.compositing.sparse import SparseImage, over
from cluster.compositing.waiting import wait_all
from cluster.compositing.wire import TAG_FOLD, TAG_SWAP, Inbox, Outbox


def compose_binary_swap(
    comm: Any, image: SparseImage, order: Sequence[int], stats: dict[str, Any]
) -> Piece:
    size = comm.Get_size()
    pos = order.index(comm.Get_rank())
    full = image.full_shape
    height, width = full
    mine = image.bounding()
    outbox = Outbox(comm)

    p2 = 1 << (size.bit_length() - 1)
    extra = size - p2
    if extra and pos < 2 * extra:
        t0 = time.perf_counter()
        if pos % 2 == 1:
            outbox.send(mine, order[pos - 1], TAG_FOLD)
            wait_all(outbox.requests)
            _account(stats, outbox, t0)
            return Piece.nothing(full)
        inbox = Inbox(comm, order[pos + 1], TAG_FOLD, width * height)
        wait_all(inbox.requests)
        behind = inbox.image(full)
        assert behind is not None
        mine = over(mine, behind)
        stats["rounds"].append(time.perf_counter() - t0)
        virtual = pos // 2
    else:
        virtual = pos - extra

    def rank_of(v: int) -> int:
        return order[2 * v] if v < extra else order[v + extra]

    region = (0, 0, width, height)
    bit = 1
    round_no = 0
    while bit < p2:
        t0 = time.perf_counter()
        lower, upper = halves(region)
        in_front = virtual & bit == 0
        keep, give = (lower, upper) if in_front else (upper, lower)
        partner = rank_of(virtual ^ bit)
        tag = TAG_SWAP + 2 * round_no
        inbox = Inbox(comm, partner, tag, keep[2] * keep[3])
        outbox.send(mine.crop(give).bounding(), partner, tag)
        wait_all(inbox.requests + outbox.requests)
        outbox.requests.clear()
        theirs = inbox.image(full)
        assert theirs is not None
        kept = mine.crop(keep)
        mine = over(kept, theirs) if in_front else over(theirs, kept)
        region = keep
        stats["rounds"].append(time.perf_counter() - t0)
        bit <<= 1
        round_no += 1
    _account(stats, outbox, None)
    return Piece(region, mine)


def _account(stats: dict[str, Any], outbox: Outbox, t0: float | None) -> None:
    stats["bytes_sent"] += outbox.bytes_sent
    stats["messages_sent"] += outbox.messages_sent
    if t0 is not None:
        stats["rounds"].append(time.perf_counter() - t0)

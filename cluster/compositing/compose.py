"""The strategy registry and :func:`compose`, the one entry point."""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Any

from cluster.compositing.binary_swap import compose_binary_swap
from cluster.compositing.direct_send import compose_direct_send
from cluster.compositing.naive_gather import compose_gather
from cluster.compositing.piece import Piece, new_stats
from cluster.compositing.sparse import SparseImage

Strategy = Callable[[Any, SparseImage, Sequence[int], dict[str, Any]], Piece]

STRATEGIES: dict[str, Strategy] = {
    "binary-swap": compose_binary_swap,
    "direct-send": compose_direct_send,
    "gather": compose_gather,
}


def compose(
    comm: Any,
    image: SparseImage,
    order: Sequence[int],
    strategy: str = "binary-swap",
    stats: dict[str, Any] | None = None,
) -> Piece:
    """Composite every rank's ``image`` among the ranks of ``comm``.

    ``order`` lists the ranks of ``comm`` front to back and must be the same
    on every rank. Returns the piece of the frame this rank ends up owning.
    ``stats`` (a dict, optional) is reset and filled with this rank's
    ``bytes_sent`` and ``messages_sent`` (headers included), ``rounds``
    (seconds per communication round) and ``compose_s``.
    """
    try:
        run = STRATEGIES[strategy]
    except KeyError:
        raise ValueError(
            f"compositing strategy must be one of {sorted(STRATEGIES)}, got {strategy!r}"
        ) from None
    size = comm.Get_size()
    order = [int(r) for r in order]
    if sorted(order) != list(range(size)):
        raise ValueError(
            f"order must list each of the {size} ranks of the communicator once, got {order}"
        )
    stats = new_stats(stats)
    t0 = time.perf_counter()
    if size == 1:
        full = image.full_shape
        piece = Piece((0, 0, full[1], full[0]), image.bounding())
    else:
        piece = run(comm, image, order, stats)
    stats["compose_s"] = time.perf_counter() - t0
    return piece

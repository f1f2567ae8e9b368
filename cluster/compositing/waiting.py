"""Waiting for MPI requests without spinning.

MPICH's blocking ``Wait``/``Recv`` poll at 100% CPU. On an oversubscribed
machine a rank waiting for its partner then steals the core its partner (or
a renderer) needs. :func:`wait_all` tests the requests and sleeps between
tests, starting short (a message that is nearly there costs little extra
latency) and growing to a cap (a long wait costs almost no CPU). Each
``Test`` also drives MPI's progress engine, so large transfers keep moving.
"""

from __future__ import annotations

import time
from collections.abc import Iterable
from typing import Protocol

MIN_SLEEP_S = 50e-6
MAX_SLEEP_S = 2e-3


class Request(Protocol):
    def Test(self) -> bool: ...  # noqa: N802 (mpi4py's name)


def wait_all(
    requests: Iterable[Request],
    *,
    min_sleep: float = MIN_SLEEP_S,
    max_sleep: float = MAX_SLEEP_S,
    timeout: float | None = None,
) -> None:
    """Return once every request has completed.

    Sleeps grow by 1.5x from ``min_sleep`` to ``max_sleep`` and fall back to
    ``min_sleep`` whenever a request completes (the rest often follow soon).
    ``timeout`` (seconds) raises :class:`TimeoutError` naming how many
    requests are still pending; by default it waits forever.
    """
    pending = list(requests)
    sleep = min_sleep
    deadline = None if timeout is None else time.monotonic() + timeout
    while pending:
        still = [r for r in pending if not r.Test()]
        if not still:
            return
        if len(still) < len(pending):
            sleep = min_sleep
        pending = still
        if deadline is not None and time.monotonic() > deadline:
            raise TimeoutError(
                f"wait_all: {len(pending)} request(s) still pending after {timeout} s"
            )
        time.sleep(sleep)
        sleep = min(sleep * 1.5, max_sleep)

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


class MpiRequest(Protocol):
    def Test(self) -> bool: ...  # noqa: N802 (mpi4py's name)


class Backoff:
    """The one poll-and-sleep back-off: sleeps grow 1.5x from ``min_sleep`` to ``cap``.

    Call :meth:`sleep` after each poll that found nothing and :meth:`reset`
    after progress (what follows often comes soon). ``cap`` may be raised
    while waiting (a long-idle wait can afford coarser wake-ups).
    """

    def __init__(self, min_sleep: float = MIN_SLEEP_S, cap: float = MAX_SLEEP_S) -> None:
        self.min_sleep = min_sleep
        self.cap = cap
        self.next = min_sleep

    def sleep(self) -> None:
        time.sleep(self.next)
        self.next = min(self.next * 1.5, self.cap)

    def reset(self) -> None:
        self.next = self.min_sleep


def wait_all(
    requests: Iterable[MpiRequest],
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
    backoff = Backoff(min_sleep, max_sleep)
    deadline = None if timeout is None else time.monotonic() + timeout
    while pending:
        still = [r for r in pending if not r.Test()]
        if not still:
            return
        if len(still) < len(pending):
            backoff.reset()
        pending = still
        if deadline is not None and time.monotonic() > deadline:
            raise TimeoutError(
                f"wait_all: {len(pending)} request(s) still pending after {timeout} s"
            )
        backoff.sleep()

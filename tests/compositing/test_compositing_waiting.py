"""wait_all: sleeps instead of spinning and returns once all requests finish."""

from __future__ import annotations

import time

import pytest

from cluster.compositing import wait_all


class FakeRequest:
    """Completes after a given number of Test() calls."""

    def __init__(self, tests_needed: int) -> None:
        self.left = tests_needed
        self.calls = 0

    def Test(self) -> bool:  # noqa: N802
        self.calls += 1
        self.left -= 1
        return self.left <= 0


def test_wait_all_returns_when_everything_completes() -> None:
    requests = [FakeRequest(n) for n in (1, 5, 30)]
    wait_all(requests)
    assert all(r.left <= 0 for r in requests)
    # Completed requests are not tested again.
    assert [r.calls for r in requests] == [1, 5, 30]


def test_wait_all_sleeps_between_tests() -> None:
    request = FakeRequest(40)
    start_cpu = time.process_time()
    start = time.perf_counter()
    wait_all([request], min_sleep=1e-4, max_sleep=2e-3)
    wall = time.perf_counter() - start
    cpu = time.process_time() - start_cpu
    # 39 sleeps growing from 0.1 ms to the 2 ms cap: at least ~50 ms asleep.
    assert wall >= 0.04
    assert cpu < wall  # it slept: spinning would burn as much CPU as wall time


def test_wait_all_empty_and_timeout() -> None:
    wait_all([])
    with pytest.raises(TimeoutError, match="1 request"):
        wait_all([FakeRequest(10**9)], timeout=0.01)

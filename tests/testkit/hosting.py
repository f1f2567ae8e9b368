"""The real host loop for the host, client and notebook tests: synthetic workers, no MPI."""

from __future__ import annotations

import contextlib
import threading
from collections.abc import Iterator
from typing import Any

from cluster.host.front import Front
from cluster.host.policy import Policy
from cluster.host.service import HostService
from cluster.host.state import State
from cluster.host.stats import FrameLog


@contextlib.contextmanager
def running_host(
    workers: Any, state: State, policy: Policy | None = None, info: dict | None = None
) -> Iterator[Any]:
    """``HostService`` over ``workers`` on a loopback front, its loop in a thread.

    ``info``: the hello's volume map (default ``{"name": "fake"}``).
    Yields the service with ``address`` (the front's) and ``result`` (``"rc"``:
    what ``run`` returned, once it has). Leaving stops the loop and closes the front.
    """
    front = Front("tcp://127.0.0.1:0")
    info = info or {"name": "fake"}
    svc: Any = HostService(
        workers, front, state, info, "binary-swap", FrameLog(None), policy=policy
    )
    svc.wait_ready()
    result: dict = {}
    thread = threading.Thread(target=lambda: result.setdefault("rc", svc.run()), daemon=True)
    thread.start()
    svc.address = front.address
    svc.result = result
    try:
        yield svc
    finally:
        svc.stop_reason = svc.stop_reason or "test over"
        thread.join(timeout=10)
        front.close()

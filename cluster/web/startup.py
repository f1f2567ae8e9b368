"""A page connected while the service starts: its start-up status, until it is ready.

The host answers ``hello`` from its first second (cluster/protocol/startup.py):
``ready: false`` with a ``status`` map while it prepares the volume, its workers
load their bricks and compile their kernels. The session asks again every
:data:`POLL_S` and sends the page each new status as::

    {"type": "progress", "state": "preparing", "fraction": 0.4,
     "message": "preparing the volume: bricks", "elapsed_s": 3.2}

(checked here, so the page never shows what a host should not have sent),
then goes on with the ready host's hello as before.
"""

from __future__ import annotations

import asyncio
from collections.abc import Awaitable, Callable
from typing import Any

from cluster.protocol import messages as protocol
from cluster.protocol.startup import is_ready, parse_status
from cluster.web.hostlink import HostLink

#: Seconds between ``hello`` requests while the service starts.
POLL_S = 0.25


async def wait_until_ready(
    link: HostLink,
    send_json: Callable[[dict[str, Any]], Awaitable[None]],
    closed: Callable[[], bool],
    poll_s: float = POLL_S,
) -> dict[str, Any] | None:
    """The ready host's hello (None if the page left first); HostError as ``request``."""
    last = None
    while True:
        hello, _ = await link.request(protocol.HELLO)
        if is_ready(hello):
            return hello
        status = parse_status(hello)
        seen = (status["state"], status["fraction"], status["message"])
        if seen != last:
            await send_json({"type": "progress", **status})
            last = seen
        if closed():
            return None
        await asyncio.sleep(poll_s)

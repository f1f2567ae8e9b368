"""Thin Python client of the service (ZeroMQ DEALER, protocol v1).

::

    Client(address) --request(id)--> host ROUTER
        <--- reply(id) / pushed frames (subscription id) / error(id or nil)

``Client.frame()`` returns ``(RGB uint8 (H, W, 3), header)``; every call has
a timeout, so a vanished host raises :class:`ClientTimeout`, never hangs.
"""

from cluster.client.client import Client, ClientError, ClientTimeout
from cluster.protocol.quality import FrameQuality, StreamFrame, quality_of

__all__ = ["Client", "ClientError", "ClientTimeout", "FrameQuality", "StreamFrame", "quality_of"]

"""Sphere uploads from the page: a PNG for a set's lit sphere, passed on to the host.

::

    page  {"type": "sphere", "id": k, "png": "<base64 of the PNG file>"}
      -> host ``upload_sphere`` (docs/protocol.md#upload_sphere)
      <- {"type": "sphere", "id": k, "image": "upload:..."}    the name for lit_sphere.image
      <- or {"type": "error", "request": "sphere", "id": k, "code", "message", "field": "png"}

The page then sets the image like any other style edit; an upload alone
changes nothing of the shared state.
"""

from __future__ import annotations

import base64
import binascii
from collections.abc import Awaitable, Callable
from typing import Any

from cluster.protocol import messages as protocol
from cluster.web.hostlink import HostError, HostLink
from cluster.web.tasks import PageTasks

REQUEST = "sphere"
#: The largest PNG a page may send (its base64 text must fit in one page message).
MAX_PNG_BYTES = 180 * 1024


def png_bytes(msg: dict[str, Any]) -> bytes:
    """The PNG file of a page ``sphere`` message; ``ValueError`` says what is wrong."""
    text = msg.get("png")
    if not isinstance(text, str) or not text:
        raise ValueError("a 'sphere' message needs a string field 'png' (the file in base64)")
    try:
        data = base64.b64decode(text, validate=True)
    except (binascii.Error, ValueError):
        raise ValueError("'png' is not base64 text") from None
    if len(data) > MAX_PNG_BYTES:
        raise ValueError(f"the PNG is {len(data)} bytes, more than {MAX_PNG_BYTES}")
    return data


class PageSpheres:
    """One page's uploads, each a host request of its own."""

    def __init__(
        self, link: HostLink, send_json: Callable[[dict[str, Any]], Awaitable[None]]
    ) -> None:
        self.link = link
        self.send_json = send_json
        self._tasks = PageTasks()

    def start(self, msg: dict[str, Any]) -> None:
        self._tasks.start(self._upload(msg))

    async def _upload(self, msg: dict[str, Any]) -> None:
        rid = msg.get("id")
        try:
            reply, _ = await self.link.request(protocol.UPLOAD_SPHERE, png=msg["png_bytes"])
        except HostError as exc:
            await self.send_json(exc.page_error(REQUEST, id=rid))
            return
        await self.send_json({"type": REQUEST, "id": rid, "image": reply["image"]})

    async def close(self) -> None:
        await self._tasks.close()

"""Pictures for the page's preset menu: a small still of each preset, rendered on demand, cached.

::

    page  {"type": "thumbnails", "size": 96}
      -> for each preset: cache hit, or a host ``frame`` request with
         style "preset:NAME" and view {"size": [96, 96]} (the host renders it
         apart from the shared state: docs/protocol.md, ``frame``)
      <- {"type": "thumbnail", "name", "size", "width", "height", "version",
          "image": "data:image/jpeg;base64,..."}   (one per preset, as each is ready)
      <- or {"type": "error", "request": "thumbnail", "preset": NAME, ...}

The cache belongs to the gateway (all its pages) and is keyed by (volume,
preset, size): the picture shows the view of the moment it was first asked
for, and later views or style edits do not renew it. A render in flight is
shared by whoever asks meanwhile, so asking twice renders once; a failed one
is forgotten, so the next ask tries again.
"""

from __future__ import annotations

import asyncio
import base64
import json
from collections import OrderedDict
from collections.abc import Awaitable, Callable
from typing import Any

from cluster.protocol import messages as protocol
from cluster.web.hostlink import HostError, HostLink
from cluster.web.metrics import Metrics
from cluster.web.tasks import PageTasks

#: Side of a thumbnail the page gets unless it asks for another (CSS pixels x 2).
DEFAULT_SIZE = 96
#: Sides a page may ask for.
MIN_SIZE, MAX_SIZE = 16, 256
#: JPEG quality of thumbnails (small images: blocks would show).
QUALITY = 85
#: Thumbnails kept (least recently used go first).
LIMIT = 256

Key = tuple[str, str, int]  # (volume, preset, size)


def volume_key(info: dict[str, Any]) -> str:
    """What tells one served volume from another in a hello's ``volume`` map."""
    fields = {k: info.get(k) for k in ("name", "shape_zyx", "value_range", "brick")}
    return json.dumps(fields, sort_keys=True, default=str)


class ThumbnailCache:
    """Thumbnails by (volume, preset, size), for all pages of one gateway."""

    def __init__(self, metrics: Metrics | None = None, limit: int = LIMIT) -> None:
        self.metrics = metrics if metrics is not None else Metrics()
        self.limit = limit
        self._items: OrderedDict[Key, asyncio.Future[dict[str, Any]]] = OrderedDict()

    async def get(self, key: Key, make: Callable[[], Awaitable[dict[str, Any]]]) -> dict[str, Any]:
        """The thumbnail of ``key``; ``make()`` renders it when none is cached or on its way."""
        fut = self._items.get(key)
        if fut is None:
            fut = asyncio.ensure_future(make())
            fut.add_done_callback(lambda f: self._forget_failed(key, f))
            self._items[key] = fut
            self.metrics.thumbnails_rendered += 1
            while len(self._items) > self.limit:
                self._items.popitem(last=False)
        else:
            self._items.move_to_end(key)
            self.metrics.thumbnails_cached += 1
        return await asyncio.shield(fut)  # one asker leaving does not cancel the render

    def _forget_failed(self, key: Key, fut: asyncio.Future[dict[str, Any]]) -> None:
        if (fut.cancelled() or fut.exception() is not None) and self._items.get(key) is fut:
            del self._items[key]


class PageThumbnails:
    """One page's thumbnail requests: each preset's picture sent as soon as it is ready."""

    def __init__(
        self,
        link: HostLink,
        send_json: Callable[[dict[str, Any]], Awaitable[None]],
        cache: ThumbnailCache,
        presets: list[str],
    ) -> None:
        self.link = link
        self.send_json = send_json
        self.cache = cache
        self.presets = presets
        self._tasks = PageTasks()

    def start(self, msg: dict[str, Any]) -> None:
        self._tasks.start(self._run(int(msg["size"])))

    async def close(self) -> None:
        await self._tasks.close()

    async def _run(self, size: int) -> None:
        try:
            hello, _ = await self.link.request(protocol.HELLO)
        except HostError as exc:
            await self._error(None, exc)
            return
        volume = volume_key(hello.get("volume") or {})

        async def one(name: str) -> None:
            try:
                thumb = await self.cache.get((volume, name, size), lambda: self._render(name, size))
            except HostError as exc:
                await self._error(name, exc)
                return
            await self.send_json({"type": "thumbnail", **thumb})

        await asyncio.gather(*(one(name) for name in self.presets))

    async def _render(self, name: str, size: int) -> dict[str, Any]:
        header, pixels = await self.link.request(
            protocol.FRAME,
            encoding="jpeg",
            quality=QUALITY,
            render={"quality": protocol.STILL},
            style=f"preset:{name}",
            view={"size": [size, size]},
        )
        return {
            "name": name,
            "size": size,
            "width": header.get("width"),
            "height": header.get("height"),
            "version": header.get("version"),
            "image": "data:image/jpeg;base64," + base64.b64encode(pixels or b"").decode("ascii"),
        }

    async def _error(self, name: str | None, exc: HostError) -> None:
        what = f"thumbnail of preset {name!r}" if name else "thumbnails"
        message = f"{what}: {exc.message}"
        await self.send_json(exc.page_error("thumbnail", preset=name, message=message))

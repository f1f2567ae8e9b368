"""One ZeroMQ DEALER connection to the host, used by one browser session.

Requests get increasing integer ids; a single reader task matches replies to
the waiting callers by id. Frames pushed for a subscription (they carry the
``subscribe`` request's id) go to its ``on_frame`` callback. Messages with
``id`` None (service-wide errors such as ``worker_failure`` or ``shutdown``)
go to ``on_broadcast``. Framing and validation are
``cluster.protocol.messages``'s.
"""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import logging
from collections.abc import Callable
from typing import Any

import zmq
import zmq.asyncio

from cluster.protocol import messages as protocol
from cluster.security import apply_client

log = logging.getLogger(__name__)

Reply = tuple[dict[str, Any], bytes | None]


class HostError(Exception):
    """The host answered a request with an ``error`` reply (or not at all)."""

    def __init__(self, code: str, message: str, field: str | None = None) -> None:
        super().__init__(message)
        self.code = code
        self.message = message
        self.field = field

    def page_error(self, request: str, **fields: Any) -> dict[str, Any]:
        """The page's ``error`` message for this refusal of its ``request``.

        ``fields``: which one was refused (e.g. ``capture``), or another ``message``.
        """
        base = {"type": "error", "request": request, "code": self.code}
        return {**base, "message": self.message, "field": self.field, **fields}


class HostLink:
    """An async request/reply channel to the host over a DEALER socket."""

    def __init__(
        self,
        context: zmq.asyncio.Context,
        endpoint: str,
        *,
        timeout: float = 30.0,
        curve: Any = None,
        on_broadcast: Callable[[dict[str, Any]], None] | None = None,
    ) -> None:
        self.endpoint = endpoint
        self.timeout = timeout
        self._socket = context.socket(zmq.DEALER)
        self._socket.setsockopt(zmq.LINGER, 0)
        if curve is not None:
            apply_client(self._socket, curve)
        self._socket.connect(endpoint)
        self._ids = itertools.count(1)
        self._waiting: dict[int, asyncio.Future[Reply]] = {}
        #: Called with the header of each service-wide message (``id`` None).
        self.on_broadcast = on_broadcast
        self._reader: asyncio.Task[None] | None = None
        self._closed = False
        self._subscription: int | None = None
        self._on_frame: Callable[[dict[str, Any], bytes | None], None] | None = None

    async def request(
        self,
        kind: str,
        t: float | None = None,
        *,
        _rid: int | None = None,
        _timeout: float | None = None,
        **body: Any,
    ) -> Reply:
        """Send one request and wait for its reply, both within ``timeout`` (or ``_timeout``).

        Raises :class:`HostError` for an ``error`` reply or a timeout. The send
        is inside the deadline too: a DEALER with no host connected, or with
        its queue full, blocks on send, and a stalled host must not hang the
        session that asked.
        """
        if self._closed:
            raise HostError("closed", "the connection to the host is closed")
        if self._reader is None:
            self._reader = asyncio.create_task(self._read_loop())
        rid = next(self._ids) if _rid is None else _rid
        fut: asyncio.Future[Reply] = asyncio.get_running_loop().create_future()
        self._waiting[rid] = fut
        message = protocol.make_request(kind, id=rid, t=t, **body)

        async def exchange() -> Reply:
            await self._socket.send_multipart(message)
            return await fut

        limit = self.timeout if _timeout is None else _timeout
        try:
            header, pixels = await asyncio.wait_for(exchange(), limit)
        except TimeoutError:
            raise HostError(
                "timeout",
                f"the host at {self.endpoint} did not answer {kind!r} within {limit:g} s",
            ) from None
        finally:
            self._waiting.pop(rid, None)
        if header.get("type") == protocol.ERROR:
            raise HostError(
                str(header.get("code", "error")),
                str(header.get("message", "the host reported an error")),
                header.get("field"),
            )
        return header, pixels

    async def subscribe(
        self, on_frame: Callable[[dict[str, Any], bytes | None], None], **body: Any
    ) -> dict[str, Any]:
        """Subscribe (``body``: encoding, quality, draft_encoding, ...); the ``ok`` reply.

        Every frame the host pushes afterwards goes to ``on_frame(header, pixels)``.
        """
        rid = next(self._ids)
        self._subscription, self._on_frame = rid, on_frame
        try:
            header, _ = await self.request(protocol.SUBSCRIBE, _rid=rid, **body)
        except HostError:
            self._subscription = self._on_frame = None
            raise
        return header

    async def _read_loop(self) -> None:
        while True:
            try:
                frames = await self._socket.recv_multipart(copy=True)
            except (zmq.ZMQError, asyncio.CancelledError):
                return
            try:
                header, pixels = protocol.parse_reply(frames)
            except protocol.ProtocolError as exc:
                log.warning("dropping a malformed reply from the host: %s", exc.message)
                continue
            rid = header.get("id")
            if (
                rid is not None
                and rid == self._subscription
                and header.get("type") == protocol.FRAME
                and self._on_frame is not None
            ):
                self._on_frame(header, pixels)
                continue
            fut = self._waiting.get(rid) if isinstance(rid, int) else None
            if fut is not None and not fut.done():
                fut.set_result((header, pixels))
            elif rid is None and self.on_broadcast is not None:
                self.on_broadcast(header)
            # else: a late reply to a request that timed out; drop it.

    async def close(self) -> None:
        """Stop the reader and close the socket (idempotent)."""
        if self._closed:
            return
        self._closed = True
        if self._reader is not None:
            self._reader.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._reader
        for fut in self._waiting.values():
            if not fut.done():
                fut.set_exception(HostError("closed", "the connection to the host closed"))
        self._socket.close(linger=0)

    async def __aenter__(self) -> HostLink:
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.close()

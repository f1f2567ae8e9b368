"""One browser session: page messages in, coalesced host requests, frames out.

Streaming rule (newest frame wins): at most one frame is on its way to the
page (the page acks each frame once drawn). Inputs that arrive meanwhile only
overwrite the pending view/style (:mod:`cluster.web.inputs`), so a burst of
drags becomes one update at the newest state instead of a queue of stale
frames.

Frames: at the page's first inputs the session subscribes to the host's
frames, stills at the full JPEG quality and drafts at the draft quality. The
host decides what to render (drafts while updates keep coming, then the
still's refinement passes) and pushes each frame; the session forwards the
newest one whenever the page has acked the last. A page ``still`` message is
answered once the final still is on its way. The messages themselves are
:mod:`cluster.web.messages`'s.

Other clients: the state is shared, so the session watches the host's state
version. It knows every version its own updates produced; a version it did
not produce (seen in a frame, in a reply that skipped a number, or in a
``stats`` poll while the page is idle) means another client changed the
state. The session then asks the host for ``hello`` and sends the page
``{"type": "state", "view", "style", "version"}``; the subscription brings
the frames of that version. A version in which only the view's ``time``
moved (a time series playing, a seek) needs no ``state``: each frame's
``step`` says what it shows (:mod:`cluster.web.playback`).
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import time
from typing import Any

from aiohttp import WSMsgType, web

from cluster.protocol import messages as protocol
from cluster.style.session import VolumeId
from cluster.web.frames import InputLedger, JpegSettings, quality_fields
from cluster.web.hostlink import HostError, HostLink
from cluster.web.inputs import PendingInputs, StyleOp
from cluster.web.messages import PageError, pack_frame, page_hello, parse_page_message
from cluster.web.metrics import Metrics
from cluster.web.playback import PagePlayback, only_time_moved
from cluster.web.sessions import PageCaptures, session_input
from cluster.web.spheres import PageSpheres
from cluster.web.startup import wait_until_ready
from cluster.web.thumbnails import PageThumbnails, ThumbnailCache

log = logging.getLogger(__name__)

#: How long the gateway waits for the page to ack a frame before sending the
#: next one anyway (a page that lost a message must not stall forever).
ACK_TIMEOUT_S = 2.0
#: Seconds between ``stats`` polls of the host's state version (to notice
#: other clients' changes while this page sends nothing).
POLL_S = 1.0


def _version(header: dict[str, Any]) -> int | None:
    """The state version in a host reply, or None when it carries none."""
    v = header.get("version")
    return v if isinstance(v, int) and not isinstance(v, bool) else None


class Session:
    """Bridges one WebSocket to one host connection until either side closes."""

    def __init__(
        self,
        ws: web.WebSocketResponse,
        link: HostLink,
        metrics: Metrics,
        *,
        jpeg: JpegSettings,
        presets: list[str],
        thumbnails: ThumbnailCache | None = None,
    ) -> None:
        self.ws = ws
        self.link = link
        self.metrics = metrics
        self.jpeg = jpeg
        self.presets = presets
        self._send_lock = asyncio.Lock()
        self._wake = asyncio.Event()
        self._acked = asyncio.Event()
        self._acked.set()
        self._sent_seq = 0
        self._pending = PendingInputs()  # overwritten by newer inputs until taken
        # Host transactions (a batch of inputs, a poll) one at a time, so the
        # version bookkeeping below sees every reply in order.
        self._host_lock = asyncio.Lock()
        self._known_version: int | None = None  # newest version this session accounts for
        self._stale = False  # another client changed the state; the page needs it
        self._check = asyncio.Event()
        self._poll_failed = False
        self.poll_s = POLL_S
        # The newest frame from the host not yet sent to the page.
        self._subscribed = False
        self._newest: tuple[dict[str, Any], bytes | None] | None = None
        self._newest_ready = asyncio.Event()
        self._ledger = InputLedger()
        self._still_n: Any = None  # a page 'still' waiting for the final still
        self._final_version: int | None = None  # version of the last final still sent
        self._volume: VolumeId | None = None  # the served volume (sessions are fitted to it)
        self._seen: tuple[Any, Any] = (None, None)  # the host's view and style the page has
        self._player = PagePlayback(link, self.send_json, self._host_lock, self._note_version)
        self._captures = PageCaptures(link, self.send_json, self.send_bytes)
        self._thumbs = PageThumbnails(link, self.send_json, thumbnails or ThumbnailCache(), presets)
        # Page messages with work of their own beside the inputs, by type.
        self._helpers: dict[str, Any] = {"thumbnails": self._thumbs, "capture": self._captures}
        self._helpers |= {"play": self._player, "sphere": PageSpheres(link, self.send_json)}

    # ------------------------------------------------------------ sending
    async def send_json(self, msg: dict[str, Any]) -> None:
        if self.ws.closed:
            return
        async with self._send_lock:
            with contextlib.suppress(ConnectionResetError):
                await self.ws.send_str(json.dumps(msg, separators=(",", ":")))

    async def send_bytes(self, data: bytes) -> None:
        if self.ws.closed:
            return
        async with self._send_lock:
            with contextlib.suppress(ConnectionResetError):
                await self.ws.send_bytes(data)

    async def send_error(
        self, message: str, request: str | None, code: str = "error", field: str | None = None
    ) -> None:
        await self.send_json(
            {"type": "error", "request": request, "code": code, "message": message, "field": field}
        )

    def on_host_broadcast(self, header: dict[str, Any]) -> None:
        """Service-wide messages (id None) from the host: forward errors to the page."""
        if header.get("type") == protocol.ERROR:
            code = str(header.get("code"))
            fatal = code in (protocol.E_WORKER, protocol.E_SHUTDOWN)
            msg = {
                "type": "error",
                "request": None,
                "code": code,
                "message": str(header.get("message", "")),
                "fatal": fatal,
            }
            asyncio.get_running_loop().create_task(self.send_json(msg))

    # ------------------------------------------------------------ main
    async def run(self) -> None:
        await self.send_json({"type": "status", "message": f"connecting to {self.link.endpoint}"})
        try:  # a starting host answers at once: the page shows its progress meanwhile
            hello = await wait_until_ready(self.link, self.send_json, lambda: self.ws.closed)
        except HostError as exc:
            self.metrics.host_errors += 1
            await self.send_error(exc.message, "hello", exc.code)
            return
        if hello is None:
            return
        await self.send_json(page_hello(hello, self.presets, self.jpeg.full, self.jpeg.draft))
        self._known_version = _version(hello)
        self._seen = (hello.get("view"), hello.get("style"))
        self._player.seen(hello)
        with contextlib.suppress(KeyError, TypeError, ValueError):
            self._volume = VolumeId.of(hello.get("volume") or {})
        # Subscribed at the page's first inputs (it sends its size and a 'still'
        # right after the hello), so the first pushed frame already shows them.
        tasks = [
            asyncio.create_task(self._frame_loop()),
            asyncio.create_task(self._watch_loop()),
            asyncio.create_task(self._push_loop()),
        ]
        try:
            await self._read_page()
        finally:
            for helper in self._helpers.values():
                await helper.close()
            for task in tasks:
                task.cancel()
            for task in tasks:
                with contextlib.suppress(asyncio.CancelledError):
                    await task

    async def _read_page(self) -> None:
        async for raw in self.ws:
            if raw.type == WSMsgType.TEXT:
                try:
                    msg = parse_page_message(raw.data)
                    if msg["type"] == "session":
                        msg = {**msg, **session_input(msg, self._volume, self._player.steps)}
                except PageError as exc:
                    await self.send_error(str(exc), exc.request, "bad_message", exc.field)
                    if exc.input_n is not None:  # answered: refused whole, nothing applied
                        await self.send_json({"type": "done", "input_n": exc.input_n})
                    continue
                self._take(msg)
            elif raw.type == WSMsgType.BINARY:
                await self.send_error("the page sends JSON text, not binary", "message")
            elif raw.type == WSMsgType.ERROR:
                log.info("websocket closed with %s", self.ws.exception())
                return

    def _take(self, msg: dict[str, Any]) -> None:
        kind = msg["type"]
        if kind == "ack":
            if msg.get("seq") == self._sent_seq:
                self._acked.set()
            return
        if kind == "latency":
            self.metrics.add_latency(msg["samples"])
            return
        if kind in self._helpers:
            self._helpers[kind].start(msg)
            return
        self.metrics.inputs += 1
        if self._pending.add(msg):
            self.metrics.inputs_coalesced += 1
        self._wake.set()

    async def _frame_loop(self) -> None:
        while True:
            await self._wake.wait()
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(self._acked.wait(), ACK_TIMEOUT_S)
            self._wake.clear()
            batch = self._pending.take()
            if batch.empty:
                continue
            async with self._host_lock:
                changed = False
                for op in batch.styles:
                    changed |= await self._apply_style(op)
                if batch.view is not None:
                    changed |= await self._apply_view(batch.view, batch.view_patch)
                if batch.session is not None:  # the page adopts the view and style just sent
                    await self.send_json({"type": "session", "ok": changed, **batch.session})
                if self._subscribed or await self._subscribe():
                    await self._after_inputs(changed, batch.still, batch.t, batch.n)
                else:
                    # Handled (the page has the error); no frame will show them.
                    await self.send_json({"type": "done", "input_n": batch.n})

    # ------------------------------------------------------------ pushed frames
    async def _subscribe(self) -> bool:
        """Subscribe to the host's frames; on failure the next inputs try again."""
        try:
            await self.link.subscribe(
                self._on_pushed,
                encoding="jpeg",
                quality=self.jpeg.full,
                draft_encoding="jpeg",
                draft_quality=self.jpeg.draft,
            )
        except HostError as exc:
            self.metrics.host_errors += 1
            await self.send_error(exc.message, "subscribe", exc.code, exc.field)
            return False
        self._subscribed = True
        return True

    async def _after_inputs(self, changed: bool, still: bool, t: float | None, n: Any) -> None:
        """The host will push the frames; note what they will show."""
        if changed and self._known_version is not None:
            self._ledger.record(self._known_version, n, t)
            return
        newest = self._known_version or 0
        if still and (self._final_version is None or self._final_version < newest):
            self._still_n = n  # answered when the final still of the newest version goes out
            return
        await self.send_json({"type": "done", "input_n": n})

    def _on_pushed(self, header: dict[str, Any], pixels: bytes | None) -> None:
        if self._newest is not None:
            self.metrics.frames_superseded += 1  # the page never sees the one replaced
        self._newest = (header, pixels)
        self._newest_ready.set()

    async def _push_loop(self) -> None:
        while True:
            await self._newest_ready.wait()
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(self._acked.wait(), ACK_TIMEOUT_S)
            self._newest_ready.clear()
            item, self._newest = self._newest, None
            if item is None:
                continue
            header, pixels = item
            # Under the host lock: the versions of the inputs applied so far are recorded.
            async with self._host_lock:
                version = _version(header)  # playback's next step: accounted for, no hello
                self._note_version(version, own=self._player.advanced(header, self._known_version))
                n, t = self._ledger.take(version) if version is not None else (None, None)
                fields = quality_fields(header)
                if (
                    fields["final"]
                    and version is not None
                    and version >= (self._known_version or 0)
                ):
                    self._final_version = version
                    if self._still_n is not None:
                        n = self._still_n if n is None else max(n, self._still_n)
                        self._still_n = None
            await self._forward(header, pixels, fields, t, n, time.perf_counter())

    # ------------------------------------------------------------ other clients
    def _note_version(self, version: int | None, *, own: bool) -> None:
        """Account for a state version seen in a reply (``own``: our update's)."""
        if version is None:
            return
        known = self._known_version
        if known is None:
            self._known_version = version
            return
        if own:
            # Each accepted update adds one; a larger step means another
            # client's update landed in between.
            if version != known + 1:
                self._mark_stale()
            self._known_version = max(known, version)
        elif version > known:
            self._mark_stale()

    def _mark_stale(self) -> None:
        self._stale = True
        self._check.set()

    async def _watch_loop(self) -> None:
        """Poll the host's version while idle; refresh the page when stale."""
        while True:
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(self._check.wait(), self.poll_s)
            self._check.clear()
            async with self._host_lock:
                try:
                    if not self._stale:
                        reply, _ = await self.link.request(protocol.STATS)
                        self._note_version(_version(reply), own=False)
                        await self._player.observe(reply.get("playback"))
                    if self._stale:
                        await self._refresh_page()
                except HostError as exc:
                    if not self._poll_failed:  # once per outage, not once a second
                        self.metrics.host_errors += 1
                        await self.send_error(exc.message, "state", exc.code, exc.field)
                    self._poll_failed = True
                    continue
                self._poll_failed = False

    async def _refresh_page(self) -> None:
        """Send the page the host's current view and style (set by someone else)."""
        hello, _ = await self.link.request(protocol.HELLO)
        self._stale = False
        version = _version(hello)
        self._known_version = version
        view, style = hello.get("view"), hello.get("style")
        await self._player.observe(hello.get("playback"))
        if only_time_moved(self._seen, view, style):
            return  # playback's step (or a seek): the frames say which step they show
        self._seen = (view, style)
        await self.send_json(
            {
                "type": "state",
                "view": hello.get("view"),
                "style": hello.get("style"),
                "version": version,
            }
        )

    # ------------------------------------------------------------ host requests
    async def _apply_style(self, op: StyleOp) -> bool:
        kind, value, patch, sid = op.kind, op.value, op.patch, op.sid
        doc = f"preset:{value}" if kind == "preset" else value
        try:
            reply, _ = await self.link.request(protocol.SET_STYLE, style=doc, patch=patch)
        except HostError as exc:
            self.metrics.host_errors += 1
            await self.send_error(
                exc.message, "preset" if kind == "preset" else "style", exc.code, exc.field
            )
            return False
        self._note_version(_version(reply), own=True)
        self._seen = (self._seen[0], reply.get("style"))
        await self.send_json(
            {
                "type": "style",
                "style": reply.get("style"),
                "version": reply.get("version"),
                "source": kind,
                "sid": sid,
            }
        )
        return True

    async def _apply_view(self, view: dict[str, Any], patch: bool = False) -> bool:
        try:
            reply, _ = await self.link.request(protocol.SET_VIEW, view=view, patch=patch)
        except HostError as exc:
            self.metrics.host_errors += 1
            await self.send_error(exc.message, "view", exc.code, exc.field)
            return False
        self._note_version(_version(reply), own=True)
        self._seen = (reply.get("view"), self._seen[1])
        await self.send_json(
            {"type": "view", "view": reply.get("view"), "version": reply.get("version")}
        )
        return True

    async def _forward(
        self,
        header: dict[str, Any],
        pixels: bytes | None,
        fields: dict[str, Any],
        t: float | None,
        n: Any,
        start: float,
    ) -> None:
        """Send one host frame to the page (a binary message); the next waits for its ack."""
        self._sent_seq += 1
        out = {
            "seq": self._sent_seq,
            "host_seq": header.get("seq"),
            "version": header.get("version"),
            "step": header.get("step", 0),
            "width": header.get("width"),
            "height": header.get("height"),
            "encoding": header.get("encoding"),
            "bytes": header.get("bytes", len(pixels or b"")),
            "quality": header.get("quality"),
            **fields,
            "input_t": t,
            "input_n": n,
            "fps": header.get("fps"),
            "stats": header.get("stats", {}),
            "gateway_ms": round((time.perf_counter() - start) * 1000.0, 3),
        }
        self._acked.clear()
        self.metrics.frames_sent += 1
        self.metrics.frames_draft += int(fields["draft"])
        if self.ws.closed:
            return
        async with self._send_lock:
            with contextlib.suppress(ConnectionResetError):
                await self.ws.send_bytes(pack_frame(out, pixels or b""))

"""The messages between the page and the gateway (``docs/web.md`` describes them).

Page -> gateway messages are JSON text::

    {"type": "view",    "view": {...}, "patch": false, "t": ms, "draft": true}
    {"type": "style",   "style": {...}, "patch": false, "t": ms, "draft": false, "sid": n}
    {"type": "preset",  "name": "tone", "t": ms}
    {"type": "still",   "t": ms}            # the final still of the current state
    {"type": "ack",     "seq": n}           # frame n is on screen
    {"type": "latency", "samples": [ms, ...]}
    {"type": "session", "session": {...}, "origin": "file s.json"}   # load a session
    {"type": "capture", "id": k, "view": {...}, "style": {...}}     # a PNG still of them
    {"type": "thumbnails", "size": 96}      # a picture of each preset (cluster.web.thumbnails)
    {"type": "play", "playing": true, "rate": 10, "mode": "steps", "loop": true, "steps": [0, 9]}
    {"type": "sphere", "id": k, "png": "<base64>"}  # a lit sphere's PNG (cluster.web.spheres)

Every input may carry ``n``, the page's counter of its inputs; frames echo the
newest ``n`` they include as ``input_n``, and a batch of inputs that yields no
frame (e.g. a rejected style) is answered by ``{"type": "done", "input_n": n}``.

Gateway -> page: JSON ``hello`` / ``state`` / ``style`` / ``view`` / ``error`` /
``status`` / ``done`` / ``playback`` messages, and binary frames (:func:`pack_frame`): a
little-endian uint32 header length, that many bytes of JSON header, then the
image file (JPEG).

The host side of the gateway speaks ``cluster.protocol.messages`` instead.
"""

from __future__ import annotations

import json
import math
import struct
from typing import Any

from cluster.protocol.errors import ProtocolError
from cluster.protocol.playback import PLAY, play_request
from cluster.web import spheres, thumbnails

#: Largest page message accepted (a style document is a few KiB).
MAX_PAGE_MESSAGE = 256 * 1024
PAGE_TYPES = (
    "view",
    "style",
    "preset",
    "still",
    "ack",
    "latency",
    "session",
    "capture",
    "thumbnails",
    PLAY,
    spheres.REQUEST,
)


class PageError(Exception):
    """A page message that the gateway cannot use; reported back to the page.

    ``request`` is what the page's error line says was refused; ``input_n`` the
    refused input's number, when the page waits for an answer to it; ``field``
    the field at fault, when one is.
    """

    def __init__(
        self,
        message: str,
        request: str = "message",
        input_n: int | None = None,
        field: str | None = None,
    ) -> None:
        super().__init__(message)
        self.request = request
        self.input_n = input_n
        self.field = field


def timestamp(msg: dict[str, Any]) -> float | None:
    """The message's ``t`` (page clock, ms), or None; :class:`PageError` if not a number."""
    t = msg.get("t")
    if t is None:
        return None
    if isinstance(t, bool) or not isinstance(t, int | float) or not math.isfinite(t):
        raise PageError(f"'t' must be a finite number, got {t!r}")
    return float(t)


def input_number(msg: dict[str, Any]) -> int | None:
    """The message's ``n`` (the page's input counter) when it is an integer."""
    n = msg.get("n")
    return n if isinstance(n, int) and not isinstance(n, bool) else None


def thumbnail_size(size: Any) -> int:
    """The side of the preset thumbnails a page asks for; :class:`PageError` if out of range."""
    lo, hi = thumbnails.MIN_SIZE, thumbnails.MAX_SIZE
    if isinstance(size, bool) or not isinstance(size, int) or not lo <= size <= hi:
        raise PageError(f"thumbnail size must be an integer in [{lo}, {hi}], got {size!r:.40}")
    return size


def play_fields(msg: dict[str, Any]) -> dict[str, Any]:
    """The host ``play`` request's fields of a page ``play`` message (only those it gave).

    Checked by the protocol's own validator, so the page hears of a bad value
    before the host does; :class:`PageError` names the field.
    """
    try:
        body = play_request(msg)
    except ProtocolError as exc:
        raise PageError(exc.message, PLAY, field=exc.field) from None
    if body["steps"] is not None:
        body["steps"] = list(body["steps"])
    return {k: v for k, v in body.items() if v is not None}


def parse_page_message(text: str) -> dict[str, Any]:
    """Decode and shape-check one page message; :class:`PageError` names the problem."""
    if len(text) > MAX_PAGE_MESSAGE:
        raise PageError(f"message is {len(text)} characters, more than {MAX_PAGE_MESSAGE}")
    try:
        msg = json.loads(text)
    except json.JSONDecodeError as exc:
        raise PageError(f"message is not JSON: {exc.msg} at character {exc.pos}") from None
    if not isinstance(msg, dict):
        raise PageError(f"message must be a JSON object, got {type(msg).__name__}")
    kind = msg.get("type")
    if kind not in PAGE_TYPES:
        raise PageError(f"unknown message type {kind!r}; known: {', '.join(PAGE_TYPES)}")
    timestamp(msg)
    if kind == "view" and not isinstance(msg.get("view"), dict):
        raise PageError("a 'view' message needs an object field 'view'")
    if kind == "style" and not isinstance(msg.get("style"), dict):
        raise PageError("a 'style' message needs an object field 'style'")
    if kind in ("view", "style") and not isinstance(msg.get("patch", False), bool):
        raise PageError(f"'patch' must be true or false, got {msg.get('patch')!r}")
    if kind == "preset" and not isinstance(msg.get("name"), str):
        raise PageError("a 'preset' message needs a string field 'name'")
    if kind == "thumbnails":
        msg["size"] = thumbnail_size(msg.get("size", thumbnails.DEFAULT_SIZE))
    if kind == "latency" and not isinstance(msg.get("samples"), list):
        raise PageError("a 'latency' message needs a list field 'samples'")
    if kind == "session" and not isinstance(msg.get("session"), dict):
        raise PageError("a 'session' message needs an object field 'session'", "session")
    if kind == PLAY:
        msg["play"] = play_fields(msg)
    if kind == spheres.REQUEST:
        try:
            msg["png_bytes"] = spheres.png_bytes(msg)
        except ValueError as exc:
            raise PageError(str(exc), spheres.REQUEST, field="png") from None
    if kind == "capture":
        for key in ("view", "style"):
            if not isinstance(msg.get(key), dict):
                raise PageError(f"a 'capture' message needs an object field '{key}'", "capture")
    return msg


def page_hello(
    hello: dict[str, Any], presets: list[str], full: int, draft: int | str
) -> dict[str, Any]:
    """The page's ``hello``: the host's volume, view, style, playback ... and the qualities."""
    fields = ("server", "workers", "strategy", "version")
    out: dict[str, Any] = {"type": "hello", **{k: hello.get(k) for k in fields}}
    for key in ("volume", "view", "style"):
        out[key] = hello.get(key, {})
    out["playback"] = hello.get("playback")
    out["presets"] = presets
    out["quality"] = {"full": full, "draft": draft}
    return out


def pack_frame(header: dict[str, Any], pixels: bytes) -> bytes:
    """Binary WebSocket message of one frame: ``<u32 len><JSON header><image>``."""
    head = json.dumps(header, separators=(",", ":")).encode()
    return struct.pack("<I", len(head)) + head + bytes(pixels)

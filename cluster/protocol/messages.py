"""Wire protocol between the host (rank 0) and its clients, version 1.

Every message is a ZeroMQ multipart message. Clients use a DEALER socket
connected to the host's ROUTER, so the host sees ``[identity, header, ...]``
and clients see ``[header, ...]`` (an empty delimiter frame, as REQ sockets
send, is tolerated and skipped on both sides).

- frame 1, the **header**: a msgpack map (str keys, ``use_bin_type``).
- frame 2, only in ``frame`` replies: the **pixels** (JPEG or PNG file
  bytes, or raw RGB8 rows, row 0 = top, shape ``[h, w, 3]`` in the header).

Requests carry ``type``, a client-chosen ``id`` (int or str, echoed in the
reply), optionally ``v`` (protocol version; a mismatch is an error) and
``t`` (a client timestamp, opaque number, echoed in frames). The full list of
fields is in ``docs/protocol.md``; this module is the one place that defines
and validates them. It is pure Python + msgpack: both the host front and the
clients use it, neither needs the other.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import msgpack

# Re-exported: clients write messages.E_BAD_VALUE, messages.ProtocolError.
from cluster.protocol.errors import (  # noqa: F401
    E_BAD_MESSAGE,
    E_BAD_STYLE,
    E_BAD_VALUE,
    E_BAD_VIEW,
    E_EVICTED,
    E_INTERNAL,
    E_NOT_READY,
    E_SHUTDOWN,
    E_UNKNOWN_REQUEST,
    E_VERSION,
    E_WORKER,
    ERROR_CODES,
    MAX_QUOTE_CHARS,
    ProtocolError,
    quote,
)
from cluster.protocol.playback import PLAY, play_request
from cluster.protocol.quality import AUTO, Quality, render_request
from cluster.protocol.uploads import UPLOAD_SPHERE, upload_request

PROTOCOL_VERSION = 1
DEFAULT_BIND = "tcp://127.0.0.1:5555"

#: Largest header the host accepts (style documents are a few KiB).
MAX_HEADER_BYTES = 1 << 20
#: Longest accepted request id when it is a string.
MAX_ID_CHARS = 128
#: Deepest nesting of maps/arrays inside a request header (a style document
#: is 5 deep: ``sets[0].transfer.points[0][0]``). Deeper data is refused here,
#: before the merge patch or the style validator could recurse into it.
MAX_DEPTH = 12
#: Most maps, arrays and scalars in one request header (a full style with 8
#: sets of 256 control points each is about 20,000).
MAX_NODES = 100_000

# Request types (client -> host).
HELLO = "hello"
SET_VIEW = "set_view"
SET_STYLE = "set_style"
FRAME = "frame"
SUBSCRIBE = "subscribe"
UNSUBSCRIBE = "unsubscribe"
STATS = "stats"
REQUEST_TYPES = (
    HELLO, SET_VIEW, SET_STYLE, FRAME, SUBSCRIBE, UNSUBSCRIBE, STATS, PLAY, UPLOAD_SPHERE
)  # fmt: skip

# Reply types (host -> client). ``hello``, ``frame`` and ``stats`` answer the
# request of the same name; ``ok`` answers set_view / set_style / subscribe /
# unsubscribe / play / upload_sphere; ``error`` answers anything that failed
# (or, with ``id`` None, announces a service failure to every connected client).
OK = "ok"
ERROR = "error"
REPLY_TYPES = (HELLO, OK, FRAME, STATS, ERROR)

ENCODINGS = ("jpeg", "png", "raw")
DEFAULT_ENCODING = "jpeg"
DEFAULT_QUALITY = 85

#: Render qualities (``render.quality`` of frame requests and frame headers).
DRAFT = "draft"
STILL = "still"
RENDER_QUALITIES = (DRAFT, STILL)

#: Per-frame stage names in the ``stats`` breakdown (seconds, except
#: ``bytes_sent``). Compositing adds ``swap_0``, ``swap_1``, ... (one per
#: round) and possibly other keys; clients must accept unknown stage names.
STAGES = ("palette", "render", "readback", "compose", "gather", "encode", "send")


@dataclass
class ClientRequest:
    """A validated request. ``body`` holds the type-specific fields."""

    type: str
    id: int | str | None
    t: float | int | None = None
    body: dict[str, Any] = field(default_factory=dict)


# ---------------------------------------------------------------- packing


def pack(header: dict[str, Any]) -> bytes:
    """Encode one header map."""
    return msgpack.packb(header, use_bin_type=True)


def unpack(data: bytes) -> dict[str, Any]:
    """Decode one header map; :class:`ProtocolError` when it is not one."""
    if len(data) > MAX_HEADER_BYTES:
        raise ProtocolError(
            E_BAD_MESSAGE, f"header is {len(data)} bytes, more than {MAX_HEADER_BYTES}"
        )
    try:
        obj = msgpack.unpackb(bytes(data), raw=False, strict_map_key=True)
    except Exception as exc:  # msgpack raises several unrelated types
        raise ProtocolError(E_BAD_MESSAGE, f"header is not valid msgpack: {exc}") from None
    if not isinstance(obj, dict):
        raise ProtocolError(
            E_BAD_MESSAGE, f"header must be a msgpack map, got {type(obj).__name__}"
        )
    return obj


def check_structure(obj: Any, max_depth: int = MAX_DEPTH, max_nodes: int = MAX_NODES) -> None:
    """Refuse data nested deeper than ``max_depth`` or with more than ``max_nodes`` items.

    Iterative, so hostile input cannot exhaust the Python stack here.
    """
    todo: list[tuple[Any, int]] = [(obj, 0)]
    nodes = 0
    while todo:
        item, depth = todo.pop()
        nodes += 1
        if nodes > max_nodes:
            raise ProtocolError(E_BAD_MESSAGE, f"header has more than {max_nodes} items")
        if isinstance(item, dict):
            children: Any = item.values()
        elif isinstance(item, list | tuple):
            children = item
        else:
            continue
        if depth >= max_depth:
            raise ProtocolError(E_BAD_MESSAGE, f"header is nested deeper than {max_depth} levels")
        todo.extend((child, depth + 1) for child in children)


def _strip_delimiter(frames: list[bytes]) -> list[bytes]:
    if frames and len(frames[0]) == 0:
        return list(frames[1:])
    return list(frames)


# ---------------------------------------------------------------- requests


def make_request(
    type: str, id: int | str | None = None, t: float | None = None, **body: Any
) -> list[bytes]:
    """Frames of one request (for clients); ``body`` fields go into the header."""
    header: dict[str, Any] = {"type": type, "id": id, "v": PROTOCOL_VERSION}
    if t is not None:
        header["t"] = t
    header.update(body)
    return [pack(header)]


def _number(value: Any) -> bool:
    return (
        isinstance(value, int | float)
        and not isinstance(value, bool)
        and math.isfinite(float(value))
    )


def _peek_id(header: dict[str, Any]) -> int | str | None:
    rid = header.get("id")
    if isinstance(rid, bool) or not isinstance(rid, int | str):
        return None
    if isinstance(rid, str) and len(rid) > MAX_ID_CHARS:
        return None
    return rid


def request_id_of(frames: list[bytes]) -> int | str | None:
    """Best-effort request id of a possibly invalid request (for error replies)."""
    try:
        return _peek_id(unpack(_strip_delimiter(frames)[0]))
    except (ProtocolError, IndexError):
        return None


def _encoding(header: dict[str, Any], prefix: str, encoding: str, quality: int) -> tuple:
    """``PREFIXencoding`` and ``PREFIXquality`` of a request (defaults: ``encoding``, ``quality``).

    A draft quality may also be ``"auto"``: the host picks it per draft from its
    pixel count (``cluster.protocol.quality.draft_jpeg_quality``).
    """
    enc = header.get(f"{prefix}encoding", encoding)
    if enc not in ENCODINGS:
        raise ProtocolError(
            E_BAD_VALUE,
            f"{prefix}encoding must be one of {', '.join(ENCODINGS)}, got {quote(enc)}",
            f"{prefix}encoding",
        )
    q = header.get(f"{prefix}quality", quality)
    auto = prefix == "draft_" and q == AUTO
    if not auto and (isinstance(q, bool) or not isinstance(q, int) or not 1 <= q <= 100):
        also = " or 'auto'" if prefix else ""
        raise ProtocolError(
            E_BAD_VALUE,
            f"{prefix}quality must be an integer in [1, 100]{also}, got {quote(q)}",
            f"{prefix}quality",
        )
    return enc, q


def _encoding_fields(header: dict[str, Any]) -> dict[str, Any]:
    encoding, quality = _encoding(header, "", DEFAULT_ENCODING, DEFAULT_QUALITY)
    return {"encoding": encoding, "quality": quality}


def _draft_encoding_fields(header: dict[str, Any], still: dict[str, Any]) -> dict[str, Any]:
    """``draft_encoding`` / ``draft_quality`` of a subscription (default: the still's)."""
    encoding, quality = _encoding(header, "draft_", still["encoding"], still["quality"])
    return {"draft_encoding": encoding, "draft_quality": quality}


def _patch_flag(header: dict[str, Any]) -> bool:
    patch = header.get("patch", False)
    if not isinstance(patch, bool):
        raise ProtocolError(
            E_BAD_MESSAGE, f"patch must be true or false, got {quote(patch)}", "patch"
        )
    return patch


def _style_doc(style: Any, kind: str) -> dict[str, Any] | str:
    """A request's ``style``: a map, or the string ``"preset:NAME"``."""
    if isinstance(style, str):
        if not style.startswith("preset:") or len(style) > MAX_ID_CHARS:
            raise ProtocolError(
                E_BAD_STYLE, f"style as a string must be 'preset:NAME', got {quote(style)}", "style"
            )
    elif not isinstance(style, dict):
        raise ProtocolError(
            E_BAD_MESSAGE, f"{kind} needs a field 'style' (a map or 'preset:NAME')", "style"
        )
    return style


def _override_field(header: dict[str, Any], render: dict[str, Any]) -> dict[str, Any]:
    """``style`` / ``view`` of a frame request: a still of those, the shared state untouched.

    ``style`` is a whole document or ``"preset:NAME"``; ``view`` a merge patch
    over the current view (e.g. ``{"size": [96, 96]}``).
    """
    out: dict[str, Any] = {}
    if "style" in header:
        out["style"] = _style_doc(header["style"], "frame")
    if "view" in header:
        if not isinstance(header["view"], dict):
            raise ProtocolError(
                E_BAD_MESSAGE, f"frame's view must be a map, got {quote(header['view'])}", "view"
            )
        out["view"] = header["view"]
    if out and render["quality"] != STILL:
        raise ProtocolError(
            E_BAD_VALUE,
            "a frame of its own style or view is a still (render.quality 'still')",
            "render.quality",
        )
    return out


def parse_request(frames: list[bytes]) -> ClientRequest:
    """Validate the frames of one request (identity already removed).

    Raises :class:`ProtocolError` naming the problem. Documents (view, style)
    are only checked for shape here; their content is validated by
    ``cluster.style`` on the host before it touches the shared state.
    """
    frames = _strip_delimiter(frames)
    if len(frames) != 1:
        raise ProtocolError(
            E_BAD_MESSAGE, f"a request is exactly one header frame, got {len(frames)} frames"
        )
    header = unpack(frames[0])
    check_structure(header)
    rid = header.get("id")
    if rid is not None and _peek_id(header) is None:
        raise ProtocolError(
            E_BAD_MESSAGE,
            f"id must be an integer or a string of at most {MAX_ID_CHARS} characters",
            "id",
        )
    version = header.get("v", PROTOCOL_VERSION)
    if version != PROTOCOL_VERSION:
        raise ProtocolError(
            E_VERSION,
            f"protocol version {quote(version)} not supported, host speaks {PROTOCOL_VERSION}",
        )
    kind = header.get("type")
    if not isinstance(kind, str):
        raise ProtocolError(E_BAD_MESSAGE, "request has no string field 'type'", "type")
    if kind not in REQUEST_TYPES:
        raise ProtocolError(
            E_UNKNOWN_REQUEST,
            f"unknown request type {quote(kind)}; known: {', '.join(REQUEST_TYPES)}",
            "type",
        )
    t = header.get("t")
    if t is not None and not _number(t):
        raise ProtocolError(E_BAD_MESSAGE, f"t must be a finite number, got {quote(t)}", "t")

    body: dict[str, Any] = {}
    if kind == SET_VIEW:
        view = header.get("view")
        if not isinstance(view, dict):
            raise ProtocolError(E_BAD_MESSAGE, "set_view needs a map field 'view'", "view")
        body = {"view": view, "patch": _patch_flag(header)}
    elif kind == SET_STYLE:
        body = {"style": _style_doc(header.get("style"), kind), "patch": _patch_flag(header)}
    elif kind == FRAME:
        body = {**_encoding_fields(header), "render": render_request(header)}
        override = _override_field(header, body["render"])
        if override:
            body["override"] = override
    elif kind == SUBSCRIBE:
        body = _encoding_fields(header)
        body.update(_draft_encoding_fields(header, body))
    elif kind == PLAY:
        body = play_request(header)
    elif kind == UPLOAD_SPHERE:
        body = upload_request(header)
    return ClientRequest(type=kind, id=rid, t=t, body=body)


# ---------------------------------------------------------------- replies


def make_reply(type: str, id: int | str | None, **fields: Any) -> list[bytes]:
    """Frames of a header-only reply (hello, ok, stats, error)."""
    header: dict[str, Any] = {"type": type, "id": id, "v": PROTOCOL_VERSION}
    header.update(fields)
    return [pack(header)]


def make_error(
    id: int | str | None, code: str, message: str, field: str | None = None
) -> list[bytes]:
    """Frames of an ``error`` reply."""
    extra = {"field": field} if field else {}
    return make_reply(ERROR, id, code=code, message=message, **extra)


def render_info(quality: Quality, size: tuple[int, int]) -> dict[str, Any]:
    """The ``render`` map of a frame header: how it was sampled; ``size`` = the view's (W, H)."""
    return {
        "quality": quality.kind,
        "ratio": quality.ratio,
        "spacing": quality.spacing,
        "seed": quality.seed,
        "pass": quality.pass_index,
        "passes": quality.passes,
        "final": quality.kind == STILL and quality.pass_index == quality.passes,
        "size": [int(size[0]), int(size[1])],
    }


def make_frame(header: dict[str, Any], pixels: bytes | memoryview) -> list[Any]:
    """Frames of a ``frame`` reply: header (type/v added) + pixel payload."""
    full = {"type": FRAME, "v": PROTOCOL_VERSION}
    full.update(header)
    full["bytes"] = len(pixels)
    return [pack(full), pixels]


def parse_reply(frames: list[bytes]) -> tuple[dict[str, Any], bytes | None]:
    """Validate a reply (for clients): ``(header, pixels or None)``."""
    frames = _strip_delimiter(frames)
    if not frames:
        raise ProtocolError(E_BAD_MESSAGE, "empty reply")
    header = unpack(frames[0])
    kind = header.get("type")
    if kind not in REPLY_TYPES:
        raise ProtocolError(E_UNKNOWN_REQUEST, f"unknown reply type {kind!r}", "type")
    if header.get("v", PROTOCOL_VERSION) != PROTOCOL_VERSION:
        raise ProtocolError(E_VERSION, f"host speaks protocol {header.get('v')!r}")
    if kind == FRAME:
        if len(frames) != 2:
            raise ProtocolError(E_BAD_MESSAGE, f"frame reply has {len(frames)} frames, not 2")
        for key in ("version", "width", "height", "encoding"):
            if key not in header:
                raise ProtocolError(E_BAD_MESSAGE, f"frame header lacks {key!r}", key)
        return header, frames[1]
    if len(frames) != 1:
        raise ProtocolError(E_BAD_MESSAGE, f"{kind} reply has {len(frames)} frames, not 1")
    return header, None

"""A blocking Python client for the service (DEALER socket, protocol v1).

Every call sends one request and waits for the reply with the same id, at
most ``timeout`` seconds; frames pushed by a subscription that arrive in the
meantime are kept for :meth:`Client.stream`. When the host is gone the call
raises :class:`ClientTimeout` instead of hanging.
"""

from __future__ import annotations

import itertools
import time
from collections import deque
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np
import zmq

from cluster import security
from cluster.protocol import messages as P
from cluster.protocol.pixels import decode
from cluster.protocol.quality import StreamFrame, quality_of
from cluster.protocol.startup import describe, is_ready, parse_status

Frame = tuple[np.ndarray, dict[str, Any]]


class ClientError(Exception):
    """The host answered with an error (``code``, ``field`` as in the protocol)."""

    def __init__(self, message: str, code: str | None = None, field: str | None = None) -> None:
        super().__init__(message)
        self.code = code
        self.field = field


class ClientTimeout(ClientError, TimeoutError):
    """No reply within the timeout (the host is gone, busy or unreachable)."""


class Client:
    """Connect to ``address`` (e.g. ``tcp://127.0.0.1:5555``).

    ``keys`` (a :class:`cluster.security.ClientKeys`) enables CURVE.
    """

    def __init__(self, address: str, timeout: float = 10.0, keys: Any = None) -> None:
        self.address = address
        self.timeout = float(timeout)
        self._ctx = zmq.Context()
        sock = self._ctx.socket(zmq.DEALER)
        sock.setsockopt(zmq.LINGER, 0)
        sock.setsockopt(zmq.RCVHWM, 16)
        # A DEALER with no live connection (host gone, CURVE handshake refused)
        # blocks on send; bound that wait like every other.
        sock.setsockopt(zmq.SNDTIMEO, max(1, int(self.timeout * 1000)))
        if keys is not None:
            security.apply_client(sock, keys)
        try:
            sock.connect(address)
        except zmq.ZMQError as exc:
            sock.close(0)
            self._ctx.term()
            raise ClientError(f"cannot connect to {address!r}: {exc}") from None
        self._sock = sock
        self._ids = itertools.count(1)
        self._pushed: deque[tuple[dict[str, Any], bytes]] = deque()
        self._subscription: Any = None
        self._ended: ClientError | None = None  # why the host ended the subscription
        self._closed = False
        self._curve = keys is not None

    # ------------------------------------------------------------ plumbing

    def _silence_hint(self) -> str:
        """Likely causes of no answer at all: a host refusing CURVE says nothing."""
        if self._curve:
            return (
                "is the service running, and is this client's public key in its "
                "authorized folder? A refused CURVE key gets no reply at all"
            )
        return (
            "is the service running? If it was started with --keys, this client needs "
            "a CURVE key too (--keys); without one it gets no reply at all"
        )

    def _receive(self, deadline: float) -> tuple[dict[str, Any], bytes | None]:
        remaining = deadline - time.monotonic()
        if remaining <= 0 or not self._sock.poll(int(remaining * 1000) + 1, zmq.POLLIN):
            raise ClientTimeout(
                f"no reply from {self.address} within {self.timeout:g} s ({self._silence_hint()})",
                code="timeout",
            )
        frames = self._sock.recv_multipart()
        try:
            header, payload = P.parse_reply(frames)
        except P.ProtocolError as exc:
            raise ClientError(f"bad reply from {self.address}: {exc}", exc.code) from None
        if header.get("type") == P.ERROR and header.get("code") in (P.E_WORKER, P.E_SHUTDOWN):
            raise ClientError(
                f"service error: {header.get('message')}", header.get("code"), header.get("field")
            )
        return header, payload

    def _send(self, frames: list[bytes]) -> None:
        try:
            self._sock.send_multipart(frames)
        except zmq.Again:
            raise ClientTimeout(
                f"cannot send to {self.address} within {self.timeout:g} s (no connection: "
                "is the service running, and does it accept this client's key?)",
                code="timeout",
            ) from None

    def request(self, type: str, t: float | None = None, **body: Any) -> Frame | dict[str, Any]:
        """Send a request, return the reply header (or ``(image, header)`` for frames)."""
        rid = next(self._ids)
        self._send(P.make_request(type, rid, t, **body))
        deadline = time.monotonic() + self.timeout
        while True:
            header, payload = self._receive(deadline)
            if header.get("id") != rid:
                self._keep_pushed(header, payload)
                continue
            if header["type"] == P.ERROR:
                raise ClientError(
                    str(header.get("message")), header.get("code"), header.get("field")
                )
            if header["type"] == P.FRAME:
                assert payload is not None
                return self._decode(header, payload), header
            return header

    def post(self, type: str, t: float | None = None, **body: Any) -> int:
        """Send a request without waiting; its reply is skipped later. Returns its id.

        For bursts of updates (dragging a slider): the host coalesces them.
        """
        rid = next(self._ids)
        self._send(P.make_request(type, rid, t, **body))
        return rid

    def _keep_pushed(self, header: dict[str, Any], payload: bytes | None) -> None:
        """Keep a message of the subscription: a pushed frame, or the error that ended it."""
        if self._subscription is None or header.get("id") != self._subscription:
            return
        if header.get("type") == P.ERROR:  # e.g. ``evicted``: next_frame() raises it
            self._ended = ClientError(str(header.get("message")), header.get("code"))
            self._subscription = None
            return
        if header.get("type") != P.FRAME or payload is None:
            return
        self._pushed.append((header, payload))
        while len(self._pushed) > 4:  # only the newest matter
            self._pushed.popleft()

    @staticmethod
    def _decode(header: dict[str, Any], payload: bytes) -> np.ndarray:
        # width/height are the pixels sent (a draft's reduced grid), not the view size.
        image = decode(payload, header["encoding"], header.get("shape") or [0, 0])
        if image.shape[:2] != (header["height"], header["width"]):
            raise ClientError(
                f"frame is {image.shape[1]}x{image.shape[0]}, header says "
                f"{header['width']}x{header['height']}"
            )
        return image

    # ------------------------------------------------------------ requests

    def hello(self) -> dict[str, Any]:
        """Protocol version, volume info, workers, current view/style, version."""
        return self.request(P.HELLO)  # type: ignore[return-value]

    def set_view(
        self, view: dict[str, Any], patch: bool = False, t: float | None = None
    ) -> dict[str, Any]:
        """Replace (``patch=False``) or merge-patch the view; the ``ok`` reply."""
        return self.request(P.SET_VIEW, t, view=view, patch=patch)  # type: ignore[return-value]

    def patch_view(self, patch: dict[str, Any], t: float | None = None) -> dict[str, Any]:
        return self.set_view(patch, patch=True, t=t)

    def set_style(
        self, style: dict[str, Any] | str, patch: bool = False, t: float | None = None
    ) -> dict[str, Any]:
        """Replace the style (a document or ``"preset:NAME"``); the ``ok`` reply."""
        return self.request(P.SET_STYLE, t, style=style, patch=patch)  # type: ignore[return-value]

    def patch_style(self, patch: dict[str, Any], t: float | None = None) -> dict[str, Any]:
        """RFC 7386 merge patch over the current style."""
        return self.set_style(patch, patch=True, t=t)

    def frame(
        self,
        encoding: str = "raw",
        quality: int = P.DEFAULT_QUALITY,
        t: float | None = None,
        render: dict[str, Any] | None = None,
        *,
        style: dict[str, Any] | str | None = None,
        view: dict[str, Any] | None = None,
    ) -> Frame:
        """The current frame: ``(RGB uint8 (H, W, 3), header)``.

        Without ``render`` an interactive host answers with the final refined
        still; ``render={"quality": "draft"}`` asks for one draft (optionally
        with ``ratio`` and ``spacing``), whose image is its reduced grid.
        ``style`` (a document or ``"preset:NAME"``) and ``view`` (a merge patch,
        e.g. ``{"size": [96, 96]}``) ask for the final still with those instead
        of the shared state's, which stays as it is (the header has ``override``).
        """
        body: dict[str, Any] = {"encoding": encoding, "quality": quality}
        if render is not None:
            body["render"] = render
        if style is not None:
            body["style"] = style
        if view is not None:
            body["view"] = view
        return self.request(P.FRAME, t, **body)  # type: ignore[return-value]

    def stats(self) -> dict[str, Any]:
        return self.request(P.STATS)  # type: ignore[return-value]

    def upload_sphere(self, png: bytes) -> str:
        """Upload a square PNG for a lit sphere; the name to put in ``sets[k].lit_sphere.image``.

        A bad image raises :class:`ClientError` (``bad_value``, field ``png``).
        """
        reply: dict[str, Any] = self.request(P.UPLOAD_SPHERE, png=bytes(png))  # type: ignore[assignment]
        return str(reply["image"])

    # ------------------------------------------------------------ a time series

    def play(
        self,
        playing: bool = True,
        rate: float | None = None,
        mode: str | None = None,
        loop: bool | None = None,
        steps: tuple[int, int] | list[int] | None = None,
    ) -> dict[str, Any]:
        """Start (or, ``playing=False``, pause) playback of a time series; the
        host's ``playback`` map (docs/protocol.md#play).

        ``rate`` in steps per second, ``mode`` ``"steps"`` (every step in
        order) or ``"realtime"`` (skips late steps), ``loop``, ``steps`` the
        range ``(A, B)`` inclusive; None keeps the host's current value. A bad
        value, or a 3-D volume, raises :class:`ClientError` (``code``
        ``bad_value``, ``field`` the field).
        """
        body: dict[str, Any] = {"playing": playing}
        for name, value in (("rate", rate), ("mode", mode), ("loop", loop)):
            if value is not None:
                body[name] = value
        if steps is not None:
            body["steps"] = list(steps)
        reply: dict[str, Any] = self.request(P.PLAY, **body)  # type: ignore[assignment]
        return reply["playback"]

    def pause(self) -> dict[str, Any]:
        """Pause playback (the still of the current step refines); the ``playback`` map."""
        return self.play(False)

    def seek(self, step: int, t: float | None = None) -> dict[str, Any]:
        """Show step ``step`` (a view patch of ``time``); the reply's view.

        A step outside the series raises :class:`ClientError` (``bad_view``).
        While playing, playback goes on from ``step``.
        """
        return self.patch_view({"time": step}, t=t)["view"]

    def wait_ready(
        self,
        timeout_s: float | None = None,
        on_status: Callable[[dict[str, Any]], None] | None = None,
        every_s: float = 0.25,
    ) -> dict[str, Any]:
        """Ask ``hello`` until the service is ready (it answers while it starts); the hello.

        ``on_status`` gets each new start-up status (a ``cluster.protocol.startup``
        map: state, fraction, message). ClientTimeout after ``timeout_s``; a
        service that fails to start ends with its ``shutdown`` ClientError.
        """
        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        last = None
        while True:
            hello = self.hello()
            status = parse_status(hello)
            seen = (status["state"], status["fraction"], status["message"])
            if on_status is not None and seen != last:
                on_status(status)
            last = seen
            if is_ready(hello):
                return hello
            if deadline is not None and time.monotonic() > deadline:
                raise ClientTimeout(
                    f"{self.address} was still starting after {timeout_s:g} s ({describe(status)})",
                    code="timeout",
                )
            time.sleep(every_s)

    def subscribe(
        self, encoding: str = "jpeg", quality: int = P.DEFAULT_QUALITY, **options: Any
    ) -> dict[str, Any]:
        """Subscribe to pushed frames; ``options`` are further subscription fields
        (e.g. a draft JPEG quality, ``docs/protocol.md``)."""
        rid = next(self._ids)
        self._subscription = rid
        self._ended = None
        self._pushed.clear()
        body = {"encoding": encoding, "quality": quality, **options}
        self._send(P.make_request(P.SUBSCRIBE, rid, None, **body))
        deadline = time.monotonic() + self.timeout
        while True:
            header, payload = self._receive(deadline)
            if header.get("type") == P.FRAME:
                self._keep_pushed(header, payload)
            elif header.get("id") == rid:
                if header["type"] == P.ERROR:
                    self._subscription = None
                    raise ClientError(
                        str(header.get("message")), header.get("code"), header.get("field")
                    )
                return header

    def unsubscribe(self) -> dict[str, Any]:
        reply = self.request(P.UNSUBSCRIBE)
        self._subscription = None
        self._pushed.clear()
        return reply  # type: ignore[return-value]

    def next_frame(self) -> Frame:
        """The next pushed frame of the subscription (waits up to ``timeout``)."""
        if self._subscription is None and not self._pushed:
            if self._ended is not None:
                raise self._ended
            raise ClientError("next_frame() needs subscribe() first")
        deadline = time.monotonic() + self.timeout
        while not self._pushed:
            header, payload = self._receive(deadline)
            self._keep_pushed(header, payload)
            if self._ended is not None and not self._pushed:
                raise self._ended
        header, payload = self._pushed.popleft()
        return self._decode(header, payload), header

    def next_stream_frame(self) -> StreamFrame:
        """:meth:`next_frame` with the frame's quality (draft/still, ratio, pass)."""
        image, header = self.next_frame()
        return StreamFrame(image, header, quality_of(header))

    def wait_still(self, version: int, final: bool = True) -> StreamFrame:
        """Pushed frames until a still of state ``version`` or later arrives.

        ``final``: the last refinement pass (pass N of N), else the first still
        (pass 1, the first full-quality image). Needs :meth:`subscribe`.
        """
        while True:
            frame = self.next_stream_frame()
            q = frame.quality
            if frame.header["version"] >= version and not q.is_draft:
                if q.is_final or not final:
                    return frame

    def stream(
        self,
        encoding: str = "jpeg",
        quality: int = P.DEFAULT_QUALITY,
        frames: int | None = None,
        **options: Any,
    ) -> Iterator[StreamFrame]:
        """Subscribe and yield frames as they come (``frames`` = stop after N).

        Each is a :class:`StreamFrame` ``(image, header, quality)``: drafts while
        updates arrive, then the still's refinement passes. ``image`` is the
        frame as sent (a draft is its reduced grid); ``.full()`` scales it to
        the true size. ``options`` go to :meth:`subscribe`.
        """
        self.subscribe(encoding, quality, **options)
        try:
            count = 0
            while frames is None or count < frames:
                yield self.next_stream_frame()
                count += 1
        finally:
            if not self._closed:
                try:
                    self.unsubscribe()
                except ClientError:
                    pass

    # ------------------------------------------------------------ lifetime

    def close(self) -> None:
        """Close the socket (linger 0); idempotent."""
        if self._closed:
            return
        self._closed = True
        self._sock.close(0)
        self._ctx.term()

    release = close

    def __enter__(self) -> Client:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

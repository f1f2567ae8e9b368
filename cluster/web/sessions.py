"""The page's session documents and captures, on the gateway side.

Loading a session (a saved file, a link's fragment, an undo step): the page
sends ``{"type": "session", "session": {...}, "origin": "..."}``. The
gateway checks the whole document with ``cluster.style.session`` (the
validators the host and ``render --session`` use) before any of it reaches
the host, so a corrupt or foreign document changes nothing; it then fits the
session to the served volume (:func:`cluster.style.session.fit`) and turns
what fits into one whole style and one view input, queued like any other
inputs (:mod:`cluster.web.inputs`), so they apply in the order the page sent
them. After the host has taken them the page gets ``{"type": "session",
"view", "style", "version", "note", "origin"}``.

Captures: ``{"type": "capture", "id": k, "view": {...}, "style": {...}}`` is
a ``frame`` request with that view and style (the host renders its final
still apart from the shared state: docs/protocol.md, ``frame``), as PNG. Its
reply goes to the page as a binary frame whose header has ``capture: k``; a
refusal as ``{"type": "error", "request": "capture", "capture": k, ...}``.
Captures run beside the page's inputs, never through the coalescing queue.
"""

from __future__ import annotations

from collections.abc import Awaitable, Callable
from typing import Any

from cluster.protocol import messages as protocol
from cluster.style.session import Session, SessionError, VolumeId, fit
from cluster.style.view import View
from cluster.web.frames import quality_fields
from cluster.web.hostlink import HostError, HostLink
from cluster.web.messages import PageError, input_number, pack_frame
from cluster.web.tasks import PageTasks

#: Longest wait for a capture (all its passes at up to 4096 x 4096).
CAPTURE_TIMEOUT_S = 600.0


def session_input(msg: dict[str, Any], volume: VolumeId | None, steps: int = 1) -> dict[str, Any]:
    """A page ``session`` message as the inputs it stands for; :class:`PageError` if invalid.

    The result has ``view`` (a whole document, or ``{"size": ...}`` as a patch
    when the camera and clip planes do not fit), ``view_patch``, ``style`` (a
    whole document) and ``note`` (what was left out, or ""). A view's time
    step that the served volume (``steps`` steps) lacks becomes step 0.
    """
    origin = str(msg.get("origin") or "session")[:200]
    try:
        session = Session.from_dict(msg.get("session"))
    except SessionError as exc:
        raise PageError(f"{origin}: {exc}; nothing loaded", "session", input_number(msg)) from None
    fitted = fit(session, volume, View(size=session.view.size), session.style)
    notes = [fitted.note] if fitted.note else []
    if fitted.view is session.view:
        view, patch = session.view.to_dict(), False
        if view["time"] >= steps:
            last = "a 3-D volume has only step 0" if steps == 1 else f"steps 0..{steps - 1}"
            notes.append(f"its step {view['time']} is not in this volume ({last}): showing step 0")
            view["time"] = 0
    else:  # keep the shown camera and clip planes: only the size is the session's
        view, patch = {"size": list(session.view.size)}, True
    note = f"{origin}: {'; '.join(notes)}" if notes else ""
    return {"view": view, "view_patch": patch, "style": session.style.to_dict(), "note": note}


class PageCaptures:
    """One page's captures in flight: each a host ``frame`` request of its own."""

    def __init__(
        self,
        link: HostLink,
        send_json: Callable[[dict[str, Any]], Awaitable[None]],
        send_bytes: Callable[[bytes], Awaitable[None]],
    ) -> None:
        self.link = link
        self.send_json = send_json
        self.send_bytes = send_bytes
        self._tasks = PageTasks()
        self.done = 0  # captures sent to the page

    def start(self, msg: dict[str, Any]) -> None:
        self._tasks.start(self._run(msg))

    async def close(self) -> None:
        await self._tasks.close()

    async def _run(self, msg: dict[str, Any]) -> None:
        cid = msg.get("id")
        try:
            header, pixels = await self.link.request(
                protocol.FRAME,
                encoding="png",
                render={"quality": protocol.STILL},
                view=msg["view"],
                style=msg["style"],
                _timeout=CAPTURE_TIMEOUT_S,
            )
        except HostError as exc:
            await self.send_json(exc.page_error("capture", capture=cid))
            return
        out = {
            "capture": cid,
            "version": header.get("version"),
            "width": header.get("width"),
            "height": header.get("height"),
            "encoding": header.get("encoding"),
            "bytes": len(pixels or b""),
            **quality_fields(header),
        }
        self.done += 1
        await self.send_bytes(pack_frame(out, pixels or b""))

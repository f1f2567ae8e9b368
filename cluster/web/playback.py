"""The page's time bar on the gateway side: ``play`` requests and the playback state.

A page ``play`` message (checked by :func:`cluster.web.messages.play_fields`)
becomes one host ``play`` request, run beside the page's inputs (never
through the coalescing queue: play, pause and a rate are not states to
overwrite) but under the session's host lock, so the session sees every
state version in order. Its ``ok`` reply goes to the page as ``{"type":
"playback", "playback": {...}, "version": v, "reply": true}``; a refusal as an ``error``
with ``request`` ``play`` and the host's ``field``.

Playback moves the view's ``time`` by itself (each step is a new state
version that no page produced). :meth:`PagePlayback.advanced` recognises a
pushed frame one version on at the next step of the playback the page was
last sent (another client's update in that one version would have had to
move the time to exactly that step), so the session needs no ``hello`` for
it; any other version asks the host, and
:func:`only_time_moved` tells the session that one where only the time
moved (a realtime skip, another client's seek) needs no ``state`` message
either: each frame's ``step`` header already says what the page shows.
:meth:`PagePlayback.observe` sends the page the playback state whenever the
host's differs from the one it was last sent (another client's play or
pause, the end of a series played without loop), from the session's
``stats`` polls and hellos.
"""

from __future__ import annotations

import asyncio
from collections.abc import Awaitable, Callable
from typing import Any

from cluster.protocol.playback import PLAY
from cluster.web.hostlink import HostError, HostLink
from cluster.web.tasks import PageTasks

#: The fields of the host's playback map that the page's controls show
#: (the counters change with every step and are left to ``stats``).
CONTROLS = ("playing", "rate", "mode", "loop", "steps")


def without_time(view: Any) -> Any:
    """A view document less its ``time`` (the step playback moves)."""
    if not isinstance(view, dict):
        return view
    return {k: v for k, v in view.items() if k != "time"}


def only_time_moved(seen: tuple[Any, Any], view: Any, style: Any) -> bool:
    """True when ``view`` and ``style`` differ from ``seen`` in the view's time at most."""
    seen_view, seen_style = seen
    return seen_style == style and without_time(seen_view) == without_time(view)


def controls(playback: Any) -> dict[str, Any] | None:
    """The part of a playback map the page's controls show (None: no map)."""
    if not isinstance(playback, dict):
        return None
    return {k: playback.get(k) for k in CONTROLS}


class PagePlayback:
    """One page's ``play`` requests, and the playback state it was last sent."""

    def __init__(
        self,
        link: HostLink,
        send_json: Callable[[dict[str, Any]], Awaitable[None]],
        lock: asyncio.Lock,
        note_version: Callable[..., None],
    ) -> None:
        self.link = link
        self.send_json = send_json
        self.lock = lock
        self.note_version = note_version  # the session's: (version, own=...)
        self._tasks = PageTasks()
        self._sent: dict[str, Any] | None = None  # controls of the last playback sent
        self.steps = 1  # of the served volume (1: a 3-D volume)
        self._step: Any = None  # the step of the newest state version seen

    def start(self, msg: dict[str, Any]) -> None:
        """Send one checked page ``play`` message to the host; the reply goes to the page."""
        self._tasks.start(self._run(msg["play"]))

    async def close(self) -> None:
        await self._tasks.close()

    def seen(self, hello: dict[str, Any]) -> None:
        """The page has the hello's playback state already; the volume's step count."""
        self._sent = controls(hello.get("playback"))
        steps = (hello.get("volume") or {}).get("steps")
        self.steps = steps if isinstance(steps, int) and steps >= 1 else 1
        self._step = (hello.get("view") or {}).get("time")

    def advanced(self, header: dict[str, Any], known: int | None) -> bool:
        """True for a pushed frame of version ``known + 1`` at playback's next step.

        An advance is one version that moves the time to the step after the
        one shown, in the range and loop of the playback state last sent;
        another client's update would have kept the step or moved it elsewhere.
        """
        step, version, last = header.get("step"), header.get("version"), self._step
        if isinstance(version, int) and (known is None or version >= known):
            self._step = step
        state = self._sent
        if not state or not state["playing"] or known is None or version != known + 1:
            return False
        first, end = state["steps"] or (0, self.steps - 1)
        if not isinstance(last, int):
            return False
        after = last + 1 if first <= last < end else (first if state["loop"] else None)
        return step == after

    async def observe(self, playback: Any) -> None:
        """The host's playback state now (a ``stats`` reply): tell the page if it changed."""
        now = controls(playback)
        if now is not None and now != self._sent:
            await self._send(playback, None, reply=False)

    async def _run(self, fields: dict[str, Any]) -> None:
        async with self.lock:
            try:
                reply, _ = await self.link.request(PLAY, **fields)
            except HostError as exc:
                await self.send_json(exc.page_error(PLAY))
                return
            version = reply.get("version")
            # Not counted as the page's own: a play that seeks is a version no input made.
            self.note_version(version if isinstance(version, int) else None, own=False)
            await self._send(reply.get("playback"), version, reply=True)

    async def _send(self, playback: Any, version: Any, *, reply: bool) -> None:
        """``reply``: the answer to the page's own ``play`` (else the host's state changed)."""
        self._sent = controls(playback)
        msg = {"type": "playback", "playback": playback, "version": version, "reply": reply}
        await self.send_json(msg)

"""The time-series half of the notebook :class:`~cluster.notebook.Viewer`:
play, pause, seek, the step on screen, and callbacks for the time bar.

::

    play() / pause() / set_playback() -- play --> host -- ok {playback} --+
    seek(step)  -- set_view {time} --> host                              |
    receiver: each frame's ``step`` --> step; maybe hello {playback} ----+--> on_step callbacks

The playback state is the host's (``playback`` in hello, in the ``play``
reply); the receiver asks for it again when the frames say it may have
changed: at a final still (the host stopped at the end of the range, or
another client changed it) and at a new step while paused (someone started
playing). Callbacks run on the kernel's loop, where widgets live.
"""

from __future__ import annotations

import asyncio
import operator
import threading
import time
from collections.abc import Callable
from typing import Any

from cluster.client import Client, ClientTimeout, StreamFrame

#: ``on_step`` callbacks: ``(step, version, playback)`` of the frame on screen.
StepCallback = Callable[[int | None, int | None, dict[str, Any]], None]


class SeriesControls:
    """Mixed into :class:`~cluster.notebook.Viewer`, which owns the attributes below."""

    client: Client
    _lock: threading.Lock
    _frame: StreamFrame | None
    _view: dict[str, Any]
    _loop: asyncio.AbstractEventLoop | None

    def _shared(self) -> dict[str, Any]:
        """The host's hello (the Viewer's: it refuses a service still starting)."""
        raise NotImplementedError

    def _no_series(self) -> None:
        #: Steps of the volume (1: a 3-D volume) and each step's physical time.
        self.steps, self.times = 1, [0.0]
        self._playback: dict[str, Any] = {}
        self._playback_asked = 0.0
        self._on_step: list[StepCallback] = []

    def _series(self, hello: dict[str, Any], asked: float) -> None:
        volume = hello.get("volume") or {}
        self.steps = int(volume.get("steps", 1))
        times = volume.get("times")
        if not isinstance(times, list) or len(times) != self.steps:
            times = list(range(self.steps))  # no physical times: the step indices
        self.times = [float(t) for t in times]
        self._keep_playback(hello.get("playback"), asked)

    def _keep_playback(self, playback: dict[str, Any] | None, asked: float) -> None:
        """Keep the host's playback map unless a later-asked one is kept already."""
        with self._lock:
            if playback is not None and asked >= self._playback_asked:
                self._playback, self._playback_asked = dict(playback), asked

    def _follow(self, stream: Client, frame: StreamFrame, moved: bool, timeout: float) -> None:
        """After a frame (receiver thread): refresh the playback state if it may have
        changed, then tell the ``on_step`` callbacks if anything did."""
        playing = bool(self._playback.get("playing"))
        ask = self.steps > 1 and (frame.quality.is_final or (moved and not playing))
        if ask:
            asked, poll = time.monotonic(), stream.timeout
            stream.timeout = timeout  # it polls for frames with a shorter one
            try:
                self._keep_playback(stream.hello().get("playback"), asked)
            except ClientTimeout:
                ask = False  # asked again at the next such frame
            finally:
                stream.timeout = poll
        if moved or ask:
            self._notify()

    def _notify(self) -> None:
        """Run the ``on_step`` callbacks on the kernel's loop (here, outside a kernel)."""
        if not self._on_step:
            return
        if self._loop is not None and not self._loop.is_closed():
            self._loop.call_soon_threadsafe(self._run_on_step)
        else:
            self._run_on_step()

    def _run_on_step(self) -> None:
        # The state when they run, not when they were asked for: a queued call is never stale.
        with self._lock:
            version = None if self._frame is None else int(self._frame.header["version"])
            args = (self.step, version, dict(self._playback))
        for callback in list(self._on_step):
            callback(*args)

    def on_step(self, callback: StepCallback) -> None:
        """Call ``callback(step, version, playback)`` when the step on screen or the
        playback state changes: the frame's step and state version (None before a
        frame) and the host's playback map as last heard."""
        self._on_step.append(callback)

    @property
    def step(self) -> int | None:
        """The step of the series the frame on screen shows (None before a frame)."""
        frame = self._frame
        return None if frame is None else int(frame.header.get("step", 0))

    @property
    def playback(self) -> dict[str, Any]:
        """The host's playback state (read from the host): ``playing``, ``rate``,
        ``mode``, ``loop``, ``steps`` [A, B], ``step``, ``shown``, ``skipped``, ..."""
        asked = time.monotonic()
        playback = self._shared()["playback"]
        self._keep_playback(playback, asked)
        return dict(playback)

    def play(
        self,
        rate: float | None = None,
        loop: bool | None = None,
        mode: str | None = None,
        steps: tuple[int, int] | list[int] | None = None,
    ) -> dict[str, Any]:
        """Play the series: ``rate`` steps per second, ``loop`` at the range's end,
        ``mode`` ``"steps"`` (every step, in order) or ``"realtime"`` (skips late
        steps), ``steps`` the range [A, B]; None keeps the host's value. Returns
        the playback state; a 3-D volume or a bad value raises ClientError."""
        return self._play(True, rate=rate, loop=loop, mode=mode, steps=steps)

    def pause(self) -> dict[str, Any]:
        """Stop at the step shown (the host refines its still); the playback state."""
        return self._play(False)

    def set_playback(
        self,
        rate: float | None = None,
        loop: bool | None = None,
        mode: str | None = None,
        steps: tuple[int, int] | list[int] | None = None,
    ) -> dict[str, Any]:
        """:meth:`play`'s fields, keeping the series playing or paused as it is."""
        return self._play(None, rate=rate, loop=loop, mode=mode, steps=steps)

    def _play(self, playing: bool | None, **fields: Any) -> dict[str, Any]:
        steps = fields.pop("steps", None)
        if steps is not None:
            fields["steps"] = [operator.index(v) for v in steps]
        if playing is None:
            playing = bool(self._playback.get("playing"))
        asked = time.monotonic()
        playback = self.client.play(playing, **fields)
        self._keep_playback(playback, asked)
        self._notify()
        return dict(playback)

    def seek(self, step: int, wait: bool = True) -> int | None:
        """Show step ``step`` (the view's ``time``; playing goes on from it); the
        state version that shows it (its frames carry ``step``). ``wait=False``
        posts it without waiting (a slider being dragged: the host coalesces)
        and returns None."""
        patch = {"time": operator.index(step)}
        if not wait:
            self.client.post("set_view", view=patch, patch=True)
            return None
        reply = self.client.set_view(patch, patch=True)
        self._view = reply["view"]
        return int(reply["version"])

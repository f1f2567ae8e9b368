"""The host's side of playing a time series: requests, advances, prefetch windows.

:class:`Player` joins a :class:`~cluster.host.playback.Playback` (what to show
when) to the shared :class:`~cluster.host.state.State` (an advance is a view
update of ``time``) and to the :class:`~cluster.host.workers.Workers` (what
they hold, what they should prefetch). The host loop calls :meth:`tick` once
per step; a frame command gets :meth:`window`, its reports go to
:meth:`rendered`.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from cluster.host.playback import Playback
from cluster.host.state import State
from cluster.host.workers import Rendered, Workers
from cluster.protocol import messages as P

#: Longest gap between asking late workers what they hold (seconds).
HOLD_POLL_S = 0.005


class Player:
    """Playback of ``state``'s series over ``workers``."""

    def __init__(
        self,
        state: State,
        workers: Workers,
        source: str = "the volume",
        warn: Callable[[str], None] | None = None,
    ) -> None:
        self.warn = warn or (lambda text: None)  # hears each step found unreadable
        self.state = state
        self.workers = workers
        self.playback = Playback(state.steps, source)
        state.unreadable = self.playback.bad  # a seek to one of them is refused
        self.held: set[int] = set()  # steps every worker holds (their last word)
        self.last_good = state.view.time  # the last step every worker rendered
        self._asked = 0.0

    @property
    def series(self) -> bool:
        return self.state.steps > 1

    @property
    def bad(self) -> dict[int, str]:
        """Steps some worker cannot read, and why."""
        return self.playback.bad

    @property
    def playing(self) -> bool:
        return self.playback.playing

    @property
    def step(self) -> int:
        return self.state.view.time

    def request(self, req: P.ClientRequest) -> dict[str, Any]:
        """Apply a ``play`` request; the ``ok`` reply's fields. Raises ProtocolError."""
        now = time.monotonic()
        playing = self.playback.playing
        seek = self.playback.request(req.body, self.step, now)
        if seek is not None:
            self.state.set_view({"time": seek}, patch=True)
        if self.playback.playing and not playing:  # the first steps are read from now on
            self._learn(*self.workers.hold(self.window()))
        return {"version": self.state.version, "playback": self.state_map(now)}

    def seeked(self) -> None:
        """A client's view update: playing goes on from its step."""
        self.playback.seeked(self.step, time.monotonic())

    def window(self) -> list[int]:
        """The steps a frame command asks the workers to hold next."""
        return self.playback.window(self.step, time.monotonic()) if self.series else []

    def rendered(self, rendered: Rendered) -> None:
        if self.series:
            self._learn(rendered.held, rendered.failed)
            if rendered.step_error is None:
                self.last_good = self.step

    def _learn(self, held: set[int], failed: dict[int, str]) -> None:
        for step, why in sorted(failed.items()):
            if step not in self.bad:
                self.warn(f"step {step} of the series cannot be read, skipped: {why}")
        self.bad.update(failed)
        self.held = held - self.bad.keys()

    def unreadable(self, step: int, message: str) -> None:
        """A frame of ``step`` found it unreadable: show the last good step instead."""
        self._learn(self.held, {step: message})
        self.state.set_view({"time": self.last_good}, patch=True)

    def timeout(self, now: float) -> float | None:
        """How long the host may wait before :meth:`tick` has work (None: no limit)."""
        due = self.playback.due_in(now)
        return None if due is None else (due or HOLD_POLL_S)

    def tick(self, now: float) -> bool:
        """Advance if a step is due and held; True when the view's time moved."""
        playback = self.playback
        due = playback.due_in(now)
        if due is None or due > 0:
            return False
        step = playback.next_step(self.step, now, self.held, late=False)
        if step is None and playback.playing and now - self._asked >= HOLD_POLL_S:
            # Not held when they last said: ask them now (no frame is rendered).
            self._asked = now
            self._learn(*self.workers.hold(self.window()))
            step = playback.next_step(self.step, now, self.held)
        if step is None:
            return False
        self.state.set_view({"time": step}, patch=True)
        return True

    def state_map(self, now: float | None = None) -> dict[str, Any]:
        return self.playback.state(self.step, time.monotonic() if now is None else now)

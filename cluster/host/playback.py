"""Playing a time series on the host: which step to show next, and when.

::

    play request --> Playback (rate, mode, loop, steps A..B) --> each host step:
        due(now)?  the next step in order (steps mode) or the step wall-clock
                   time has reached (realtime mode)
        held?      every worker holds it (their reports, or Workers.hold)
        yes: the host sets the view's time to it (an update: drafts follow)
        no:  steps mode waits for it (counted in ``waited``); realtime shows the
             furthest step up to the due one that every worker holds, and counts
             the ones passed over in ``skipped``

The host never shows a step some worker does not hold, and a frame's command
names one step for every worker, so no frame mixes bricks of two steps. The
workers prefetch :meth:`Playback.window` (the steps after the shown one, in
playback order). Pure Python over the protocol's names; no sockets, no MPI.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Iterable
from typing import Any

from cluster.protocol.errors import E_BAD_VALUE, ProtocolError
from cluster.protocol.playback import REALTIME, STEPS

#: Initial playback rate (steps per second).
DEFAULT_RATE = 10.0
#: Steps named in a prefetch window (a worker holds as many of them as its --prefetch).
WINDOW = 16
#: Skipped step indices kept for ``stats`` (the count is kept in full).
SKIPPED_KEPT = 64
#: Seconds over which ``steps_per_s`` is measured.
RATE_WINDOW_S = 2.0


class Playback:
    """The playback state of a ``steps``-step series (``steps`` 1: a 3-D volume)."""

    def __init__(self, steps: int, source: str = "the volume") -> None:
        self.count = steps
        self.source = source
        self.playing = False
        self.rate = DEFAULT_RATE
        self.mode = STEPS
        self.loop = True
        self.first, self.last = 0, steps - 1
        self.shown = 0
        self.skipped = 0
        self.skipped_steps: deque[int] = deque(maxlen=SKIPPED_KEPT)
        self.waited = 0
        #: Steps some worker cannot read, and why: passed over, counted as skipped.
        self.bad: dict[int, str] = {}
        self._anchor = (0.0, 0)  # realtime: (monotonic time, step) where position 0 is
        self._position = 0  # realtime: positions advanced since the anchor
        self._due = 0.0  # monotonic time of the next advance
        self._waiting = False  # the due step is late (counted once)
        self._advances: deque[float] = deque()

    # ------------------------------------------------------------ requests

    def request(self, body: dict[str, Any], current: int, now: float) -> int | None:
        """Apply a validated ``play`` body; the step to seek to first, if any.

        Raises ProtocolError (nothing changed) for a 3-D volume or steps
        outside the series.
        """
        if self.count == 1:
            raise ProtocolError(
                E_BAD_VALUE, f"{self.source} is not a time series: nothing to play", "playing"
            )
        steps = body.get("steps")
        if steps is not None and steps[1] >= self.count:
            raise ProtocolError(
                E_BAD_VALUE,
                f"steps must lie in 0..{self.count - 1}, got [{steps[0]}, {steps[1]}]",
                "steps",
            )
        if steps is not None:
            self.first, self.last = steps
        if body.get("rate") is not None:
            self.rate = float(body["rate"])
        if body.get("mode") is not None:
            self.mode = body["mode"]
        if body.get("loop") is not None:
            self.loop = bool(body["loop"])
        seek = None
        started = body["playing"] and not self.playing
        at_end = started and current == self.last and not self.loop
        if not self.first <= current <= self.last or at_end:  # (a play at the end replays)
            seek = current = self.first
        self.playing = bool(body["playing"])
        if self.playing and (started or body.get("rate") is not None or body.get("mode")):
            self._restart(current, now, fresh=started)
        return seek

    def _restart(self, current: int, now: float, fresh: bool) -> None:
        if fresh:  # the step playing starts on counts as shown
            self.shown, self.skipped, self.waited = 1, 0, 0
            self.skipped_steps.clear()
            self._advances.clear()
        self._anchor, self._position = (now, current), 0
        self._due = now + 1.0 / self.rate
        self._waiting = False

    # ------------------------------------------------------------ order

    def after(self, step: int) -> int | None:
        """The step played after ``step`` (None: the end, without loop)."""
        if step < self.first or step >= self.last:
            return self.first if self.loop or step < self.first else None
        return step + 1

    def window(self, current: int, now: float) -> list[int]:
        """The steps the workers should hold next, in playback order (empty when paused).

        Steps mode: the ones after ``current``. Realtime: from the step wall-clock
        time has reached (or the next one), so a late worker reads what will be shown.
        """
        if not self.playing:
            return []
        out: list[int] = []
        if self.mode == REALTIME:
            start = max(self._position + 1, self._position_at(now))
            if not self.loop:  # past the end: the last step is still to come
                start = min(start, max(self._position + 1, self.last - self._anchor[1]))
            for position in range(start, start + WINDOW):
                at = self._realtime_step(position)
                if at is None or at in out:
                    break
                out.append(at)
            return [s for s in out if s != current and s not in self.bad]
        step: int | None = current
        for _ in range(self.count):  # at most one lap
            step = self.after(step) if step is not None else None
            if step is None or step == current or step in out or len(out) == WINDOW:
                break
            if step not in self.bad:
                out.append(step)
        return out

    def _position_at(self, now: float) -> int:
        return max(0, math.floor((now - self._anchor[0]) * self.rate + 1e-9))

    def _realtime_step(self, position: int) -> int | None:
        """The step at ``position`` steps after the anchor (None: past the end)."""
        base = self._anchor[1]
        if self.loop:
            span = self.last - self.first + 1
            return self.first + (base - self.first + position) % span
        step = base + position
        return step if step <= self.last else None

    # ------------------------------------------------------------ advancing

    def due_in(self, now: float) -> float | None:
        """Seconds until the next advance is due (0: now); None when not playing."""
        if not self.playing:
            return None
        return max(0.0, self._due - now)

    def next_step(
        self, current: int, now: float, held: Iterable[int], late: bool = True
    ) -> int | None:
        """The step to show now (None: keep showing ``current``); ends playback at the end.

        ``held``: the steps every worker holds. ``late``: a step due and not held
        counts as waited for (False while ``held`` may be out of date).
        """
        if not self.playing or now < self._due:
            return None
        held = set(held)
        if self.mode == REALTIME:
            return self._next_realtime(current, now, held, late)
        step = self.after(current)
        passed: list[int] = []  # unreadable steps on the way, skipped once the next one is shown
        while step is not None and step in self.bad and len(passed) < self.count:
            passed.append(step)
            step = self.after(step)
        if step is None or step == current:
            self.playing = False  # the end (or nothing else readable): the still refines
            return None
        if step not in held:
            self._late(late)
            return None
        self.skipped += len(passed)
        self.skipped_steps.extend(passed)
        # A late step restarts the clock rather than bursting to catch up.
        self._due = now + 1.0 / self.rate if self._waiting else self._due + 1.0 / self.rate
        self._due = max(self._due, now)
        self._waiting = False
        self._advanced(now)
        if self.after(step) is None:
            self.playing = False  # the last step is shown: the still refines
        return step

    def _late(self, late: bool) -> None:
        if late and not self._waiting:
            self._waiting = True
            self.waited += 1

    def _next_realtime(self, current: int, now: float, held: set[int], late: bool) -> int | None:
        target = self._position_at(now)
        if self._realtime_step(target) is None:  # past the end without loop
            target = self.last - self._anchor[1]
            if self._position >= target:
                self.playing = False
                return None
        # The furthest step up to the target that every worker holds, other than
        # the one shown, at most one lap back (a loop late by laps skips each step once).
        lap = self.last - self.first + 1
        low = max(self._position, target - lap) if self.loop else self._position
        best = None
        for position in range(target, low, -1):
            step = self._realtime_step(position)
            if step is not None and step != current and step in held and step not in self.bad:
                best = position
                break
        if best is None:
            self._late(late)
            return None
        for position in range(low + 1, best):
            step = self._realtime_step(position)
            if step is not None and step != current:
                self.skipped += 1
                self.skipped_steps.append(step)
        self._position = best
        self._due = self._anchor[0] + (best + 1) / self.rate
        self._waiting = False
        self._advanced(now)
        shown = self._realtime_step(best)
        if not self.loop and shown == self.last:
            self.playing = False  # the last step is shown: the still refines
        return shown

    def _advanced(self, now: float) -> None:
        self.shown += 1
        self._advances.append(now)
        while self._advances and now - self._advances[0] > RATE_WINDOW_S:
            self._advances.popleft()

    def seeked(self, step: int, now: float) -> None:
        """A client moved the time while playing: go on from ``step``."""
        if self.playing:
            self._restart(step, now, fresh=False)

    # ------------------------------------------------------------ reporting

    def steps_per_s(self, now: float) -> float:
        recent = [t for t in self._advances if now - t <= RATE_WINDOW_S]
        if len(recent) < 2:
            return 0.0
        return (len(recent) - 1) / max(recent[-1] - recent[0], 1e-9)

    def state(self, current: int, now: float) -> dict[str, Any]:
        """The ``playback`` map of docs/protocol.md#play."""
        return {
            "playing": self.playing,
            "rate": self.rate,
            "mode": self.mode,
            "loop": self.loop,
            "steps": [self.first, self.last],
            "step": current,
            "shown": self.shown,
            "skipped": self.skipped,
            "skipped_steps": list(self.skipped_steps),
            "waited": self.waited,
            "unreadable": {str(k): v for k, v in sorted(self.bad.items())},
            "steps_per_s": self.steps_per_s(now),
        }

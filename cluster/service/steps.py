"""A worker's window of a time series: its own brick of a few steps, read ahead in a thread.

::

    host's frame command / hold command --window [t+1, t+2, ...]--> StepWindow.want
        keeps the first ``prefetch`` of them (and the step shown), lets the rest go
        a reader thread reads the wanted steps it lacks, in order
    frame of step t --StepWindow.get(t)--> the brick (read now if it is not held)
    every report --StepWindow.held()--> the steps held, so the host advances only
        to a step every worker holds

Reading inflates gzip chunks with zlib outside HDF5's lock
(:func:`cluster.volume.series_file.read_step`), so the reader thread runs
while the main thread renders. ``slow`` delays the read of given steps, for
the tests of late data (``NPR_CLUSTER_SLOW_STEPS``, "STEP:SECONDS,...").
"""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Callable
from typing import Any

from cluster.errors import UserError
from cluster.service.options import DEFAULT_PREFETCH
from cluster.volume import open_prepared_series

#: Failure injection for tests: "STEP:SECONDS[,STEP:SECONDS...]" delays those steps' reads.
SLOW_STEPS_ENV = "NPR_CLUSTER_SLOW_STEPS"


def slow_steps(text: str | None = None) -> dict[int, float]:
    """The delays of :data:`SLOW_STEPS_ENV` (or ``text``); ValueError naming a bad entry."""
    raw = os.environ.get(SLOW_STEPS_ENV, "") if text is None else text
    out: dict[int, float] = {}
    for item in filter(None, (p.strip() for p in raw.split(","))):
        step, sep, seconds = item.partition(":")
        try:
            out[int(step)] = float(seconds) if sep else 0.0
        except ValueError:
            raise ValueError(f"{SLOW_STEPS_ENV}: {item!r} is not STEP:SECONDS") from None
    return out


class UnreadableStep(UserError):
    """A step of the series could not be read (a damaged file): that step only."""

    def __init__(self, step: int, message: str) -> None:
        super().__init__(message)
        self.step = step


class StepWindow:
    """Brick ``index`` of the prepared series at ``path``, a window of steps at a time.

    :meth:`get` gives what the reader made of the step: the brick as read, or
    ``prepare(brick)`` once :attr:`prepare` is set.
    """

    def __init__(
        self,
        path: str,
        index: int,
        prefetch: int = DEFAULT_PREFETCH,
        slow: dict[int, float] | None = None,
    ) -> None:
        if prefetch < 1:
            raise ValueError(f"prefetch must be at least 1, got {prefetch}")
        self.index, self.prefetch = index, prefetch
        self.slow = dict(slow or {})
        self._series = open_prepared_series(path)
        self.steps = len(self._series)
        self._cond = threading.Condition()
        self._held: dict[int, Any] = {}
        self._wanted: list[int] = []
        self._shown: int | None = None
        self._reading: int | None = None
        self._failed: dict[int, str] = {}  # steps whose read failed, and why
        self._closed = False
        #: Made of each brick read from then on, in the reader thread (the renderer's
        #: prepare_step: what a swap would do); None keeps the bricks as read.
        self.prepare: Callable[[Any], Any] | None = None
        self._thread = threading.Thread(target=self._run, name="step-reader", daemon=True)
        self._thread.start()

    @property
    def meta(self) -> Any:
        return self._series.meta

    # ------------------------------------------------------------ main thread

    def want(self, window: list[int], shown: int | None = None) -> None:
        """Hold ``shown`` and the first ``prefetch`` steps of ``window``; let the rest go."""
        wanted = [int(t) for t in window if 0 <= int(t) < self.steps][: self.prefetch]
        with self._cond:
            if shown is not None:
                self._shown = shown
            self._wanted = wanted
            for t in list(self._held):
                if t != self._shown and t not in wanted:
                    del self._held[t]
            self._cond.notify_all()

    def held(self) -> list[int]:
        with self._cond:
            return sorted(self._held)

    def failed(self) -> dict[int, str]:
        """The steps whose read failed, and why (they are never held)."""
        with self._cond:
            return dict(self._failed)

    def get(self, t: int) -> Any:
        """Brick ``index`` of step ``t``: held, being read (waited for), or read now."""
        t = self._series.check_step(t)
        with self._cond:
            self._shown = t
            while self._reading == t:
                self._cond.wait(0.05)
            if t in self._failed:
                raise UnreadableStep(t, self._failed[t])
            if t in self._held:
                return self._held[t]
        brick = self._fetch(t)
        with self._cond:
            if brick is None:
                raise UnreadableStep(t, self._failed[t])
            self._held[t] = brick
        return brick

    def close(self) -> None:
        with self._cond:
            self._closed = True
            self._cond.notify_all()
        self._thread.join(timeout=5.0)
        self._series.close()

    # ------------------------------------------------------------ reader thread

    def _fetch(self, t: int) -> Any | None:
        """Step ``t`` read (and prepared); None when it cannot be read (the reason is kept)."""
        delay = self.slow.get(t, 0.0)
        if delay:
            time.sleep(delay)
        try:
            brick = self._series.brick(self.index, t)
        except UserError as exc:
            with self._cond:
                self._failed[t] = str(exc)
            return None
        prepare = self.prepare
        return brick if prepare is None else prepare(brick)

    def _next(self) -> int | None:
        for t in self._wanted:
            if t not in self._held and t not in self._failed:
                return t
        return None

    def _run(self) -> None:
        while True:
            with self._cond:
                while not self._closed and (t := self._next()) is None:
                    self._cond.wait()
                if self._closed or t is None:
                    return
                self._reading = t
            brick = self._fetch(t)  # an unreadable one is never held; its frame says why
            with self._cond:
                self._reading = None
                if brick is not None and (t in self._wanted or t == self._shown):
                    self._held[t] = brick
                self._cond.notify_all()

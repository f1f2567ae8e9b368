"""Play a time series on a running service and watch the steps its frames show.

::

    hello (volume.steps T) -> subscribe -> seek A -> play(A..B, rate, mode, loop)
        pushed frames: header ``step`` in arrival order -> shown, out of order, never shown
        once a second: stats' ``playback`` map -> a progress report
    the end: B shown (no loop), ``seconds`` up, the host stopped, or Ctrl-C -> pause

The service is left paused on the last step shown (its still refines), with
the range, rate, mode and loop of this play. The counts of the frames are the
client's own; ``skipped`` and ``waited`` are the host's (docs/protocol.md#play).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

from cluster.client.client import Client, ClientError, ClientTimeout
from cluster.protocol.errors import E_BAD_VALUE, ProtocolError
from cluster.protocol.playback import MAX_RATE, MODES, REALTIME, play_rate

#: Seconds between progress reports (the host's ``stats``).
PROGRESS_S = 1.0
#: Runs of consecutive steps written out in a summary (the rest are counted).
RUNS_SHOWN = 16


def parse_steps(text: str) -> tuple[int | None, int | None]:
    """``A:B``, ``A:``, ``:B`` or ``:`` (step indices, both ends included; an
    empty end is the series' own). ValueError says what is wrong."""
    head, colon, tail = text.partition(":")
    if not colon:
        raise ValueError(f"--steps must be a range A:B of step indices (A:A for one), got {text!r}")
    ends: list[int | None] = []
    for part in (head.strip(), tail.strip()):
        if not part:
            ends.append(None)
            continue
        if not part.isdigit():
            raise ValueError(f"--steps {text}: {part!r} is not a step index (an integer >= 0)")
        ends.append(int(part))
    first, last = ends
    if first is not None and last is not None and first > last:
        raise ValueError(f"--steps {text}: the first step {first} is after the last {last}")
    return first, last


def series_range(
    hello: dict[str, Any], first: int | None, last: int | None
) -> tuple[int, int, list[float]]:
    """``(A, B, times)`` of the served series for the asked ends (None: the series').

    ClientError (``bad_value``): the volume is not a time series, or the range
    leaves it (field ``steps``).
    """
    volume = hello.get("volume") or {}
    count = int(volume.get("steps", 1))
    times = [float(t) for t in volume.get("times") or range(count)]
    if count <= 1:
        name = volume.get("name") or "the volume"
        raise ClientError(f"{name} is not a time series: nothing to play", E_BAD_VALUE, "playing")
    a = 0 if first is None else first
    b = count - 1 if last is None else last
    if not 0 <= a <= b < count:
        raise ClientError(
            f"--steps {a}:{b} is outside the series: its steps are 0..{count - 1}",
            E_BAD_VALUE,
            "steps",
        )
    return a, b, times


def check_rate(rate: float) -> float:
    """A playback rate the host takes (the protocol's ``play_rate``); ValueError naming --rate."""
    try:
        play_rate(rate)
    except ProtocolError:
        raise ValueError(
            f"--rate must be in (0, {MAX_RATE:g}] steps per second, got {rate:g}"
        ) from None
    return rate


class Watch:
    """The steps of the frames of one play (A..B), in arrival order.

    A backward move is a new pass when looping (in steps mode only a move to
    A: every step comes in order), else the step came out of order.
    """

    def __init__(self, first: int, last: int, mode: str, loop: bool) -> None:
        self.first, self.last = first, last
        self.mode, self.loop = mode, loop
        self.order: list[int] = []  # each new step once per arrival
        self.out_of_order: list[int] = []
        self.seen: set[int] = set()
        self.passes = 0
        self.arrivals: list[float] = []  # when each entry of order arrived

    @property
    def step(self) -> int | None:
        return self.order[-1] if self.order else None

    def add(self, step: int, now: float) -> bool:
        """A frame showed ``step``; True when it is a new step (not a refinement)."""
        previous = self.step
        if step == previous:
            return False
        if previous is None or (step < previous and self._wraps(step)):
            self.passes += 1
        elif step < previous or not self.first <= step <= self.last:
            self.out_of_order.append(step)
        self.order.append(step)
        self.arrivals.append(now)
        self.seen.add(step)
        return True

    def _wraps(self, step: int) -> bool:
        return self.loop and (self.mode == REALTIME or step == self.first)

    @property
    def never_shown(self) -> list[int]:
        return [s for s in range(self.first, self.last + 1) if s not in self.seen]

    def steps_per_s(self) -> float:
        """New steps per second between the first frame and the latest new step."""
        if len(self.arrivals) < 2:
            return 0.0
        return (len(self.arrivals) - 1) / max(self.arrivals[-1] - self.arrivals[0], 1e-9)


def play_series(
    client: Client,
    first: int | None = None,
    last: int | None = None,
    rate: float = 10.0,
    mode: str = "steps",
    loop: bool = False,
    seconds: float | None = None,
    progress: Callable[[dict[str, Any]], None] | None = None,
    encoding: str = "jpeg",
) -> dict[str, Any]:
    """Play steps ``first..last`` once (``loop``: until ``seconds`` or Ctrl-C); the result.

    ``progress`` gets :func:`report`'s map about once a second. A host that
    shows no new step for ``client.timeout`` seconds while playing raises
    ClientTimeout; bad ranges and 3-D volumes raise ClientError (``bad_value``).
    """
    if mode not in MODES:
        raise ValueError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")
    hello = client.hello()
    a, b, times = series_range(hello, first, last)
    if (hello.get("playback") or {}).get("playing"):
        client.pause()  # this play's counts start afresh
    client.subscribe(encoding)
    version = hello["version"]
    if hello["view"].get("time", 0) != a:
        version = client.patch_view({"time": a})["version"]
    watch = Watch(a, b, mode, loop)
    host = client.play(True, rate=rate, mode=mode, loop=loop, steps=[a, b])
    t0 = time.monotonic()
    try:
        stopped = _follow(client, watch, version, t0, seconds, times, progress)
    except KeyboardInterrupt:
        stopped = "interrupted"
    elapsed = time.monotonic() - t0
    if stopped != "end":
        client.pause()
    host = client.stats().get("playback") or host
    client.unsubscribe()
    return report(watch, times, host, elapsed, rate=rate, stopped=stopped)


def _follow(
    client: Client,
    watch: Watch,
    version: int,
    t0: float,
    seconds: float | None,
    times: list[float],
    progress: Callable[[dict[str, Any]], None] | None,
) -> str:
    """Take frames until the play ends; why it ended (``end``, ``seconds``, ``paused``)."""
    saved = client.timeout
    deadline = math.inf if seconds is None else t0 + seconds
    next_poll = t0 + PROGRESS_S
    last_new = t0
    ending = False  # the host stopped: take the frames already here, then end
    try:
        while True:
            now = time.monotonic()
            if now >= deadline:
                return "seconds"
            client.timeout = 1e-3 if ending else max(1e-3, min(next_poll, deadline) - now)
            try:
                _, header = client.next_frame()
            except ClientTimeout:
                if ending:
                    return "end" if watch.step == watch.last else "paused"
                header = None
            if header is not None and header.get("version", 0) >= version:
                now = time.monotonic()
                if watch.add(int(header.get("step", 0)), now):
                    last_new = now
                if not watch.loop and watch.step == watch.last:
                    return "end"
            now = time.monotonic()
            if now < next_poll or ending:
                continue
            next_poll = now + PROGRESS_S
            client.timeout = saved
            host = client.stats().get("playback") or {}
            if progress is not None:
                progress(report(watch, times, host, now - t0))
            if not host.get("playing"):
                ending = True
            elif now - last_new > saved:
                raise ClientTimeout(
                    f"no new step for {saved:g} s: playback is stuck at step {watch.step} "
                    f"(the host waited for data {host.get('waited', 0)} times)",
                    code="timeout",
                )
    finally:
        client.timeout = saved


def report(
    watch: Watch,
    times: list[float],
    host: dict[str, Any],
    elapsed: float,
    rate: float | None = None,
    stopped: str | None = None,
) -> dict[str, Any]:
    """What a play showed: the frames' steps and the host's playback counts (plain data)."""
    step = watch.step
    return {
        "steps": [watch.first, watch.last],
        "mode": watch.mode,
        "loop": watch.loop,
        "rate": rate if rate is not None else host.get("rate"),
        "stopped": stopped,
        "seconds": elapsed,
        "step": step,
        "time": None if step is None or step >= len(times) else times[step],
        "shown": len(watch.order),
        "passes": watch.passes,
        "steps_per_s": watch.steps_per_s(),
        "order": runs(watch.order),
        "out_of_order": watch.out_of_order,
        "never_shown": watch.never_shown,
        "host": {
            key: host.get(key) for key in ("step", "shown", "skipped", "skipped_steps", "waited")
        }
        | {"steps_per_s": host.get("steps_per_s")},
    }


def runs(steps: list[int]) -> list[list[int]]:
    """``steps`` as runs ``[first, last]`` of consecutive rising steps, in order."""
    out: list[list[int]] = []
    for step in steps:
        if out and step == out[-1][1] + 1:
            out[-1][1] = step
        else:
            out.append([step, step])
    return out


def runs_text(spans: list[list[int]]) -> str:
    """Runs as ``0..4 6 8..11`` (``2..5 x3``: three alike in a row; at most
    :data:`RUNS_SHOWN`, then how many more); ``none``."""
    if not spans:
        return "none"
    repeats: list[tuple[list[int], int]] = []  # a loop's passes: one span, counted
    for span in spans:
        if repeats and repeats[-1][0] == span:
            repeats[-1] = (span, repeats[-1][1] + 1)
        else:
            repeats.append((span, 1))
    words = [
        (f"{a}" if a == b else f"{a}..{b}") + (f" x{n}" if n > 1 else "")
        for (a, b), n in repeats[:RUNS_SHOWN]
    ]
    if len(repeats) > RUNS_SHOWN:
        words.append(f"(+{len(repeats) - RUNS_SHOWN} runs)")
    return " ".join(words)


def format_progress(result: dict[str, Any]) -> str:
    """One progress line: the step now, steps shown, the host's rate and counts."""
    host = result["host"]
    at = "" if result["time"] is None else f" (time {result['time']:g})"
    return (
        f"step {result['step']}{at}: {result['shown']} shown, "
        f"{host.get('steps_per_s') or 0.0:.1f} steps/s, skipped {host.get('skipped', 0)}, "
        f"waited {host.get('waited', 0)}"
    )


def format_summary(result: dict[str, Any]) -> str:
    """The one summary line of a play."""
    a, b = result["steps"]
    host = result["host"]
    skipped = host.get("skipped") or 0
    skipped_text = f"{skipped} ({runs_text(runs(host['skipped_steps']))})" if skipped else "0"
    loop = ", loop" if result["loop"] else ""
    ended = "" if result["stopped"] in ("end", "seconds") else f" [{result['stopped']}]"
    return (
        f"steps {a}..{b} ({result['mode']} mode{loop}, {result['rate']:g} steps/s asked): "
        f"{result['shown']} shown in {result['seconds']:.2f} s, "
        f"{result['steps_per_s']:.1f} steps/s; order {runs_text(result['order'])}; "
        f"out of order: {runs_text(runs(result['out_of_order']))}; "
        f"never shown: {runs_text(runs(result['never_shown']))}; "
        f"host: skipped {skipped_text}, waited {host.get('waited') or 0}{ended}"
    )

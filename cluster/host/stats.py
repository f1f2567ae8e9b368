"""Per-frame instrumentation: aggregate over ranks, fps window, JSON-lines log."""

from __future__ import annotations

import json
import time
from collections import deque
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import IO, Any

Breakdown = dict[str, dict[str, float]]

#: The fps window: the frames of the last WINDOW_S seconds, at most WINDOW_FRAMES.
WINDOW_S = 5.0
WINDOW_FRAMES = 30


def aggregate(per_rank: Iterable[Mapping[str, float]], host: Mapping[str, float]) -> Breakdown:
    """``{stage: {"max", "mean"}}`` over the ranks that report each stage.

    A stage missing on some ranks (e.g. ``swap_2`` on a rank folded away)
    is averaged over the ranks that have it. Host-only stages have
    ``max == mean``.
    """
    values: dict[str, list[float]] = {}
    for times in per_rank:
        for key, value in times.items():
            values.setdefault(key, []).append(float(value))
    out: Breakdown = {
        key: {"max": max(vals), "mean": sum(vals) / len(vals)} for key, vals in values.items()
    }
    for key, value in host.items():
        out[key] = {"max": float(value), "mean": float(value)}
    return out


def mean_breakdown(frames: Iterable[Breakdown]) -> Breakdown:
    """Stage-wise mean of several breakdowns (of ``max`` and of ``mean``)."""
    sums: dict[str, list[float]] = {}
    for b in frames:
        for key, agg in b.items():
            acc = sums.setdefault(key, [0.0, 0.0, 0.0])
            acc[0] += agg["max"]
            acc[1] += agg["mean"]
            acc[2] += 1
    return {k: {"max": a[0] / a[2], "mean": a[1] / a[2]} for k, a in sums.items()}


class FrameWindow:
    """Frame times and breakdowns of the recent past."""

    def __init__(self, seconds: float = WINDOW_S, frames: int = WINDOW_FRAMES) -> None:
        self.seconds = seconds
        self._items: deque[tuple[float, Breakdown]] = deque(maxlen=frames)
        self.count = 0

    def add(self, breakdown: Breakdown, when: float | None = None) -> None:
        self._items.append((time.monotonic() if when is None else when, breakdown))
        self.count += 1

    def _recent(self, now: float | None = None) -> list[tuple[float, Breakdown]]:
        now = time.monotonic() if now is None else now
        return [(t, b) for t, b in self._items if now - t <= self.seconds]

    def fps(self, now: float | None = None) -> float:
        """Frames per second over the window (0 with fewer than 2 frames)."""
        recent = self._recent(now)
        if len(recent) < 2:
            return 0.0
        span = recent[-1][0] - recent[0][0]
        return (len(recent) - 1) / span if span > 0 else 0.0

    def mean(self, now: float | None = None) -> Breakdown:
        return mean_breakdown(b for _, b in self._recent(now))

    @property
    def last(self) -> Breakdown:
        return self._items[-1][1] if self._items else {}


class FrameLog:
    """One JSON object per line per frame (``--log FILE``); no-op without a path."""

    def __init__(self, path: str | Path | None) -> None:
        self._file: IO[str] | None = None
        if path is not None:
            self._file = open(path, "a", encoding="utf-8")  # noqa: SIM115 - closed in close()

    def write(self, record: Mapping[str, Any]) -> None:
        if self._file is not None:
            self._file.write(json.dumps(record, separators=(",", ":")) + "\n")
            self._file.flush()

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None

    def __enter__(self) -> FrameLog:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

"""Input-to-display latency as reported by the pages, and gateway counters.

Pages measure ``display time - input time`` on their own clock and send the
samples (milliseconds) to the gateway, which keeps the most recent ones and
serves their percentiles at ``GET /metrics`` for benchmarks (the one rule of
:func:`cluster.summary.percentile`: linear between order statistics).
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Iterable
from typing import Any

from cluster.summary import percentile

#: Samples kept (over all sessions) for the percentiles.
WINDOW = 2000
#: Largest latency sample accepted, in milliseconds (anything larger is a
#: page with a broken clock, not a measurement).
MAX_SAMPLE_MS = 600_000.0


class Metrics:
    """Counters and latency samples shared by all sessions of a gateway."""

    def __init__(self, window: int = WINDOW) -> None:
        self.latency_ms: deque[float] = deque(maxlen=window)
        self.started = time.monotonic()
        self.sessions_open = 0
        self.sessions_total = 0
        self.frames_sent = 0
        self.frames_draft = 0
        self.frames_superseded = 0  # pushed by the host, replaced by a newer one unsent
        self.inputs = 0
        self.inputs_coalesced = 0
        self.rejected_connections = 0
        self.host_errors = 0
        self.latency_samples_total = 0
        self.thumbnails_rendered = 0  # preset thumbnails asked of the host (cluster.web.thumbnails)
        self.thumbnails_cached = 0  # ... and those answered from the cache

    def add_latency(self, samples: Iterable[Any]) -> int:
        """Add valid samples (finite, 0..MAX_SAMPLE_MS); returns how many were kept."""
        kept = 0
        for value in samples:
            if isinstance(value, bool) or not isinstance(value, int | float):
                continue
            v = float(value)
            if math.isfinite(v) and 0.0 <= v <= MAX_SAMPLE_MS:
                self.latency_ms.append(v)
                kept += 1
        self.latency_samples_total += kept
        return kept

    def snapshot(self) -> dict[str, Any]:
        """The JSON body of ``GET /metrics``."""
        lat = list(self.latency_ms)
        return {
            "uptime_s": round(time.monotonic() - self.started, 3),
            "sessions_open": self.sessions_open,
            "sessions_total": self.sessions_total,
            "frames_sent": self.frames_sent,
            "frames_draft": self.frames_draft,
            "frames_superseded": self.frames_superseded,
            "inputs": self.inputs,
            "inputs_coalesced": self.inputs_coalesced,
            "rejected_connections": self.rejected_connections,
            "host_errors": self.host_errors,
            "thumbnails": {"rendered": self.thumbnails_rendered, "cached": self.thumbnails_cached},
            "latency_ms": {
                "count": len(lat),
                "total": self.latency_samples_total,
                "p50": percentile(lat, 50) if lat else None,
                "p95": percentile(lat, 95) if lat else None,
                "max": max(lat) if lat else None,
            },
        }

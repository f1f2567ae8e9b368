"""The ``play`` request of a time series (docs/protocol.md#play): its fields, validated.

Pure Python: the host front and the clients both use it. The fields are
checked for type and range here; that ``steps`` lies inside the series is
the host's check (it knows the step count).
"""

from __future__ import annotations

import math
from typing import Any

from cluster.protocol.errors import E_BAD_VALUE, ProtocolError, quote

PLAY = "play"
#: Playback modes: every step in order (waiting for late data), or wall-clock time (skipping).
STEPS = "steps"
REALTIME = "realtime"
MODES = (STEPS, REALTIME)
#: Highest playback rate (steps per second) a client may ask for.
MAX_RATE = 240.0
#: Fields of a ``play`` request besides the common ones; all but ``playing`` optional.
FIELDS = ("playing", "rate", "mode", "loop", "steps")


def _bool(header: dict[str, Any], name: str) -> bool | None:
    value = header.get(name)
    if value is not None and not isinstance(value, bool):
        raise ProtocolError(E_BAD_VALUE, f"{name} must be true or false, got {quote(value)}", name)
    return value


def play_rate(value: Any) -> float | None:
    """A ``play`` request's ``rate``: steps per second in (0, MAX_RATE], None when absent."""
    if value is None:
        return None
    ok = isinstance(value, int | float) and not isinstance(value, bool)
    if not ok or not math.isfinite(float(value)) or not 0 < float(value) <= MAX_RATE:
        raise ProtocolError(
            E_BAD_VALUE,
            f"rate must be a number of steps per second in (0, {MAX_RATE:g}], got {quote(value)}",
            "rate",
        )
    return float(value)


def _steps(value: Any) -> tuple[int, int] | None:
    if value is None:
        return None
    ok = (
        isinstance(value, list | tuple)
        and len(value) == 2
        and all(isinstance(v, int) and not isinstance(v, bool) and v >= 0 for v in value)
    )
    if not ok or value[0] > value[1]:
        raise ProtocolError(
            E_BAD_VALUE,
            f"steps must be [first, last], step indices with first <= last, got {quote(value)}",
            "steps",
        )
    return int(value[0]), int(value[1])


def play_request(header: dict[str, Any]) -> dict[str, Any]:
    """The body of a ``play`` request: ``playing`` and the optional fields it gave (None: keep)."""
    playing = _bool(header, "playing")
    if playing is None:
        raise ProtocolError(E_BAD_VALUE, "play needs a field 'playing' (true or false)", "playing")
    mode = header.get("mode")
    if mode is not None and mode not in MODES:
        raise ProtocolError(
            E_BAD_VALUE, f"mode must be one of {', '.join(MODES)}, got {quote(mode)}", "mode"
        )
    return {
        "playing": playing,
        "rate": play_rate(header.get("rate")),
        "mode": mode,
        "loop": _bool(header, "loop"),
        "steps": _steps(header.get("steps")),
    }

"""What a starting service tells its clients: the ``status`` map and ``ready``.

The host binds its front before it prepares anything and answers ``hello``
and ``stats`` at once (docs/protocol.md, "Start-up")::

    hello/stats reply:  ready: false, status: {state, fraction, message, elapsed_s}
    any other request:  error not_ready (the message says what the service is doing)
    once ready:         ready: true, status.state "ready", and the full hello

``state`` goes ``starting`` -> ``preparing`` (the volume; ``fraction`` done)
-> ``loading`` (the workers read their bricks) -> ``compiling`` (they build
their renderers: numba kernels or GL shaders) -> ``ready``, or ``failed``.
Pure Python: the host builds the map, clients check it with :func:`parse_status`.
"""

from __future__ import annotations

import math
from typing import Any, TypeGuard

STARTING = "starting"
PREPARING = "preparing"
LOADING = "loading"
COMPILING = "compiling"
READY = "ready"
FAILED = "failed"
STATES = (STARTING, PREPARING, LOADING, COMPILING, READY, FAILED)
#: What each state means, for a status line ("preparing the volume 40%").
LABELS = {
    STARTING: "starting",
    PREPARING: "preparing the volume",
    LOADING: "loading bricks",
    COMPILING: "compiling kernels",
    READY: "ready",
    FAILED: "failed to start",
}
#: Longest ``message`` a host sends (and a client shows).
MAX_MESSAGE_CHARS = 200


def make_status(
    state: str, fraction: float | None = None, message: str = "", elapsed_s: float = 0.0
) -> dict[str, Any]:
    """The ``status`` map; ``fraction`` in [0, 1] or None (unknown)."""
    if state not in STATES:
        raise ValueError(f"unknown start-up state {state!r}")
    if fraction is not None:
        fraction = min(1.0, max(0.0, float(fraction)))
    return {
        "state": state,
        "fraction": fraction,
        "message": (message or LABELS[state])[:MAX_MESSAGE_CHARS],
        "elapsed_s": round(float(elapsed_s), 3),
    }


READY_STATUS = make_status(READY, 1.0)


def ready_fields() -> dict[str, Any]:
    """The start-up fields of a ready host's ``hello`` and ``stats`` replies."""
    return {"ready": True, "status": READY_STATUS}


def parse_status(reply: dict[str, Any]) -> dict[str, Any]:
    """The status of a ``hello`` or ``stats`` reply, checked (a host that predates
    the field is ready). Anything malformed reads as unknown, never as an error."""
    raw = reply.get("status")
    ready = reply.get("ready", True)
    if not isinstance(raw, dict):
        return make_status(READY if ready is not False else STARTING, None)
    state = raw.get("state")
    if state not in STATES:
        state = STARTING if ready is False else READY
    fraction = raw.get("fraction")
    if not _finite(fraction):
        fraction = None
    message = raw.get("message")
    elapsed = raw.get("elapsed_s")
    elapsed_s = float(elapsed) if _finite(elapsed) else 0.0
    return make_status(state, fraction, message if isinstance(message, str) else "", elapsed_s)


def _finite(value: Any) -> TypeGuard[float]:
    return (
        isinstance(value, int | float)
        and not isinstance(value, bool)
        and math.isfinite(float(value))
    )


def is_ready(reply: dict[str, Any]) -> bool:
    """Whether a ``hello`` reply comes from a host that serves frames."""
    return reply.get("ready", True) is not False


def describe(status: dict[str, Any]) -> str:
    """One line: ``preparing the volume: bricks 40%`` (the message, and the
    fraction where the message does not count already: workers say "1 of 2")."""
    text = str(status.get("message") or LABELS.get(status.get("state", ""), "starting"))
    fraction = status.get("fraction")
    if isinstance(fraction, float | int) and status.get("state") in (STARTING, PREPARING):
        text += f" {100 * fraction:.0f}%"
    return text

"""Errors of the wire protocol: the ``code`` values of ``error`` replies and :class:`ProtocolError`.

Kept apart from :mod:`cluster.protocol.messages` (which re-exports every name
here, so clients write ``messages.E_BAD_VALUE``) only to keep that module small.
"""

from __future__ import annotations

from typing import Any

#: Longest excerpt of a client's value quoted back in an error message.
MAX_QUOTE_CHARS = 60

# Error codes (``code`` of an ``error`` reply).
E_BAD_MESSAGE = "bad_message"  # undecodable header, not a map, missing/mistyped field
E_UNKNOWN_REQUEST = "unknown_request"  # ``type`` not in REQUEST_TYPES
E_VERSION = "version_mismatch"  # ``v`` differs from PROTOCOL_VERSION
E_BAD_VALUE = "bad_value"  # a protocol field out of range (encoding, quality)
E_BAD_VIEW = "bad_view"  # the view document was rejected (message names the field)
E_BAD_STYLE = "bad_style"  # the style document was rejected (message names the field)
E_WORKER = "worker_failure"  # a worker raised; the service is going down
E_SHUTDOWN = "shutdown"  # the service is shutting down
E_INTERNAL = "internal_error"  # the host failed to handle a request; it keeps serving
E_EVICTED = "evicted"  # too many clients: this subscription ended (id = the subscribe's id)
E_NOT_READY = "not_ready"  # the service is still starting (cluster/protocol/startup.py)
ERROR_CODES = (
    E_BAD_MESSAGE,
    E_UNKNOWN_REQUEST,
    E_VERSION,
    E_BAD_VALUE,
    E_BAD_VIEW,
    E_BAD_STYLE,
    E_WORKER,
    E_SHUTDOWN,
    E_INTERNAL,
    E_EVICTED,
    E_NOT_READY,
)


class ProtocolError(Exception):
    """A message that breaks the protocol; becomes an ``error`` reply."""

    def __init__(self, code: str, message: str, field: str | None = None) -> None:
        super().__init__(message)
        self.code = code
        self.message = message
        self.field = field


def quote(value: Any) -> str:
    """``repr(value)`` cut to MAX_QUOTE_CHARS, for error messages (never echo megabytes)."""
    text = repr(value)
    if len(text) > MAX_QUOTE_CHARS:
        text = text[: MAX_QUOTE_CHARS - 3] + "..."
    return text

"""The ZeroMQ ROUTER front: the only host module that imports zmq.

A thin shell: bind, receive every waiting request, send without ever
blocking. Send outcomes are reported, not hidden, so the service can keep at
most one undelivered frame per subscriber (see :mod:`cluster.host.service`).
"""

from __future__ import annotations

import errno
from typing import Any

import zmq

from cluster import security
from cluster.errors import UserError
from cluster.protocol.messages import MAX_HEADER_BYTES

#: Per-peer send queue (messages). Small on purpose: a subscriber that does
#: not read holds at most this many frames in ZeroMQ, plus one in the host.
SNDHWM = 4
#: Incoming requests buffered per peer before ZeroMQ stops reading from it.
RCVHWM = 1000

SENT = "sent"
FULL = "full"  # the peer's queue is at its high-water mark: try later or drop
GONE = "gone"  # the peer disconnected


def _endpoint(bind: str) -> str:
    # ZeroMQ spells "any free port" as '*'; accept the familiar ':0' too.
    if bind.startswith("tcp://") and bind.endswith(":0"):
        return bind[:-2] + ":*"
    return bind


class Front:
    """ROUTER socket bound to ``bind``; ``address`` is the resolved endpoint."""

    def __init__(self, bind: str, keys: Any = None, sndhwm: int = SNDHWM) -> None:
        self._ctx = zmq.Context()
        self._auth = None
        sock = self._ctx.socket(zmq.ROUTER)
        sock.setsockopt(zmq.LINGER, 0)
        sock.setsockopt(zmq.SNDHWM, sndhwm)
        sock.setsockopt(zmq.RCVHWM, RCVHWM)
        sock.setsockopt(zmq.ROUTER_MANDATORY, 1)
        sock.setsockopt(zmq.MAXMSGSIZE, MAX_HEADER_BYTES + 4096)
        if keys is not None:
            security.apply_server(sock, keys)
            self._auth = security.start_authenticator(self._ctx, keys)
        try:
            sock.bind(_endpoint(bind))
        except zmq.ZMQError as exc:
            sock.close(0)
            self._stop_auth()
            self._ctx.term()
            raise UserError(f"cannot bind --bind {bind!r}: {exc}") from None
        self._sock = sock
        self._poller = zmq.Poller()
        self._poller.register(sock, zmq.POLLIN)
        self.address = sock.getsockopt_string(zmq.LAST_ENDPOINT)
        self._closed = False

    def poll(self, timeout_s: float) -> bool:
        """Wait up to ``timeout_s`` for a request; True when one is waiting."""
        return bool(self._poller.poll(max(0, int(timeout_s * 1000))))

    def receive_all(self, limit: int = 10000) -> list[tuple[bytes, list[bytes]]]:
        """Every waiting request as ``(identity, frames)``, without blocking."""
        out: list[tuple[bytes, list[bytes]]] = []
        while len(out) < limit:
            try:
                frames = self._sock.recv_multipart(zmq.NOBLOCK)
            except zmq.Again:
                break
            if len(frames) >= 1:
                out.append((frames[0], frames[1:]))
        return out

    def send(self, identity: bytes, frames: list[Any]) -> str:
        """Send one message to a peer: SENT, FULL or GONE; never blocks."""
        for attempt in range(2):
            try:
                self._sock.send_multipart([identity, *frames], flags=zmq.NOBLOCK, copy=False)
            except zmq.Again:
                if attempt == 0:
                    # The I/O thread may have drained the pipe already; reading
                    # EVENTS makes this thread process that news (never blocks).
                    self._sock.getsockopt(zmq.EVENTS)
                    continue
                return FULL
            except zmq.ZMQError as exc:
                if exc.errno == errno.EHOSTUNREACH:
                    return GONE
                raise
            return SENT
        return FULL

    def _stop_auth(self) -> None:
        if self._auth is not None:
            self._auth.stop()
            self._auth = None

    def close(self, linger_s: float = 0.0) -> None:
        """Close the socket (``linger_s`` lets final messages go out); idempotent."""
        if self._closed:
            return
        self._closed = True
        self._sock.close(linger=int(linger_s * 1000))
        self._stop_auth()
        self._ctx.term()

    release = close

    def __enter__(self) -> Front:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

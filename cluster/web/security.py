"""Who may open a WebSocket: the per-launch token and the Origin check.

The gateway prints ``http://HOST:PORT/?token=...`` at start. The page passes
that token on its WebSocket URL; a missing or wrong token is refused (403).
A browser also sends ``Origin``: it must name the page's own host and port,
so another site open in the same browser cannot drive the service. Clients
that are not browsers send no Origin; they still need the token.
"""

from __future__ import annotations

import hmac
import secrets
from urllib.parse import urlsplit

TOKEN_BYTES = 18


def new_token() -> str:
    """A fresh random token (URL-safe, 24 characters)."""
    return secrets.token_urlsafe(TOKEN_BYTES)


def token_ok(presented: str | None, expected: str) -> bool:
    """Constant-time comparison; a missing token never matches."""
    if not presented:
        return False
    return hmac.compare_digest(presented.encode(), expected.encode())


def origin_ok(origin: str | None, host: str | None) -> bool:
    """True when there is no Origin (not a browser) or it names ``host``.

    ``host`` is the request's ``Host`` header (``name:port``); the Origin's
    scheme must be http or https and its ``netloc`` must equal it exactly
    (case-insensitive), so ``http://127.0.0.1:8080`` passes for host
    ``127.0.0.1:8080`` while ``http://evil.example`` and
    ``http://127.0.0.1:9999`` do not. The literal ``null`` origin (sandboxed
    frames, file:// pages) is refused.
    """
    if origin is None:
        return True
    if not host:
        return False
    parts = urlsplit(origin.strip())
    if parts.scheme not in ("http", "https") or not parts.netloc:
        return False
    netloc = parts.netloc.lower()
    want = host.lower()
    default_port = ":80" if parts.scheme == "http" else ":443"
    if netloc == want:
        return True
    # A browser leaves the default port out of Origin; Host may or may not.
    return netloc + default_port == want or want + default_port == netloc

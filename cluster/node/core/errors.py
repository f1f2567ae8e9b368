"""The error a brick renderer raises when it cannot run here."""

from __future__ import annotations

from cluster.errors import InternalError


class RendererError(InternalError):
    """No brick renderer can run as asked (no EGL, GL too old, a shader failure, no numba)."""

"""The style document's error (a module of its own, so every part module can raise it)."""

from __future__ import annotations

from cluster.errors import UserError


class StyleError(UserError):
    """A style document (or patch) is invalid; the message names the field."""

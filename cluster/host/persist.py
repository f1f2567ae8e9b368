"""``serve --state FILE``: the session (view and style) survives a restart.

The file is a session document (docs/contract.md#session-document), so a
session saved from the page, a ``render --session`` file and a state file are
one format. The host writes the current view and style after every batch of
accepted updates (before their replies go out), atomically: a temporary file
in the same folder, then ``os.replace``. A reader therefore sees either the
old or the new state, never half of one. On start the file is read back; a
missing file means "start from --style/--view"; a damaged one (not JSON,
wrong format, a document the validators reject) gives a one-line warning, is
kept beside as ``FILE.bad`` for inspection, and the service starts from the
defaults: losing a saved view is better than refusing to serve. A session
for another volume applies as far as it fits (``cluster.style.session.fit``),
with a warning. State files of the earlier format (``"npr-cluster-state"``,
version 1: a view and a style) are still read.
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

from cluster.errors import UserError
from cluster.style import Style, View
from cluster.style.session import FORMAT, VERSION, Session, VolumeId, fit

#: The earlier state-file format, still read (a view and a style, no volume).
OLD_FORMAT = "npr-cluster-state"


def save(
    path: str | Path,
    view: dict[str, Any],
    style: dict[str, Any],
    volume: VolumeId | None = None,
) -> None:
    """Write the session document of ``view``, ``style`` (and ``volume``) atomically."""
    path = Path(path)
    doc: dict[str, Any] = {"format": FORMAT, "version": VERSION}
    if volume is not None:
        doc["volume"] = volume.to_dict()
    doc.update(view=view, style=style)
    data = json.dumps(doc, indent=1, allow_nan=False).encode()
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent or ".")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def load(path: str | Path) -> Session | None:
    """The :class:`Session` in ``path``; None when it does not exist.

    Raises :class:`ValueError` with a one-line reason when the file is damaged.
    """
    path = Path(path)
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        return None
    except OSError as exc:
        raise ValueError(f"cannot read it: {exc.strerror}") from None
    try:
        doc = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, ValueError) as exc:
        raise ValueError(f"not valid JSON ({exc})") from None
    if isinstance(doc, dict) and doc.get("format") == OLD_FORMAT:
        if doc.get("version") != 1:
            raise ValueError(f"state file version {doc.get('version')!r}, this program reads 1")
        doc = {
            "format": FORMAT,
            "version": VERSION,
            **{k: doc.get(k, {}) for k in ("view", "style")},
        }
    elif not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise ValueError(f"not a session or state file (no format={FORMAT!r})")
    try:
        return Session.from_dict(doc)
    except UserError as exc:
        raise ValueError(f"rejected document: {exc}") from None
    except (TypeError, ValueError, RecursionError) as exc:
        raise ValueError(f"rejected document: {exc}") from None


def restore(
    path: str | Path,
    warn: Callable[[str], Any],
    volume: VolumeId | None = None,
    current: tuple[View, Style] | None = None,
) -> tuple[View, Style] | None:
    """:func:`load` as ``(View, Style)``; a damaged file is moved to ``FILE.bad`` with a warning.

    With ``volume`` (the served one) and ``current`` (the view and style the
    service would start from), a session for another volume applies as far as
    it fits, and the warning says what was kept.
    """
    try:
        session = load(path)
    except ValueError as exc:
        bad = Path(f"{path}.bad")
        try:
            os.replace(path, bad)
            kept = f"; kept as {bad}"
        except OSError:
            kept = ""
        warn(f"state file {str(path)!r} is damaged ({exc}){kept}; starting from the defaults")
        return None
    if session is None:
        return None
    if volume is None or current is None:
        return session.view, session.style
    fitted = fit(session, volume, *current)
    if fitted.note:
        warn(f"state file {str(path)!r}: {fitted.note}")
    return fitted.view, fitted.style

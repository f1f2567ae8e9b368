"""``serve --state FILE``: the view and style survive a restart.

The host writes the current view and style after every batch of accepted
updates (before their replies go out), atomically: a temporary file in the
same folder, then ``os.replace``. A reader therefore sees either the old or
the new state, never half of one. On start the file is read back; a missing
file means "start from --style/--view"; a damaged one (not JSON, wrong
format, a document the validators reject) gives a one-line warning, is kept
beside as ``FILE.bad`` for inspection, and the service starts from the
defaults: losing a saved view is better than refusing to serve.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Any

from cluster.errors import UserError
from cluster.style import Style, View

FORMAT = "npr-cluster-state"
VERSION = 1


def save(path: str | Path, view: dict[str, Any], style: dict[str, Any]) -> None:
    """Write ``{"format", "version", "view", "style"}`` to ``path`` atomically."""
    path = Path(path)
    doc = {"format": FORMAT, "version": VERSION, "view": view, "style": style}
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


def load(path: str | Path) -> tuple[Any, Any] | None:
    """``(View, Style)`` from ``path``; None when it does not exist.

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
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise ValueError(f"not a state file (no format={FORMAT!r})")
    if doc.get("version") != VERSION:
        raise ValueError(f"state file version {doc.get('version')!r}, this program reads {VERSION}")
    try:
        view = View.from_dict(doc.get("view", {}))
        style = Style.from_dict(doc.get("style", {}))
    except UserError as exc:
        raise ValueError(f"rejected document: {exc}") from None
    except (TypeError, ValueError, RecursionError) as exc:
        raise ValueError(f"rejected document: {exc}") from None
    return view, style


def restore(path: str | Path, warn: Any) -> tuple[Any, Any] | None:
    """:func:`load`, but a damaged file is moved to ``FILE.bad`` with a warning."""
    try:
        return load(path)
    except ValueError as exc:
        bad = Path(f"{path}.bad")
        try:
            os.replace(path, bad)
            kept = f"; kept as {bad}"
        except OSError:
            kept = ""
        warn(f"state file {str(path)!r} is damaged ({exc}){kept}; starting from the defaults")
        return None

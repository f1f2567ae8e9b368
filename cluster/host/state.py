"""The shared render state on the host: view + style, validated and versioned.

Pure Python over :mod:`cluster.style`; no sockets, no MPI. Every accepted
update bumps ``version``; a rejected one leaves everything as it was, so the
workers (who only ever get :meth:`State.snapshot`) never see invalid state.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from cluster.errors import UserError
from cluster.style import Style, View, check_fits_volume, load_style, spheres
from cluster.volume.series import step_index


class StateError(UserError):
    """An update was rejected; ``what`` is ``"view"`` or ``"style"``, ``field`` the field
    named in the error reply (``what`` unless one field is to blame, e.g. ``time``)."""

    def __init__(self, what: str, message: str, field: str | None = None) -> None:
        super().__init__(message)
        self.what = what
        self.field = field or what


@dataclass(frozen=True)
class Snapshot:
    """What one frame shows: the state at ``version``."""

    version: int
    style_version: int
    view: dict[str, Any]
    style: dict[str, Any]
    background: tuple[float, float, float]


class State:
    """Last writer wins; ``version`` counts accepted updates."""

    def __init__(self, style: Style, view: View, meta: Any = None, steps: int = 1) -> None:
        if steps < 1:
            raise ValueError(f"steps must be at least 1, got {steps}")
        self.steps = steps  # of the series served (1: a 3-D volume)
        #: Steps a view may not move to (a time series' unreadable ones), and why.
        self.unreadable: Mapping[int, str] = {}
        self.style = style
        self.view = view
        self.meta = meta
        if view.time >= steps:
            self.view = view = View.from_dict({**view.to_dict(), "time": 0})
        self.version = 0
        self.style_version = 0
        self._view_dict = view.to_dict()
        self._style_dict = style.to_dict()

    def set_view(self, doc: Any, patch: bool = False) -> dict[str, Any]:
        """Replace (or merge-patch) the view; returns the full new document."""
        view = self._view(doc, patch)
        self.view = view
        self._view_dict = view.to_dict()
        self.version += 1
        return self._view_dict

    def set_style(self, doc: Any, patch: bool = False) -> dict[str, Any]:
        """Replace (or merge-patch) the style, or load ``"preset:NAME"``."""
        style = self._style(doc, patch)
        self.style = style
        self._style_dict = style.to_dict()
        self.version += 1
        self.style_version += 1
        return self._style_dict

    def _view(self, doc: Any, patch: bool) -> View:
        """The view ``doc`` makes (a merge patch over the current one when ``patch``)."""
        try:
            view = self.view.patch(doc) if patch else View.from_dict(doc)
        except UserError as exc:
            raise StateError("view", str(exc)) from None
        except (TypeError, ValueError) as exc:
            raise StateError("view", f"view rejected: {exc}") from None
        if self.steps == 1 and view.time:
            message = f"time must be 0 (a 3-D volume has only step 0), got {view.time}"
            raise StateError("view", message, "time")
        try:
            step_index(view.time, self.steps, getattr(self.meta, "name", None) or "the series")
        except UserError as exc:
            raise StateError("view", str(exc), "time") from None
        why = self.unreadable.get(view.time)
        if why is not None and view.time != self.view.time:
            raise StateError("view", f"time {view.time}: that step cannot be read ({why})", "time")
        return view

    def _style(self, doc: Any, patch: bool) -> Style:
        """The style ``doc`` makes: a document, a merge patch or ``"preset:NAME"``."""
        try:
            if isinstance(doc, str):
                return load_style(doc, self.meta)
            with spheres.files_refused():  # (a client cannot make the host open a path)
                style = self.style.patch(doc) if patch else Style.from_dict(doc)
            check_fits_volume(style, self.meta)
            return style
        except UserError as exc:
            raise StateError("style", str(exc)) from None
        except (TypeError, ValueError) as exc:
            raise StateError("style", f"style rejected: {exc}") from None

    def override(self, doc: dict[str, Any], key: int) -> Snapshot:
        """The current state with ``doc``'s ``style`` and/or ``view`` (a merge patch) instead.

        Validated like an update, but nothing here changes: the snapshot has the
        current ``version`` and ``key`` (negative, unique) as its style version,
        so the workers take its style for this frame only.
        """
        style = self._style(doc["style"], False) if "style" in doc else self.style
        view = self._view(doc["view"], True) if "view" in doc else self.view
        background = tuple(float(c) for c in style.background)
        return Snapshot(self.version, key, view.to_dict(), style.to_dict(), background)  # type: ignore[arg-type]

    def snapshot(self) -> Snapshot:
        return Snapshot(
            self.version,
            self.style_version,
            self._view_dict,
            self._style_dict,
            tuple(float(c) for c in self.style.background),  # type: ignore[arg-type]
        )

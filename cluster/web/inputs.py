"""The page's inputs waiting for the host, coalesced so that the newest state wins.

While a frame is on its way to the page, inputs only overwrite what is
pending: a burst of drags becomes one view update at the newest view, and
style edits fold into as few requests as keep every effect (a whole document
or a preset replaces what was pending; merge patches queue behind it, or are
merged into a pending whole document).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from cluster.style import merge_patch
from cluster.web.messages import input_number, timestamp


@dataclass
class StyleOp:
    """One pending style change from the page."""

    kind: str  # "doc" or "preset"
    value: Any  # the document (or patch), or the preset name
    patch: bool  # value is an RFC 7386 merge patch
    sid: Any  # the page's edit id, echoed in the reply


@dataclass
class Batch:
    """The inputs taken together for one round of host requests."""

    view: dict[str, Any] | None = None
    view_patch: bool = False  # the view is a merge patch over the host's
    styles: list[StyleOp] = field(default_factory=list)  # applied in order
    still: bool = False  # the page asked for the final still
    draft: bool = False  # some input was sent as a draft (a drag, a slider moving)
    t: float | None = None  # time of the oldest input (page clock, ms)
    n: int | None = None  # the page's counter of its newest input so far
    session: dict[str, Any] | None = None  # a session loaded: {"note", "origin"}

    @property
    def empty(self) -> bool:
        return self.view is None and not self.styles and not self.still


class PendingInputs:
    """Inputs of the page (``view``, ``style``, ``preset``, ``still``, ``session``) not yet taken.

    A ``session`` message arrives checked and fitted (``cluster.web.sessions``):
    a view (whole, or a size patch) and a whole style.
    """

    def __init__(self) -> None:
        self._batch = Batch()
        self._n: int | None = None  # newest input counter ever seen (carried across batches)

    def add(self, msg: dict[str, Any]) -> bool:
        """Queue one parsed input message; True when it was folded into a pending one."""
        kind = msg["type"]
        coalesced = False
        if kind == "view":
            coalesced = self._queue_view(msg["view"], bool(msg.get("patch", False)))
        elif kind == "style":
            op = StyleOp("doc", msg["style"], bool(msg.get("patch", False)), msg.get("sid"))
            coalesced = self._queue_style(op)
        elif kind == "preset":
            coalesced = self._queue_style(StyleOp("preset", msg["name"], False, None))
        elif kind == "still":
            self._batch.still = True
        elif kind == "session":
            coalesced = self._queue_view(msg["view"], bool(msg["view_patch"]))
            coalesced |= self._queue_style(StyleOp("doc", msg["style"], False, None))
            self._batch.session = {"note": msg["note"], "origin": msg.get("origin")}
        if kind != "still":
            self._batch.draft = self._batch.draft or bool(msg.get("draft", False))
        n = input_number(msg)
        if n is not None:
            self._n = n if self._n is None else max(n, self._n)
        t = timestamp(msg)
        if t is not None and (self._batch.t is None or t < self._batch.t):
            self._batch.t = t  # the oldest input not yet on screen: honest latency
        return coalesced

    def take(self) -> Batch:
        """Everything pending, as one batch; the queue starts empty again."""
        batch, self._batch = self._batch, Batch()
        batch.n = self._n
        return batch

    def _queue_view(self, view: dict[str, Any], patch: bool) -> bool:
        """A whole document replaces, a patch merges into what is pending."""
        pending = self._batch
        if pending.view is None:
            pending.view, pending.view_patch = view, patch
            return False
        if patch:
            pending.view = merge_patch(pending.view, view)  # stays a patch iff it was one
        else:
            pending.view, pending.view_patch = view, False
        return True

    def _queue_style(self, op: StyleOp) -> bool:
        """Newest wins, without losing the effect of merge patches."""
        pending = self._batch.styles
        coalesced = bool(pending)
        if not op.patch:
            self._batch.styles = [op]
        elif pending and pending[-1].kind == "doc" and not pending[-1].patch:
            # A patch over a whole pending document: apply it here (exact).
            last = pending[-1]
            pending[-1] = StyleOp("doc", merge_patch(last.value, op.value), False, op.sid)
        else:
            pending.append(op)
        return coalesced

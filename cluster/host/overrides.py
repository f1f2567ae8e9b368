"""Frames of another style or view than the shared state's (preset thumbnails, captures).

A ``frame`` request with ``style`` (a document or ``"preset:NAME"``) and/or
``view`` (a merge patch over the current view, e.g. ``{"size": [96, 96]}``)
asks for the final still of the current state with those instead::

    request arrives --State.override (validated like an update)--> waiting
    each frame boundary --> one of its passes --> after the last, the reply (``override: true``)

One pass per frame boundary keeps the host answering between passes (a
capture at 4096^2 with 64 passes is many seconds of rendering), and each
client may have at most :data:`MAX_WAITING_PER_CLIENT` such requests waiting:
more are refused at once (``bad_value``), so no client can fill the host's
time with them.

Nothing of the shared state changes: not the style, the view or the
version, and the frame is neither pushed to subscribers nor taken as the
newest frame. Its snapshot's style version is a negative key of its own, so
the workers take its style for that frame and the next ordinary frame sends
the shared style again.
"""

from __future__ import annotations

import itertools
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

from cluster.host.delivery import Delivery
from cluster.host.frames import CachedFrame, FrameRequest
from cluster.host.state import Snapshot, State, StateError
from cluster.protocol import messages as P
from cluster.protocol.quality import Quality
from cluster.style.refinement import Refinement

#: Override frame requests one client may have waiting at once (a web gateway is
#: one client for all its pages: a page's preset pictures are 5 at once).
MAX_WAITING_PER_CLIENT = 16

#: ``render(snapshot, quality, refinement)``: one pass from the workers.
Render = Callable[[Snapshot, Quality, Refinement], CachedFrame]


@dataclass
class Waiting:
    """A frame request of its own style or view, validated, not yet rendered."""

    request: FrameRequest
    snapshot: Snapshot
    refinement: Refinement | None = None


class Overrides:
    """The override frame requests waiting for their frame, in arrival order."""

    def __init__(self) -> None:
        self.waiting: deque[Waiting] = deque()
        self._keys = itertools.count(1)
        #: Override frames rendered (each costs its style's passes).
        self.rendered = 0

    def add(self, state: State, identity: bytes, req: P.ClientRequest) -> list[bytes] | None:
        """Queue ``req``; the error reply instead when its style or view is refused."""
        mine = sum(1 for w in self.waiting if w.request.identity == identity)
        if mine >= MAX_WAITING_PER_CLIENT:
            message = (
                f"{mine} frames of their own style or view are already waiting for this "
                f"client (at most {MAX_WAITING_PER_CLIENT}); ask again once one has arrived"
            )
            return P.make_error(req.id, P.E_BAD_VALUE, message, "style")
        try:
            snap = state.override(req.body["override"], -next(self._keys))
        except StateError as exc:
            code = P.E_BAD_VIEW if exc.what == "view" else P.E_BAD_STYLE
            return P.make_error(req.id, code, str(exc), exc.what)
        self.waiting.append(Waiting(FrameRequest(identity, req, snap.version), snap))
        return None

    def render_next(self, render: Render, delivery: Delivery) -> bool:
        """Render the next pass of the oldest waiting request (its reply after the last);
        False if none waits."""
        if not self.waiting:
            return False
        item = self.waiting[0]
        if item.refinement is None:
            item.refinement = Refinement(int(item.snapshot.style["passes"]))
        frame = render(item.snapshot, item.refinement.next_quality(), item.refinement)
        if item.refinement.done:
            self.waiting.popleft()
            self.rendered += 1
            delivery.reply_frame(item.request, frame, override=True)
        return True

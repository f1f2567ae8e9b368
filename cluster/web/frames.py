"""What the gateway tells the page about each frame: its quality and its inputs.

The host pushes frames to the gateway's subscription: small drafts while
updates arrive (``serve --interactive-fps F``), then the still, refined in
passes. The page needs, per frame, what it is (:func:`quality_fields`) and
which of its inputs it shows (:class:`InputLedger`), so that it can mark
inputs handled and measure input-to-pixels latency once per input batch.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from cluster.protocol.quality import AUTO, quality_of


@dataclass
class JpegSettings:
    """The JPEG qualities a session asks the host for: stills and drafts.

    ``draft`` is ``"auto"`` unless set (``web --draft-quality``): the host then
    picks each draft's quality from its pixel count, by the one rule
    ``cluster.protocol.quality.draft_jpeg_quality``.
    """

    full: int = 90
    draft: int | str = AUTO


def quality_fields(header: dict[str, Any]) -> dict[str, Any]:
    """The page's quality fields of a host frame header.

    ``kind`` / ``draft``: the host's draft (reduced grid, coarser spacing) or
    a still; ``label`` is the status-line text; ``pass`` / ``passes`` /
    ``final`` the still's refinement; ``true_width`` / ``true_height`` the
    view's size, which the page draws the (possibly smaller) image at.
    """
    q = quality_of(header)
    return {
        "kind": "draft" if q.is_draft else "still",
        "draft": q.is_draft,
        "label": q.label(),
        "ratio": q.ratio,
        "spacing": q.spacing,
        "pass": q.pass_index,
        "passes": q.passes,
        "final": q.is_final and not q.is_draft,
        "true_width": q.true_size[0],
        "true_height": q.true_size[1],
    }


@dataclass
class InputLedger:
    """Page inputs by the state version their update produced, until a frame shows them."""

    entries: list[tuple[int, Any, float | None]] = field(default_factory=list)

    def record(self, version: int, n: Any, t: float | None) -> None:
        """The page's inputs up to ``n`` (oldest at time ``t``) are in ``version``."""
        self.entries.append((version, n, t))

    def take(self, version: int) -> tuple[Any, float | None]:
        """Inputs shown by a frame of ``version``: (newest n, oldest t), or (None, None).

        Each input is reported once: a later pass of the same version carries none.
        """
        shown = [e for e in self.entries if e[0] <= version]
        if not shown:
            return None, None
        self.entries = [e for e in self.entries if e[0] > version]
        ns = [n for _, n, _ in shown if isinstance(n, int) and not isinstance(n, bool)]
        ts = [t for _, _, t in shown if t is not None]
        return (max(ns) if ns else None), (min(ts) if ts else None)

    def clear(self) -> None:
        self.entries.clear()

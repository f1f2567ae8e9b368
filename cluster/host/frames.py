"""What the host knows about frames: rendered ones, a version's progress, waiting requests.

- :class:`CachedFrame`: one rendered frame (RGB8, its encodings, its quality);
  ``key`` orders frames for subscribers (version, then draft < pass 1 < ...).
- :class:`Progress`: what has been rendered of one state version (a draft?
  the still's :class:`~cluster.compositing.Refinement` so far).
- :class:`FrameRequest`: a ``frame`` request waiting for its frame.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from cluster.host.policy import Level, Policy
from cluster.host.state import Snapshot
from cluster.host.stats import Breakdown
from cluster.protocol import messages as P
from cluster.protocol.pixels import to_rgb8
from cluster.protocol.quality import Quality
from cluster.style.refinement import Refinement, still_pass


@dataclass
class CachedFrame:
    """The last rendered frame: RGB8 plus encodings made so far.

    ``rgba`` is the composited float frame (premultiplied, before the
    background and the 8-bit conversion) the RGB8 was made from.
    """

    snapshot: Snapshot
    seq: int
    rgb: np.ndarray
    breakdown: Breakdown
    encoded: dict[tuple[str, int], bytes] = field(default_factory=dict)
    encode_s: float = 0.0
    logged: bool = False
    rgba: np.ndarray | None = None
    quality: Quality = field(default_factory=Quality)

    @property
    def key(self) -> tuple[int, int]:
        """Order of frames for a subscriber: version, then draft (0) < pass 1 < pass 2 ..."""
        rank = self.quality.pass_index if self.quality.kind == P.STILL else 0
        return self.snapshot.version, rank

    @property
    def final(self) -> bool:
        q = self.quality
        return q.kind == P.STILL and q.pass_index == q.passes

    @property
    def size(self) -> tuple[int, int]:
        """The view's (true) size; ``rgb`` is smaller for a draft."""
        w, h = self.snapshot.view["size"]
        return int(w), int(h)


@dataclass
class Progress:
    """What has been rendered of one state version: a draft yet? the still's passes so far."""

    snapshot: Snapshot
    drafted: bool = False
    refinement: Refinement | None = None
    #: The image of a full-size, full-spacing draft with seed 1: exactly still
    #: pass 1 (same rays, samples and seed), so that pass need not be rendered.
    full_draft: np.ndarray | None = None

    @property
    def passes(self) -> int:
        return int(self.snapshot.style["passes"])

    @property
    def passes_done(self) -> int:
        return 0 if self.refinement is None else self.refinement.count

    @property
    def pixels(self) -> int:
        w, h = self.snapshot.view["size"]
        return int(w) * int(h)

    def next_still_quality(self) -> Quality:
        return still_pass(self.passes_done + 1, self.passes)

    def still_from_draft(self, seq: int, quality: Quality, breakdown: Breakdown) -> CachedFrame:
        """Still pass 1 from this version's full-size draft (no render)."""
        assert self.full_draft is not None and self.refinement is not None
        image = self.refinement.add(self.full_draft)
        rgb = to_rgb8(image, self.snapshot.background)
        cache = CachedFrame(self.snapshot, seq, rgb, breakdown, rgba=image, quality=quality)
        cache.logged = True  # the log and stats.frames count rendered frames; this one was not
        return cache


@dataclass
class FrameRequest:
    """A ``frame`` request waiting for its frame (a still: the final one of ``min_version``+)."""

    identity: bytes
    request: P.ClientRequest
    min_version: int

    @property
    def draft(self) -> bool:
        return self.request.body["render"]["quality"] == P.DRAFT

    def level(self, policy: Policy, pixels: int) -> Level:
        render = self.request.body["render"]
        chosen = policy.level(pixels)
        ratio = render["ratio"] if render["ratio"] is not None else chosen.ratio
        spacing = render["spacing"] if render["spacing"] is not None else chosen.spacing
        return Level(ratio, spacing)

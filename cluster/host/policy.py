"""What the host renders next: drafts while the state moves, then the refined still.

Pure Python; the host (``cluster.host.service``) asks :meth:`Policy.next` at
every frame boundary and reports each rendered frame back::

    update arrives ------> draft of the newest version, at the level whose
                           predicted time fits 1 / interactive_fps
    no update for the idle gap -> still pass 1, 2, ..., N of that version
    any new update ------> a new version: its passes start from nothing (the
                           old version's remaining passes are abandoned)

With ``interactive_fps == 0`` (fixed-quality mode) there are no drafts and no
idle gap: every frame is a full still pass.

The level chooser (:class:`LevelChooser`) is the desired-update-rate idea of
VTK's LOD mappers: it fits ``t = a + b * work * pixels`` to the measured
times of the last few frames (``work = ratio^2 / spacing``, 1 for a still;
recent frames weigh more) and picks the finest level of :data:`LADDER`
predicted to fit the budget. Two frames at different levels are enough to
fit both terms, so it settles within a frame or two of a drag's start.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import Any

from cluster.protocol.quality import Quality
from cluster.style.refinement import still_pass

#: Default and largest ``serve --interactive-fps``.
DEFAULT_FPS = 15.0
MAX_FPS = 240.0
#: An update stream with gaps shorter than this counts as one interaction
#: (a 30 Hz drag sends one every 33 ms; a still pass is only started once the
#: stream has paused this long, since a pass cannot be interrupted).
IDLE_GAP_S = 0.1
#: Fraction of 1 / fps the chooser aims for (frame times scatter).
BUDGET_MARGIN = 0.85
#: Frames the chooser remembers, and how fast older ones fade.
MEMORY = 8
DECAY = 0.7


@dataclass(frozen=True)
class Level:
    """A draft level: pixel ratio per axis and sample-spacing multiplier."""

    ratio: float
    spacing: float

    @property
    def work(self) -> float:
        """Samples relative to a still (rays x samples per ray)."""
        return self.ratio * self.ratio / self.spacing

    def to_dict(self) -> dict[str, float]:
        return {"ratio": self.ratio, "spacing": self.spacing}


#: Draft levels, finest first. Each step roughly halves the work; a coarser
#: pixel grid comes before spacings above 2 (blur reads better than the
#: noise of very long jittered steps), spacing 4 only at the bottom.
LADDER = (
    Level(1.0, 1.0),
    Level(1.0, 2.0),
    Level(0.5, 1.0),
    Level(0.5, 2.0),
    Level(0.25, 1.0),
    Level(0.25, 2.0),
    Level(0.125, 1.0),
    Level(0.125, 2.0),
    Level(0.125, 4.0),
)


def draft(level: Level, seed: int = 1) -> Quality:
    """The quality of one draft frame at ``level`` (drafts are always jittered)."""
    return Quality("draft", ratio=level.ratio, spacing=level.spacing, seed=seed)


#: The finest draft: the same rays, samples and seed as still pass 1, so the
#: host can show it again as pass 1 instead of rendering that pass.
FULL_DRAFT = draft(LADDER[0])


class LevelChooser:
    """Predicts frame times per level from recent frames; picks the finest that fits."""

    def __init__(self, fps: float, ladder: tuple[Level, ...] = LADDER) -> None:
        if fps <= 0:
            raise ValueError(f"fps must be > 0, got {fps}")
        self.budget = BUDGET_MARGIN / fps
        self.ladder = ladder
        self._frames: deque[tuple[float, float]] = deque(maxlen=MEMORY)  # (samples, seconds)

    def observe(self, work: float, pixels: int, seconds: float) -> None:
        """A frame of ``work`` (1 = still) over ``pixels`` (true W * H) took ``seconds``."""
        if seconds > 0 and work > 0 and pixels > 0:
            self._frames.append((work * pixels, seconds))

    def model(self) -> tuple[float, float] | None:
        """``(a, b)`` of ``t = a + b * samples``, or None before the first frame."""
        if not self._frames:
            return None
        n = len(self._frames)
        w = [DECAY ** (n - 1 - i) for i in range(n)]
        xs = [x for x, _ in self._frames]
        ts = [t for _, t in self._frames]
        sw = sum(w)
        mx = sum(wi * x for wi, x in zip(w, xs, strict=True)) / sw
        mt = sum(wi * t for wi, t in zip(w, ts, strict=True)) / sw
        sxx = sum(wi * (x - mx) ** 2 for wi, x in zip(w, xs, strict=True))
        if max(xs) >= 1.5 * min(xs) and sxx > 0:
            b = sum(wi * (x - mx) * (t - mt) for wi, x, t in zip(w, xs, ts, strict=True)) / sxx
            a = mt - b * mx
            if b > 0 and 0 <= a <= min(ts):
                return a, b
        # One level seen (or a fit that makes no sense): assume the time is all
        # per-sample work, which errs towards finer levels; the next frame,
        # at another level, gives the fit its second point.
        return 0.0, mt / mx

    def predict(self, level: Level, pixels: int) -> float | None:
        m = self.model()
        return None if m is None else m[0] + m[1] * level.work * pixels

    def choose(self, pixels: int) -> Level:
        """The finest level predicted within the budget (the coarsest if none is)."""
        m = self.model()
        if m is None:
            return self.ladder[len(self.ladder) // 2]  # no measurement yet: a middle guess
        a, b = m
        for level in self.ladder:
            if a + b * level.work * pixels <= self.budget:
                return level
        return self.ladder[-1]


class Policy:
    """Chooses each frame's quality for the host.

    The host tells it about accepted updates (:meth:`updated`) and rendered
    frames (:meth:`rendered`), and asks :meth:`next` what the current
    version needs; ``drafted`` / ``passes_done`` describe what has been
    rendered of that version so far (the host resets them with each version).
    """

    def __init__(self, interactive_fps: float = DEFAULT_FPS, idle_gap_s: float = IDLE_GAP_S):
        if interactive_fps < 0:
            raise ValueError(f"interactive fps must be >= 0, got {interactive_fps}")
        self.fps = float(interactive_fps)
        self.idle_gap_s = idle_gap_s if self.fps > 0 else 0.0
        self.chooser = LevelChooser(self.fps) if self.fps > 0 else None
        self.last_update: float | None = None
        self.counts = {"draft": 0, "still": 0}

    @property
    def interactive(self) -> bool:
        return self.chooser is not None

    def updated(self, now: float) -> None:
        """A view or style update was accepted at ``now`` (monotonic seconds)."""
        self.last_update = now

    def rendered(self, quality: Quality, pixels: int, seconds: float) -> None:
        """A frame of ``quality`` for a ``pixels`` (true W * H) view took ``seconds``."""
        self.counts[quality.kind] += 1
        if self.chooser is not None:
            work = quality.ratio * quality.ratio / quality.spacing
            self.chooser.observe(work, pixels, seconds)

    def level(self, pixels: int) -> Level:
        """The level a draft would use now."""
        return self.chooser.choose(pixels) if self.chooser is not None else LADDER[0]

    def next(
        self, drafted: bool, passes_done: int, passes: int, pixels: int, now: float
    ) -> Quality | float | None:
        """What to render of the current version.

        A :class:`Quality` to render now; a float: nothing before that many
        seconds (the idle gap is running); None: the version is final.
        """
        if passes_done >= passes:
            return None
        if passes_done == 0 and self.chooser is not None and self.last_update is not None:
            quiet = now - self.last_update
            if quiet < self.idle_gap_s:
                if not drafted:
                    return draft(self.chooser.choose(pixels))
                return self.idle_gap_s - quiet
        return still_pass(passes_done + 1, passes)

    def stats(self, pixels: int) -> dict[str, Any]:
        return {
            "mode": "interactive" if self.interactive else "fixed",
            "interactive_fps": self.fps,
            "idle_gap_s": self.idle_gap_s,
            "level": self.level(pixels).to_dict(),
            "frames": dict(self.counts),
        }

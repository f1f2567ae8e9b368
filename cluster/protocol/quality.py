"""What a frame is: a draft or a still, its level, its pass, its true size.

:class:`Quality` is how a frame is sampled (the host's choice, broadcast to
the workers and described in every frame header's ``render`` map);
:class:`FrameQuality` is the same read back from a header by a client.

A host in interactive mode (``serve --interactive-fps N``) pushes small
**drafts** while updates keep arriving (rays cast on a reduced grid, coarser
sample spacing) and, once they stop, the **still** refined in passes. The
frame header's ``render`` map says which (``docs/protocol.md``);
:func:`quality_of` reads it, and treats a header without one as a final
still, pass 1 of 1, at its own size. :func:`render_request` checks the
``render`` map of a ``frame`` request.

:func:`draft_jpeg_quality` is the JPEG quality of a draft by its pixel count
(a subscription's ``draft_quality: "auto"``), the one place of that rule.

:class:`StreamFrame` is what :meth:`cluster.client.Client.stream` yields: the
image **as sent** (a draft's is the reduced grid, e.g. 128x128 for a 512x512
view at ratio 1/4) with its quality; :meth:`StreamFrame.full` scales it to the
true size for display.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from cluster.protocol.errors import (
    E_BAD_MESSAGE,
    E_BAD_VALUE,
    MAX_QUOTE_CHARS,
    ProtocolError,
    quote,
)

DRAFT = "draft"
STILL = "still"

#: Pixel ratios a draft may use (per axis).
RATIOS = (1.0, 0.5, 0.25, 0.125)
#: Largest sample-spacing multiplier a draft may use.
MAX_SPACING = 8.0


@dataclass(frozen=True)
class Quality:
    """How one frame is sampled: a still (ratio 1, spacing 1) or a draft.

    ``seed`` selects the jitter (0: none). ``pass_index`` / ``passes`` say
    which refinement pass of a still this is (1-based); drafts are pass 1 of 1.
    """

    kind: str = STILL
    ratio: float = 1.0
    spacing: float = 1.0
    seed: int = 0
    pass_index: int = 1
    passes: int = 1

    def __post_init__(self) -> None:
        if self.kind not in (STILL, DRAFT):
            raise ValueError(f"quality must be 'still' or 'draft', got {self.kind!r}")
        if not any(math.isclose(self.ratio, r) for r in RATIOS):
            raise ValueError(f"ratio must be one of {RATIOS}, got {self.ratio!r}")
        if not 1.0 <= self.spacing <= MAX_SPACING:
            raise ValueError(f"spacing must be in [1, {MAX_SPACING:g}], got {self.spacing!r}")
        if self.kind == STILL and (self.ratio != 1.0 or self.spacing != 1.0):
            raise ValueError("a still has ratio 1 and spacing 1")
        if not 1 <= self.pass_index <= self.passes:
            raise ValueError(f"pass {self.pass_index} of {self.passes} is out of range")


#: ``draft_quality: "auto"`` of a subscription: the host picks each draft's
#: JPEG quality from its pixel count (:func:`draft_jpeg_quality`).
AUTO = "auto"
#: The rule's best quality (drafts of up to DRAFT_JPEG_SMALL pixels), its step
#: down per doubling of the pixels beyond that, and its floor.
DRAFT_JPEG_BEST = 90
DRAFT_JPEG_SMALL = 128 * 128
DRAFT_JPEG_STEP = 5
DRAFT_JPEG_FLOOR = 60


def draft_jpeg_quality(pixels: int) -> int:
    """The JPEG quality of a draft of ``pixels`` (width x height as sent).

    A small draft is scaled up a lot, so its JPEG blocks grow with it: up to
    128 x 128 it gets 90; beyond, 5 less per doubling of the pixels (10 per
    doubling of the side: 256^2 -> 80, 512^2 -> 70), never below 60. Measured
    on the demo volume in docs/performance.md, "Draft JPEG quality".
    """
    if pixels <= DRAFT_JPEG_SMALL:
        return DRAFT_JPEG_BEST
    q = DRAFT_JPEG_BEST - DRAFT_JPEG_STEP * math.log2(pixels / DRAFT_JPEG_SMALL)
    return max(DRAFT_JPEG_FLOOR, round(q))


def _number(value: Any) -> bool:
    return (
        isinstance(value, int | float)
        and not isinstance(value, bool)
        and math.isfinite(float(value))
    )


def render_request(header: dict[str, Any]) -> dict[str, Any]:
    """``render`` of a frame request: ``{"quality", "ratio", "spacing"}`` (None: host's choice).

    A still takes no level (it is always ratio 1, spacing 1); ``docs/protocol.md``.
    """
    render = header.get("render", {"quality": STILL})
    if not isinstance(render, dict):
        raise ProtocolError(E_BAD_MESSAGE, f"render must be a map, got {quote(render)}", "render")
    unknown = sorted(str(k) for k in render if k not in ("quality", "ratio", "spacing"))
    if unknown:
        raise ProtocolError(
            E_BAD_VALUE, f"unknown field render.{unknown[0][:MAX_QUOTE_CHARS]}", "render"
        )
    quality = render.get("quality", STILL)
    if quality not in (DRAFT, STILL):
        raise ProtocolError(
            E_BAD_VALUE,
            f"render.quality must be one of {', '.join((DRAFT, STILL))}, got {quote(quality)}",
            "render.quality",
        )
    ratio = render.get("ratio")
    if ratio is not None and not (
        _number(ratio) and any(math.isclose(float(ratio), r) for r in RATIOS)
    ):
        allowed = ", ".join(f"{r:g}" for r in RATIOS)
        raise ProtocolError(
            E_BAD_VALUE,
            f"render.ratio must be one of {allowed}, got {quote(ratio)}",
            "render.ratio",
        )
    spacing = render.get("spacing")
    if spacing is not None and not (_number(spacing) and 1.0 <= float(spacing) <= MAX_SPACING):
        raise ProtocolError(
            E_BAD_VALUE,
            f"render.spacing must be a number in [1, {MAX_SPACING:g}], got {quote(spacing)}",
            "render.spacing",
        )
    if quality == STILL and (ratio is not None or spacing is not None):
        field = "render.ratio" if ratio is not None else "render.spacing"
        raise ProtocolError(
            E_BAD_VALUE, f"{field} is only for drafts (a still is ratio 1, spacing 1)", field
        )
    return {
        "quality": quality,
        "ratio": None if ratio is None else next(r for r in RATIOS if math.isclose(ratio, r)),
        "spacing": None if spacing is None else float(spacing),
    }


def _int(value: Any, default: int) -> int:
    return value if isinstance(value, int) and not isinstance(value, bool) else default


def _num(value: Any, default: float) -> float:
    ok = isinstance(value, int | float) and not isinstance(value, bool)
    return float(value) if ok else default


@dataclass(frozen=True)
class FrameQuality:
    """The quality of one frame (the header's ``render`` map, ``docs/protocol.md``)."""

    kind: str  # "draft" or "still"
    ratio: float  # pixel ratio per axis (1 for a still)
    spacing: float  # sample-spacing multiplier (1 for a still)
    seed: int  # jitter seed (still pass k: k; 0 = none)
    pass_index: int  # refinement pass k (1-based; drafts are 1 of 1)
    passes: int  # N
    final: bool  # a still's last pass: the image ``npr-cluster render`` writes
    true_size: tuple[int, int]  # (width, height) of the view
    size: tuple[int, int]  # (width, height) of the image sent

    @property
    def is_draft(self) -> bool:
        return self.kind == DRAFT

    @property
    def is_final(self) -> bool:
        """The last refinement pass of a still: nothing better will follow."""
        return self.final

    def label(self) -> str:
        """Short text for a status line: ``draft 1/4 · s2`` or ``still 3/4``."""
        if self.is_draft:
            r = round(1 / self.ratio) if self.ratio > 0 else 1
            return f"draft 1/{r} · s{self.spacing:g}"
        return f"still {self.pass_index}/{self.passes}"


def quality_of(header: dict[str, Any]) -> FrameQuality:
    """The quality of a frame from its header.

    A header without a ``render`` map is a final still, pass 1 of 1, at the
    size it was sent.
    """
    size = (_int(header.get("width"), 0), _int(header.get("height"), 0))
    info = header.get("render")
    if not isinstance(info, dict):
        return FrameQuality(STILL, 1.0, 1.0, 0, 1, 1, True, size, size)
    true = info.get("size")
    true_size = size
    if isinstance(true, list | tuple) and len(true) == 2:
        true_size = (_int(true[0], size[0]), _int(true[1], size[1]))
    kind = DRAFT if info.get("quality") == DRAFT else STILL
    passes = max(1, _int(info.get("passes"), 1))
    pass_index = min(passes, max(1, _int(info.get("pass"), 1)))
    final = info.get("final")
    return FrameQuality(
        kind=kind,
        ratio=_num(info.get("ratio"), 1.0),
        spacing=_num(info.get("spacing"), 1.0),
        seed=_int(info.get("seed"), 0),
        pass_index=pass_index,
        passes=passes,
        final=bool(final) if isinstance(final, bool) else kind == STILL and pass_index == passes,
        true_size=true_size,
        size=size,
    )


def scale_to(image: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """``image`` (H, W, 3) uint8 resized to ``size`` = (width, height), bilinear.

    Returns ``image`` itself when it already has that size.
    """
    w, h = size
    if image.shape[1] == w and image.shape[0] == h:
        return image
    from PIL import Image

    return np.asarray(Image.fromarray(image).resize((w, h), Image.Resampling.BILINEAR))


class StreamFrame(NamedTuple):
    """One frame of a stream: the image as sent, its header, its quality."""

    image: np.ndarray
    header: dict[str, Any]
    quality: FrameQuality

    def full(self) -> np.ndarray:
        """The image at its true size (a draft scaled up bilinearly; a still as is)."""
        return scale_to(self.image, self.quality.true_size)

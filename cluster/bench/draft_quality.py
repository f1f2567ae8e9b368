"""Draft JPEG quality: bytes against error, per draft size.

A draft travels at its reduced grid (``render.ratio`` per axis) and the page
scales it up to the view's size. Its error against the final still of the
same view has two parts: the coarser grid (the error of the unencoded draft
scaled up, the floor no JPEG quality can go below) and the JPEG blocks on
top. For each draft ratio and JPEG quality this measures the bytes and the
error of the decoded draft scaled up (bicubic, as a browser's "high" image
smoothing does) against the still. ``cluster.protocol.quality.
draft_jpeg_quality`` is the rule chosen from these numbers
(docs/performance.md, "Draft JPEG quality").

``python -m cluster.bench.draft_quality [--size 512] [--volume builtin:phantom]``
prints the table (one process, the offline renderer, P = 2 bricks).
"""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np
from PIL import Image

from cluster.offline import OfflineRenderer
from cluster.protocol.pixels import decode, encode, to_rgb8
from cluster.protocol.quality import RATIOS, Quality, draft_jpeg_quality
from cluster.style import View, presets
from cluster.style.sampling import reduced_size
from cluster.volume import resolve

QUALITIES = (30, 50, 70, 80, 90, 95)
#: The draft quality before the rule: one for every size (``web --draft-quality 50``).
BEFORE = 50
WORKERS = 2
EYE = [1.6, 1.1, 2.2]


def upscale(rgb8: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """``rgb8`` scaled to ``size`` = (W, H), bicubic (what a browser's smooth scaling does)."""
    if (rgb8.shape[1], rgb8.shape[0]) == tuple(size):
        return rgb8
    return np.asarray(Image.fromarray(rgb8).resize(size, Image.Resampling.BICUBIC))


def error(image: np.ndarray, ref: np.ndarray) -> dict[str, float]:
    """RMSE and 99th percentile of |difference| in 8-bit levels."""
    d = np.abs(image.astype(np.float64) - ref.astype(np.float64))
    return {"rmse": float(np.sqrt((d**2).mean())), "p99": float(np.percentile(d, 99))}


def jpeg_rows(
    draft: np.ndarray, still: np.ndarray, qualities: tuple[int, ...] = QUALITIES
) -> list[dict[str, Any]]:
    """Bytes and error against ``still`` of ``draft`` (uint8, reduced grid) per JPEG quality.

    Quality 0 in the result is the unencoded draft (the floor of the error).
    """
    size = (still.shape[1], still.shape[0])
    rows = [{"quality": 0, "bytes": draft.nbytes, **error(upscale(draft, size), still)}]
    for q in qualities:
        data = encode(draft, "jpeg", q)
        back = decode(data, "jpeg", draft.shape)
        rows.append({"quality": q, "bytes": len(data), **error(upscale(back, size), still)})
    return rows


def measure(
    volume: str = "builtin:phantom",
    size: int = 512,
    preset: str = "tone-silhouette",
    ratios: tuple[float, ...] = RATIOS,
    qualities: tuple[int, ...] = QUALITIES,
    brick: int = 256,
) -> list[dict[str, Any]]:
    """One row per (ratio, quality) for ``volume`` under ``preset`` at ``size`` x ``size``."""
    path = resolve(volume, WORKERS, brick, progress=False)
    out = []
    with OfflineRenderer(path) as off:
        style = presets.get(preset, off.meta)
        view = View.from_dict({"eye": EYE, "size": [size, size]})
        image, pal = off.render(style, view)
        still = to_rgb8(image, pal.background)
        for ratio in ratios:
            quality = Quality("draft", ratio=ratio, spacing=1.0, seed=1)
            draft, _ = off.render_pass(style, view, quality)
            draft8 = to_rgb8(draft, pal.background)
            w, h = reduced_size(size, size, ratio)
            wanted = sorted({*qualities, BEFORE, draft_jpeg_quality(w * h)})
            for row in jpeg_rows(draft8, still, tuple(wanted)):
                out.append({"ratio": ratio, "width": w, "height": h, **row})
    return out


def table(rows: list[dict[str, Any]]) -> str:
    """The rows as a markdown table, the rule's choice marked."""
    lines = [
        "| draft | JPEG quality | bytes | RMSE | p99 |",
        "|---|---|---|---|---|",
    ]
    for r in rows:
        q = r["quality"]
        chosen = q == draft_jpeg_quality(r["width"] * r["height"])
        name = "none (floor)" if q == 0 else (f"**{q}** (rule)" if chosen else str(q))
        lines.append(
            f"| {r['width']}x{r['height']} | {name} | {r['bytes']} | "
            f"{r['rmse']:.2f} | {r['p99']:.0f} |"
        )
    return "\n".join(lines)


def before_after(rows: list[dict[str, Any]]) -> str:
    """Per draft size: the error at the old fixed quality and at the rule's, as markdown."""
    lines = [
        "| draft | floor RMSE | before: q, bytes, RMSE, p99 | after: q, bytes, RMSE, p99 |",
        "|---|---|---|---|",
    ]
    for w, h in sorted({(r["width"], r["height"]) for r in rows}):
        mine = {r["quality"]: r for r in rows if (r["width"], r["height"]) == (w, h)}
        b, a = mine[BEFORE], mine[draft_jpeg_quality(w * h)]
        lines.append(
            f"| {w}x{h} | {mine[0]['rmse']:.2f} | "
            + " | ".join(
                f"{r['quality']}, {r['bytes'] / 1024:.1f} kB, {r['rmse']:.2f}, {r['p99']:.0f}"
                for r in (b, a)
            )
            + " |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--volume", default="builtin:phantom")
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--preset", default="tone-silhouette")
    args = ap.parse_args(argv)
    rows = measure(args.volume, args.size, args.preset)
    print(table(rows))
    print()
    print(before_after(rows))


if __name__ == "__main__":
    main()

"""The gallery's montages: labelled frames in a row (figure8_*.png, presets_later.png)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw


def label(rgb: np.ndarray, text: str) -> np.ndarray:
    """``rgb`` with ``text`` drawn in its top-left corner."""
    im = Image.fromarray(rgb)
    ImageDraw.Draw(im).text((6, 4), text, fill=(20, 20, 20))
    return np.asarray(im)


def save_row(panels: list[tuple[str, np.ndarray]], path: Path, size: int = 0) -> Path:
    """``panels`` (label, frame) labelled side by side into ``path``; each frame box-resampled
    to ``size`` x ``size`` first unless ``size`` is 0."""
    if size:
        box = Image.Resampling.BOX
        panels = [(t, np.asarray(Image.fromarray(f).resize((size, size), box))) for t, f in panels]
    row = np.concatenate([label(rgb, text) for text, rgb in panels], axis=1)
    Image.fromarray(row).save(path, optimize=True)
    return path

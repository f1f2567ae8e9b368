"""What the notebook ``Viewer`` shows while the service starts: its state, drawn.

The widget shows frames only, so the start-up status (the host's ``status``
map: preparing the volume with the fraction done, loading bricks, compiling
kernels; cluster/protocol/startup.py) is drawn into a placeholder frame: the
line the web page shows, and a bar for the fraction.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from PIL import Image, ImageDraw

from cluster.protocol.startup import describe

BACKGROUND = (244, 244, 242)
INK = (40, 40, 40)
BAR = (23, 128, 61)


def placeholder(width: int, height: int, status: dict[str, Any]) -> np.ndarray:
    """A ``(height, width, 3)`` uint8 frame saying what the service is doing."""
    width, height = max(16, int(width)), max(16, int(height))
    img = Image.new("RGB", (width, height), BACKGROUND)
    draw = ImageDraw.Draw(img)
    x, y = max(4, width // 16), height // 2 - 16
    draw.text((x, y), "the service is starting:", fill=INK)
    draw.text((x, y + 14), describe(status), fill=INK)
    fraction = status.get("fraction")
    if isinstance(fraction, int | float):
        right = width - x
        draw.rectangle((x, y + 34, right, y + 42), outline=INK)
        draw.rectangle((x, y + 34, x + int((right - x) * float(fraction)), y + 42), fill=BAR)
    return np.asarray(img, dtype=np.uint8)

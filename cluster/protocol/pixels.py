"""Final image: premultiplied RGBA over the background, 8-bit, encoded.

Only the host converts to 8 bits (docs/contract.md#conventions). ``to_rgb8`` is also what an
offline render must use to be byte-comparable with a served frame.
"""

from __future__ import annotations

import io
from collections.abc import Sequence

import numpy as np

from cluster.protocol.messages import ENCODINGS


def over_background(rgba: np.ndarray, background: Sequence[float]) -> np.ndarray:
    """Float RGB ``(H, W, 3)`` of premultiplied ``rgba`` over an opaque colour."""
    rgba = np.asarray(rgba, dtype=np.float32)
    if rgba.ndim != 3 or rgba.shape[2] != 4:
        raise ValueError(f"image must be (H, W, 4) premultiplied RGBA, got shape {rgba.shape}")
    bg = np.asarray(background, dtype=np.float32).reshape(1, 1, 3)
    return rgba[..., :3] + (1.0 - rgba[..., 3:4]) * bg


def to_rgb8(rgba: np.ndarray, background: Sequence[float]) -> np.ndarray:
    """Contiguous uint8 ``(H, W, 3)``: over the background, clipped, rounded."""
    rgb = over_background(rgba, background)
    return np.ascontiguousarray(np.rint(np.clip(rgb, 0.0, 1.0) * 255.0).astype(np.uint8))


def encode(rgb8: np.ndarray, encoding: str, quality: int = 85) -> bytes:
    """Bytes of ``rgb8`` as ``jpeg`` (simplejpeg), ``png`` (Pillow) or ``raw``."""
    if encoding == "raw":
        return np.ascontiguousarray(rgb8, dtype=np.uint8).tobytes()
    if encoding == "jpeg":
        import simplejpeg

        return simplejpeg.encode_jpeg(
            np.ascontiguousarray(rgb8), quality=int(quality), colorspace="RGB"
        )
    if encoding == "png":
        from PIL import Image

        out = io.BytesIO()
        Image.fromarray(rgb8, "RGB").save(out, format="PNG", compress_level=1)
        return out.getvalue()
    raise ValueError(f"encoding must be one of {', '.join(ENCODINGS)}, got {encoding!r}")


def decode(data: bytes, encoding: str, shape: Sequence[int]) -> np.ndarray:
    """Inverse of :func:`encode` (for clients): uint8 ``(H, W, 3)``."""
    if encoding == "raw":
        h, w = int(shape[0]), int(shape[1])
        arr = np.frombuffer(data, dtype=np.uint8)
        if arr.size != h * w * 3:
            raise ValueError(f"raw frame has {arr.size} bytes, expected {h}x{w}x3 = {h * w * 3}")
        return arr.reshape(h, w, 3)
    if encoding == "jpeg":
        import simplejpeg

        return simplejpeg.decode_jpeg(bytes(data), colorspace="RGB")
    if encoding == "png":
        from PIL import Image

        with Image.open(io.BytesIO(bytes(data))) as img:
            return np.asarray(img.convert("RGB"))
    raise ValueError(f"encoding must be one of {', '.join(ENCODINGS)}, got {encoding!r}")

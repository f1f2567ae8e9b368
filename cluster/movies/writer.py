"""Frames to a movie file through imageio: H.264 .mp4 and VP9 .webm through
imageio-ffmpeg's bundled ffmpeg, .gif through imageio's Pillow plugin."""

from __future__ import annotations

import importlib
from pathlib import Path
from typing import Any

import numpy as np

from cluster.errors import UserError, check_writable

MOVIE_SUFFIXES = (".mp4", ".webm", ".gif")
MAX_FPS = 120


def _imageio() -> Any:
    try:
        importlib.import_module("imageio_ffmpeg")
        return importlib.import_module("imageio.v2")
    except ImportError:
        raise UserError(
            "writing movies needs imageio and imageio-ffmpeg: pip install 'npr-cluster[movies]'"
        ) from None


def check_movie_path(path: str | Path, size: tuple[int, int] | None = None) -> Path:
    """Fail early: a writable .mp4/.webm/.gif; H.264/VP9 (4:2:0) need even sizes."""
    path = check_writable(path)
    suffix = path.suffix.lower()
    if suffix not in MOVIE_SUFFIXES:
        raise UserError(f"movie output must end in .mp4, .webm or .gif, got {str(path)!r}")
    if size is not None and suffix != ".gif" and (size[0] % 2 or size[1] % 2):
        raise UserError(
            f"{suffix} needs an even width and height (4:2:0 video), got {size[0]}x{size[1]}"
        )
    _imageio()
    return path


def check_fps(fps: float) -> float:
    if not isinstance(fps, int | float) or not 0 < fps <= MAX_FPS:
        raise UserError(f"--fps must be in (0, {MAX_FPS}], got {fps}")
    return float(fps)


class MovieWriter:
    """Append RGB8 frames ``(H, W, 3)``; the format follows the file's extension.

    Video is encoded near-losslessly (CRF 10 for H.264, CRF 15 for VP9): NPR
    frames have hard silhouette edges that stronger compression smears.
    """

    def __init__(self, path: str | Path, fps: float = 24.0) -> None:
        self.path = check_movie_path(path)
        self.fps = check_fps(fps)
        self.frames = 0
        self._size: tuple[int, int] | None = None
        iio = _imageio()
        suffix = self.path.suffix.lower()
        self._gif: list[np.ndarray] | None = None
        self._writer: Any = None
        if suffix == ".gif":
            self._gif = []  # Pillow writes a GIF in one call, on close
        else:
            codec, crf = ("libx264", "10") if suffix == ".mp4" else ("libvpx-vp9", "15")
            params = ["-crf", crf] + (["-b:v", "0"] if suffix == ".webm" else [])
            self._writer = iio.get_writer(
                self.path,
                format="FFMPEG",
                mode="I",
                fps=self.fps,
                codec=codec,
                pixelformat="yuv420p",
                macro_block_size=1,
                output_params=params,
                ffmpeg_log_level="error",
            )

    def append(self, rgb: np.ndarray) -> None:
        rgb = np.ascontiguousarray(rgb, dtype=np.uint8)
        if rgb.ndim != 3 or rgb.shape[2] != 3:
            raise ValueError(f"frames must be (H, W, 3) uint8, got {rgb.shape}")
        size = (rgb.shape[1], rgb.shape[0])
        if self._size is None:
            check_movie_path(self.path, size)
            self._size = size
        elif size != self._size:
            raise UserError(f"movie frames must keep one size: {self._size} then {size}")
        if self._gif is not None:
            self._gif.append(rgb)
        else:
            self._writer.append_data(rgb)
        self.frames += 1

    def close(self) -> None:
        if self._gif:
            import imageio.v3 as iio3

            # Pillow takes milliseconds (GIF stores whole centiseconds).
            iio3.imwrite(
                self.path, np.stack(self._gif), plugin="pillow", duration=1000.0 / self.fps, loop=0
            )
            self._gif = None
        if self._writer is not None:
            self._writer.close()
            self._writer = None

    def __enter__(self) -> MovieWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def read_movie(path: str | Path) -> np.ndarray:
    """Every frame of a movie written here, ``(N, H, W, 3)`` uint8 (tests, tools)."""
    iio = _imageio()
    path = Path(path)
    if path.suffix.lower() == ".gif":
        import imageio.v3 as iio3

        frames = iio3.imread(path, index=None, plugin="pillow", mode="RGB")
        return np.asarray(frames)[..., :3]
    reader = iio.get_reader(path, format="FFMPEG")
    try:
        return np.stack([np.asarray(f)[..., :3] for f in reader])
    finally:
        reader.close()

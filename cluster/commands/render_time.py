"""``npr-cluster render SERIES --time T|A:B``: steps of a prepared time series.

``--time T`` renders step ``T`` (a PNG, or an orbit or animation of that
step); ``--time A:B`` renders every step from ``A`` to ``B``, both included
(``A:`` to the last step, ``:B`` from the first), at full quality, to a movie
or to ``out_TTT.png`` per step (``TTT`` the step index). SERIES is a prepared
series file (``npr-cluster prep SERIES -o SERIES.h5``); a raw series input is
refused with that command.

``--animation A.json`` on a series keys the step beside the camera (a key's
view ``time``, cluster/movies/keyframes.py): each frame shows the step its
time gives, rounded to the nearest; keys without ``time`` show ``--time T``,
else the view's step (0). Time keys on a 3-D volume or outside the series are
refused before anything renders.
"""

from __future__ import annotations

import argparse
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from cluster.errors import UserError
from cluster.movies.writer import MovieWriter
from cluster.protocol.pixels import to_rgb8
from cluster.volume import open_prepared_series, open_series
from cluster.volume.readers import is_builtin
from cluster.volume.series_file import is_prepared_series


@dataclass(frozen=True)
class TimeSpec:
    """``--time`` as given: one step, or a range (``None`` ends: the series' own)."""

    first: int | None
    last: int | None
    is_range: bool
    text: str


def parse_time(text: str) -> TimeSpec:
    """``T``, ``A:B``, ``A:`` or ``:B`` (integers); UserError naming ``--time``."""
    head, colon, tail = text.partition(":")
    try:
        first = int(head) if head.strip() else None
        last = int(tail) if tail.strip() else None
    except ValueError:
        first = last = None
        colon = "bad"
    if colon == "bad" or (not colon and first is None):
        raise UserError(f"--time must be a step index T or a range A:B of steps, got {text!r}")
    if colon and first is not None and last is not None and first > last:
        raise UserError(f"--time {text}: the range's first step {first} is after its last {last}")
    return TimeSpec(first, last, bool(colon), text)


def series_input(
    volume: str, spec: TimeSpec | None, workers: int | None, animated: bool = False
) -> Path | None:
    """The prepared series file to render, or None for a 3-D input (``spec`` None).

    UserError: ``--time`` on a 3-D input, a raw series input (it needs prep
    first), a prepared series without ``--time`` (and not ``animated``: an
    animation keys its steps), or ``--workers`` other than the series' bricks.
    """
    raw = open_series(volume)
    if raw is not None:
        raise UserError(
            f"'{volume}' is a time series of {raw.steps} steps; render reads a prepared "
            f"series: npr-cluster prep {volume} -o SERIES.h5 --workers P, then "
            "render SERIES.h5 --time T (or A:B)"
        )
    path = Path(volume)
    if spec is not None and not is_builtin(volume) and not path.exists():
        raise UserError(f"volume '{path}' not found")
    series = path.is_file() and is_prepared_series(path)
    if not series:
        if spec is not None:
            raise UserError(f"--time {spec.text}: '{volume}' is one 3-D volume, not a time series")
        return None
    with open_prepared_series(path) as ps:
        steps, bricks = ps.steps, ps.meta.workers
    if spec is None and not animated:
        raise UserError(
            f"'{volume}' is a prepared time series of {steps} steps (0 .. {steps - 1}): "
            "give --time T or --time A:B (or an --animation keying 'time')"
        )
    if workers is not None and workers != bricks:
        raise UserError(
            f"--workers {workers}: the prepared series '{volume}' has {bricks} bricks "
            f"(npr-cluster prep it again with --workers {workers}, or leave --workers out)"
        )
    return path


def step_list(spec: TimeSpec, path: Path) -> list[int]:
    """The steps ``spec`` names in the series at ``path``; UserError naming the index."""
    with open_prepared_series(path) as ps:
        steps = ps.steps
    first = 0 if spec.first is None else spec.first
    last = (steps - 1 if spec.is_range else first) if spec.last is None else spec.last
    for t in (first, last):
        if not 0 <= t < steps:
            raise UserError(
                f"--time {spec.text}: time index {t} is outside the series '{path}' "
                f"(steps 0 .. {steps - 1})"
            )
    return list(range(first, last + 1))


def check_time_keys(keyed: dict[int, int], where: str, volume: str, series: Path | None) -> None:
    """Time keys (key index -> step) fit the input: a series' steps, none on a 3-D volume."""
    if not keyed:
        return
    i, t = next(iter(keyed.items()))
    if series is None:
        raise UserError(
            f"{where}: key {i}: view 'time' {t} keys a step, but '{volume}' is one 3-D "
            "volume, not a prepared time series"
        )
    with open_prepared_series(series) as ps:
        steps = ps.steps
    for i, t in keyed.items():
        if t >= steps:
            raise UserError(
                f"{where}: key {i}: view 'time' {t} is outside the series '{series}' "
                f"(steps 0 .. {steps - 1})"
            )


def check_combination(spec: TimeSpec | None, args: argparse.Namespace) -> None:
    if spec is not None and spec.is_range and (args.orbit or args.animation):
        raise UserError(
            f"--time {spec.text} (a range) cannot be combined with --orbit or --animation"
        )


def _stills(offline: Any, steps: list[int], view: Any, style: Any) -> Iterator[np.ndarray]:
    for t in steps:
        if offline.time != t:
            offline.set_time(t)
        image, pal = offline.render(style, view)
        yield to_rgb8(image, pal.background)


def write_steps(
    offline: Any,
    steps: list[int],
    view: Any,
    style: Any,
    out: Path,
    movie: bool,
    gif: bool,
    fps: float,
    quiet: bool,
) -> int:
    """Every step of ``steps`` at full quality: one movie, or one PNG per step (and a GIF)."""
    from tqdm import tqdm

    stills = tqdm(
        _stills(offline, steps, view, style),
        total=len(steps),
        desc=f"render {out.name}",
        unit="step",
        disable=quiet,
    )
    if movie:
        with MovieWriter(out, fps) as writer:
            for rgb in stills:
                writer.append(rgb)
        return writer.frames
    rgbs = []
    for t, rgb in zip(steps, stills, strict=True):
        save_png(rgb, out.with_name(f"{out.stem}_{t:03d}{out.suffix}"))
        if gif:
            rgbs.append(rgb)
    if gif:
        save_gif(rgbs, out.with_suffix(".gif"), fps)
    return len(steps)


def save_png(rgb: np.ndarray, path: Path) -> None:
    """One 8-bit RGB image as PNG; a file that cannot be written is a UserError naming it."""
    from PIL import Image

    try:
        Image.fromarray(rgb).save(path)
    except OSError as exc:
        raise UserError(f"cannot write {path}: {exc}") from exc


def save_gif(rgbs: list[np.ndarray], path: Path, fps: float) -> None:
    """8-bit RGB frames as a looping GIF at ``fps``."""
    from PIL import Image

    first, *rest = (Image.fromarray(f) for f in rgbs)
    ms = round(1000 / fps)
    first.save(path, save_all=True, append_images=rest, duration=ms, loop=0)

"""``npr-cluster render VOLUME --style S.json --view V.json -o out.png [--workers P]``.

``npr-cluster render [VOLUME] --session FILE -o out.png``: the style and view of a
session document (docs/contract.md#session-document); VOLUME defaults to the
one the session names, and a session for another volume is refused.

One process renders every brick in turn (GL, or the numba CPU backend:
``--backend``), composites them
in visibility order over the background and writes an 8-bit PNG::

    resolve(VOLUME, P) -> prepared file -> P x brick renderer (--backend; voxels loaded once)
    style + view -> palettes, camera -> render each brick -> composite_serial
      -> (style.passes jittered passes) mean -> PNG

``--orbit N`` turns the eye about the view's up axis through ``center``;
``--animation A.json`` interpolates keyframes (cluster/movies/keyframes.py) at
``--fps``. Either writes ``out_000.png`` ... for ``-o out.png`` (``--gif``:
also ``out.gif``), or one movie for ``-o out.mp4`` / ``.webm`` / ``.gif``.

``npr-cluster render SERIES.h5 --time T`` renders step T of a prepared time
series, ``--time A:B`` every step A..B to a movie or one PNG per step
(cluster/commands/render_time.py); ``--animation`` on a series shows the
step its keys' view ``time`` gives, frame by frame.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from cluster.commands.prep import add_brick_arguments, brick_request
from cluster.commands.render_time import (
    check_combination,
    check_time_keys,
    parse_time,
    save_gif,
    save_png,
    series_input,
    step_list,
    write_steps,
)
from cluster.commands.serve import PREPARED_NOTE
from cluster.errors import UserError, check_writable
from cluster.movies.keyframes import parse_animation, read_animation, time_keys
from cluster.movies.writer import MOVIE_SUFFIXES, MovieWriter, check_fps, check_movie_path
from cluster.offline import OfflineRenderer
from cluster.protocol.pixels import to_rgb8  # the one float -> 8-bit step (served frames too)
from cluster.style import check_style_arg, load_style, load_view
from cluster.style.contours import draws_contours
from cluster.style.session import Session, VolumeId, volume_id
from cluster.volume import resolve
from cluster.volume.prepare import check_params

NAME = "render"
HELP = "render one offline frame, an orbit or a keyframe animation to PNG or a movie"

DEFAULT_STYLE = "preset:tone-silhouette"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "volume",
        metavar="VOLUME",
        nargs="?",
        default=None,
        help="prepared file or series, input volume or builtin:phantom[@N] (default: --session's)",
    )
    p.add_argument(
        "--style",
        default=None,
        metavar="S.json",
        help=f"style JSON or preset:NAME (default {DEFAULT_STYLE})",
    )
    p.add_argument(
        "--session",
        default=None,
        metavar="FILE",
        help="session JSON (style, view; saved by the page or serve --state)",
    )
    p.add_argument(
        "--view", default=None, metavar="V.json", help="view JSON (default: the default view)"
    )
    p.add_argument(
        "-o",
        "--output",
        required=True,
        metavar="out.png",
        help="PNG to write, or a movie (.mp4, .webm, .gif) with --orbit, --animation or --time A:B",
    )
    p.add_argument(
        "--workers",
        type=int,
        default=None,
        metavar="P",
        help="bricks to split into (default 1; a prepared series: its own)",
    )
    add_brick_arguments(p, PREPARED_NOTE)
    p.add_argument("--size", default=None, metavar="WxH", help="image size, overrides the view's")
    p.add_argument(
        "--orbit", type=int, default=0, metavar="N", help="write an N-frame turntable instead"
    )
    p.add_argument(
        "--animation",
        default=None,
        metavar="A.json",
        help='keyframes [{"t": s, "view": {...}, "style": {...}}, ...] (patches)',
    )
    p.add_argument(
        "--fps", type=float, default=24.0, metavar="F", help="movie frame rate (default 24)"
    )
    p.add_argument(
        "--time",
        default=None,
        metavar="T|A:B",
        help="a prepared series' step T, or every step A..B (both included) to a movie or PNGs",
    )
    p.add_argument("--gif", action="store_true", help="with --orbit: also write an animated GIF")
    p.add_argument(
        "--backend",
        default="auto",
        choices=["auto", "gl", "cpu"],
        help="brick renderer: gl, cpu (numba) or auto (cpu where GL is software; default)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress output")


def parse_size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise UserError(f"--size must be WxH (e.g. 512x512), got {text!r}") from None
    if not (1 <= w <= 4096 and 1 <= h <= 4096):
        raise UserError(f"--size must be between 1x1 and 4096x4096, got {text!r}")
    return w, h


def orbit_views(view: Any, frames: int) -> Iterator[Any]:
    """``frames`` views with the eye turned about ``view.up`` through ``view.center``."""
    center = np.asarray(view.center, np.float64)
    axis = np.asarray(view.up, np.float64)
    axis = axis / np.linalg.norm(axis)
    rel = np.asarray(view.eye, np.float64) - center
    for i in range(frames):
        a = 2.0 * math.pi * i / frames
        # Rodrigues' rotation of the eye offset about the up axis.
        r = (
            rel * math.cos(a)
            + np.cross(axis, rel) * math.sin(a)
            + axis * (axis @ rel) * (1.0 - math.cos(a))
        )
        yield view.patch({"eye": [float(v) for v in center + r]})


def run(args: argparse.Namespace) -> int:
    # Everything that can be rejected is, before the volume is prepared.
    out = Path(args.output)
    movie = out.suffix.lower() in MOVIE_SUFFIXES
    if out.suffix.lower() != ".png" and not movie:
        raise UserError(f"-o must name a .png, .mp4, .webm or .gif file, got {str(out)!r}")
    check_writable(out, "-o")
    workers = 1 if args.workers is None else args.workers
    brick = brick_request(args)
    check_params(workers, brick)
    spec = parse_time(args.time) if args.time is not None else None
    session = _session(args)
    style_arg = args.style or DEFAULT_STYLE
    check_style_arg(style_arg)
    if args.orbit < 0 or args.orbit > 3600:
        raise UserError(f"--orbit must be in 0..3600, got {args.orbit}")
    if args.orbit and args.animation:
        raise UserError("--orbit and --animation cannot be combined")
    check_combination(spec, args)
    animation = read_animation(args.animation) if args.animation else None
    keyed = time_keys(*animation) if animation is not None else {}
    steps = spec is not None and spec.is_range
    many = bool(args.orbit or args.animation or steps)
    if args.gif and not many:
        raise UserError("--gif needs --orbit N or --animation (or a series' --time A:B)")
    if movie and not many:
        raise UserError(
            f"a movie ({out.suffix}) needs --orbit N or --animation A.json "
            "(or a series' --time A:B)"
        )
    fps = check_fps(args.fps)
    view = load_view(args.view) if session is None else session.view
    if args.size:
        w, h = parse_size(args.size)
        view = view.patch({"size": [w, h]})
    if movie:
        check_movie_path(out, (view.size[0], view.size[1]))
    series = series_input(args.volume, spec, args.workers, animation is not None)
    if animation is not None:
        check_time_keys(keyed, animation[1], args.volume, series)
    times: list[int] = []  # a series' steps (an animation without --time: the view's)
    if series is None:
        contours = draws_contours(style_arg)  # (prepared with curvatures then)
        path = resolve(args.volume, workers, brick, progress=not args.quiet, curvature=contours)
    elif spec is None:
        path, times = series, [int(getattr(view, "time", 0))]
    else:
        path, times = series, step_list(spec, series)

    t0 = time.perf_counter()
    backend = getattr(args, "backend", "auto")
    first = keyed.get(0, times[0]) if times else None  # the first frame's step
    with OfflineRenderer(path, backend=backend, time=first) as offline:
        if session is None:
            style = load_style(style_arg, offline.meta)
        else:
            style = _session_style(args, session, offline.meta)
        bricks = offline.meta.workers
        if steps:
            count = write_steps(offline, times, view, style, out, movie, args.gif, fps, args.quiet)
        else:
            base = times[0] if times else None
            frames = _frames(args, view, style, fps, animation, base)
            if movie:
                count = _write_movie(offline, frames, out, fps, args.quiet)
            else:
                count = _write_pngs(offline, frames, out, many, args.gif, fps)
    if not args.quiet:
        dt = time.perf_counter() - t0
        what = f"{count} frames to {out}" if many else str(out)
        print(f"rendered {what} ({bricks} bricks) in {dt:.2f} s", file=sys.stderr)
    return 0


def _session(args: argparse.Namespace) -> Session | None:
    """The ``--session`` document (checked whole), and VOLUME from it when not given."""
    if args.session is None:
        if args.volume is None:
            raise UserError("VOLUME is required (or --session FILE naming one)")
        return None
    if args.style is not None or args.view is not None:
        raise UserError("--session holds the style and the view: leave out --style and --view")
    session = Session.from_json(args.session)
    if args.volume is None:
        if session.volume is None or not session.volume.source:
            raise UserError(f"session file {args.session!r} names no volume: give VOLUME")
        args.volume = session.volume.source
    return session


def _session_style(args: argparse.Namespace, session: Session, meta: Any) -> Any:
    """The session's style, once its volume is known to be the one rendered."""
    mine = session.volume
    if mine is not None and mine.id != volume_id(meta):
        here = VolumeId.of(meta).describe()
        raise UserError(
            f"session file {args.session!r} is for volume {mine.describe()}, not {here}; "
            "open it in the page to load what fits"
        )
    return session.style


def _frames(
    args: argparse.Namespace,
    view: Any,
    style: Any,
    fps: float,
    animation: tuple[Any, str] | None,
    step: int | None,
) -> list[tuple[Any, Any, int | None]]:
    """The (view, style, series step) of every frame, validated before any rendering.

    ``step``: a series' base step (None for a 3-D volume: every frame's step is None).
    """
    if animation is not None:
        anim = parse_animation(animation[0], view, style, animation[1], step)
        frames = list(anim.frames(fps))
        steps = anim.steps(fps) if step is not None else [None] * len(frames)
        return [(v, s, t) for (v, s), t in zip(frames, steps, strict=True)]
    views = list(orbit_views(view, args.orbit)) if args.orbit else [view]
    return [(v, style, step) for v in views]


def _render(offline: Any, view: Any, style: Any, step: int | None) -> np.ndarray:
    """One frame's still as 8-bit RGB; a series' bricks change only when the step does."""
    if step is not None and offline.time != step:
        offline.set_time(step)
    image, pal = offline.render(style, view)
    return to_rgb8(image, pal.background)


def _write_pngs(offline: Any, frames: list, out: Path, many: bool, gif: bool, fps: float) -> int:
    rgbs = []
    for i, (v, style, step) in enumerate(frames):
        rgb = _render(offline, v, style, step)
        save_png(rgb, out if not many else out.with_name(f"{out.stem}_{i:03d}{out.suffix}"))
        rgbs.append(rgb)
    if gif:
        save_gif(rgbs, out.with_suffix(".gif"), fps)
    return len(rgbs)


def _write_movie(offline: Any, frames: list, out: Path, fps: float, quiet: bool) -> int:
    from tqdm import tqdm

    with MovieWriter(out, fps) as writer:
        for v, style, step in tqdm(frames, desc=f"render {out.name}", unit="frame", disable=quiet):
            writer.append(_render(offline, v, style, step))
    return writer.frames

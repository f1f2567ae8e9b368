"""``npr-cluster client snapshot|orbit|record|play``: the thin client on the command line."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from cluster import security
from cluster.client import Client, ClientError
from cluster.client.orbit import format_table, orbit
from cluster.client.play import (
    check_rate,
    format_progress,
    format_summary,
    parse_steps,
    play_series,
)
from cluster.errors import UserError, check_writable
from cluster.movies.record import record
from cluster.movies.writer import MovieWriter, check_fps, check_movie_path
from cluster.protocol.messages import DEFAULT_BIND
from cluster.protocol.quality import quality_of

NAME = "client"
HELP = (
    "talk to a running service: save a snapshot, orbit N frames and print fps, record a movie, "
    "play a time series and print steps per second"
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    sub = p.add_subparsers(dest="client_command", metavar="ACTION", required=True)
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--connect", default=DEFAULT_BIND, help="service address")
    common.add_argument("--timeout", type=float, default=30.0, help="seconds per reply")
    common.add_argument("--key", help="CURVE client key folder or .key_secret file")
    common.add_argument("--server-key", help="the server's public .key (with --key FILE)")
    s = sub.add_parser(
        "snapshot", parents=[common], help="save the current state's final (refined) still"
    )
    s.add_argument("--view", help="view document V.json to set first")
    s.add_argument("--style", help="style document S.json or preset:NAME to set first")
    s.add_argument("-o", "--output", required=True, help="output image (.png or .jpg)")
    o = sub.add_parser("orbit", parents=[common], help="spin the camera, print fps + stages")
    o.add_argument("--frames", type=int, default=36, help="frames in one turn (default 36)")
    o.add_argument("--encoding", default="jpeg", choices=["jpeg", "png", "raw"])
    o.add_argument(
        "--quality",
        default="still",
        choices=["draft", "still", "auto"],
        help="still: each step waits for its first full-quality still; draft: for its first "
        "frame of any quality; auto: steps at --rate Hz like a drag, fps per quality received",
    )
    o.add_argument("--rate", type=float, default=30.0, help="steps per second with --quality auto")
    o.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    r = sub.add_parser(
        "record", parents=[common], help="record the final still of each state to a movie"
    )
    r.add_argument("-o", "--output", required=True, help="movie to write (.mp4, .webm, .gif)")
    limit = r.add_mutually_exclusive_group()
    limit.add_argument("--frames", type=int, default=None, help="stop after N stills")
    limit.add_argument(
        "--seconds", type=float, default=None, help="stop after S seconds (default 10)"
    )
    r.add_argument("--fps", type=float, default=10.0, help="movie frame rate (default 10)")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    y = sub.add_parser(
        "play",
        parents=[common],
        help="play a time series' steps A..B, print steps per second and any skipped steps",
    )
    y.add_argument(
        "--steps",
        default=":",
        help="steps A:B to play, both included (A: to the last, :B from the first; "
        "default the whole series)",
    )
    y.add_argument("--rate", type=float, default=10.0, help="steps per second (default 10)")
    y.add_argument(
        "--mode",
        default="steps",
        choices=["steps", "realtime"],
        help="steps: every step in order, waiting for late data; realtime: keep the rate, "
        "skipping late steps",
    )
    y.add_argument(
        "--loop", action="store_true", help="play A..B over and over until --seconds or Ctrl-C"
    )
    y.add_argument(
        "--seconds", type=float, default=None, help="stop after S seconds (default: the range once)"
    )
    y.add_argument("--json", action="store_true", help="print one JSON object instead of a line")
    y.add_argument("--quiet", action="store_true", help="no progress line each second")


def _read_json(path: str, what: str) -> Any:
    try:
        return json.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise UserError(f"{what} file {path!r} not found") from None
    except (OSError, ValueError) as exc:
        raise UserError(f"{what} file {path!r} is not valid JSON: {exc}") from None


def run(args: argparse.Namespace) -> int:
    if args.client_command == "play":  # bad options fail before connecting
        _check_play(args)
    if args.client_command == "snapshot":  # bad paths fail before connecting
        check_writable(args.output, "-o")
        if args.style and not args.style.startswith("preset:"):
            _read_json(args.style, "style")
        if args.view:
            _read_json(args.view, "view")
    keys = None
    if args.key:
        keys = security.load_client(args.key, args.server_key)
    try:
        with Client(args.connect, timeout=args.timeout, keys=keys) as client:
            if args.client_command == "snapshot":
                return _snapshot(client, args)
            if args.client_command == "record":
                return _record(client, args)
            if args.client_command == "play":
                return _play(client, args)
            return _orbit(client, args)
    except ClientError as exc:
        raise UserError(f"client: {exc}") from None


def _snapshot(client: Any, args: argparse.Namespace) -> int:
    if args.style:
        doc = args.style if args.style.startswith("preset:") else _read_json(args.style, "style")
        client.set_style(doc)
    if args.view:
        client.set_view(_read_json(args.view, "view"))
    out = Path(args.output)
    encoding = "jpeg" if out.suffix.lower() in (".jpg", ".jpeg") else "png"
    # A frame request is answered with the final refined still (never a draft).
    image, header = client.frame("raw")
    quality = quality_of(header)
    if not quality.is_final:
        raise UserError(f"the service sent {quality.label()} for a snapshot, not the final still")
    from PIL import Image

    try:
        Image.fromarray(image, "RGB").save(out, format="JPEG" if encoding == "jpeg" else "PNG")
    except OSError as exc:
        raise UserError(f"cannot write {out}: {exc}") from None
    print(
        f"{out}: {header['width']}x{header['height']}, state version {header['version']}, "
        f"{quality.label()}"
    )
    return 0


def _orbit(client: Any, args: argparse.Namespace) -> int:
    if args.frames < 1:
        raise UserError(f"--frames must be at least 1, got {args.frames}")
    if not 0 < args.rate <= 1000:
        raise UserError(f"--rate must be in (0, 1000] steps per second, got {args.rate:g}")
    result = orbit(client, args.frames, args.encoding, mode=args.quality, rate=args.rate)
    print(json.dumps(result) if args.json else format_table(result))
    return 0


def _record(client: Any, args: argparse.Namespace) -> int:
    check_movie_path(args.output)
    fps = check_fps(args.fps)
    if args.frames is not None and args.frames < 1:
        raise UserError(f"--frames must be at least 1, got {args.frames}")
    seconds = args.seconds
    if seconds is None and args.frames is None:
        seconds = 10.0
    if seconds is not None and not 0 < seconds <= 24 * 3600:
        raise UserError(f"--seconds must be in (0, 86400], got {seconds:g}")
    with MovieWriter(args.output, fps) as writer:
        count = record(client, writer, args.frames, seconds, progress=not args.quiet)
    if count == 0:
        raise UserError(f"no final still came from {args.connect} in {seconds:g} s")
    print(f"{args.output}: {count} stills at {fps:g} fps", file=sys.stderr)
    return 0


def _check_play(args: argparse.Namespace) -> None:
    try:
        args.play_range = parse_steps(args.steps)
        check_rate(args.rate)
    except ValueError as exc:
        raise UserError(str(exc)) from None
    if args.seconds is not None and not 0 < args.seconds <= 24 * 3600:
        raise UserError(f"--seconds must be in (0, 86400], got {args.seconds:g}")


def _play(client: Any, args: argparse.Namespace) -> int:
    def progress(result: dict[str, Any]) -> None:
        print(format_progress(result), file=sys.stderr, flush=True)

    first, last = args.play_range
    result = play_series(
        client,
        first,
        last,
        rate=args.rate,
        mode=args.mode,
        loop=args.loop,
        seconds=args.seconds,
        progress=None if args.quiet else progress,
    )
    print(json.dumps(result) if args.json else format_summary(result), flush=True)
    # Ctrl-C is how a loop ends; a single pass cut short did not play its range.
    return 130 if result["stopped"] == "interrupted" and not args.loop else 0

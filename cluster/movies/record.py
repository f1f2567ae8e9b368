"""Record what a service streams: the final refined still of each state.

A subscriber receives, per state version, perhaps a draft and then the still's
refinement passes 1..N (docs/protocol.md); the recorder keeps only the last
pass (``render.final``), one movie frame per state, so a movie of a session
shows what each state finally looked like, never drafts or partial passes.
A still whose size differs from the first one is scaled to it (a movie keeps
one size).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

from cluster.client import ClientError, ClientTimeout, StreamFrame
from cluster.protocol.quality import scale_to

from .writer import MovieWriter


def record(
    client: Any,
    writer: MovieWriter,
    frames: int | None = None,
    seconds: float | None = None,
    encoding: str = "png",
    on_frame: Callable[[int, StreamFrame], None] | None = None,
    progress: bool = False,
) -> int:
    """Append final stills to ``writer`` until ``frames`` were kept or ``seconds``
    passed (whichever is given; both: the first reached). Returns the count.

    ``on_frame(k, frame)`` is called after the k-th still (0-based) is written.
    ``frames`` without ``seconds`` waits ``client.timeout`` per still at most
    and raises :class:`ClientTimeout` when none comes.
    """
    from tqdm import tqdm

    if frames is None and seconds is None:
        raise ValueError("record() needs frames or seconds")
    deadline = None if seconds is None else time.monotonic() + seconds
    bar = tqdm(total=frames, desc="record", unit="still", disable=not progress)
    timeout = client.timeout
    size: tuple[int, int] | None = None
    last_version = -1
    kept = 0
    client.subscribe(encoding)
    try:
        while frames is None or kept < frames:
            if deadline is not None:
                left = deadline - time.monotonic()
                if left <= 0:
                    break
                client.timeout = min(timeout, left)
            try:
                frame = client.next_stream_frame()
            except ClientTimeout:
                if deadline is not None and time.monotonic() >= deadline - 1e-3:
                    break
                raise
            version = int(frame.header.get("version", 0))
            if frame.quality.is_draft or not frame.quality.is_final or version <= last_version:
                continue
            last_version = version
            image = frame.full()
            if size is None:
                size = (image.shape[1], image.shape[0])
            writer.append(np.ascontiguousarray(scale_to(image, size)))
            if on_frame is not None:
                on_frame(kept, frame)
            kept += 1
            bar.update(1)
    finally:
        client.timeout = timeout
        bar.close()
        try:
            client.unsubscribe()
        except ClientError:  # the host may be gone; the movie is still written
            pass
    return kept

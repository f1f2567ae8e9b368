"""The child process of the ``prep`` suite: one preparation, timed by stage.

:func:`prepare_timed` runs in a fresh ``spawn`` process, so its peak RSS is
the preparation's own; this module imports only what preparing needs (the
volume package), nothing of the benchmark around it.
"""

from __future__ import annotations

import resource
import time
from pathlib import Path
from typing import Any

from cluster.volume.fileformat import write_bricks
from cluster.volume.prepare import build_meta, iter_bricks
from cluster.volume.readers import load


def prepare_timed(size: int, workers: int, brick: int, out: Path, queue: Any) -> None:
    """Prepare ``builtin:phantom@size`` into ``out``; put the stage seconds and peak RSS
    on ``queue``."""
    times: dict[str, float] = {}
    t0 = time.perf_counter()
    vol = load(f"builtin:phantom@{size}")
    times["load"] = time.perf_counter() - t0
    t = time.perf_counter()
    meta = build_meta(vol, workers, brick)
    times["statistics"] = time.perf_counter() - t
    compute = 0.0

    def timed():
        nonlocal compute
        it = iter_bricks(vol, meta)
        while True:
            t1 = time.perf_counter()
            try:
                b = next(it)
            except StopIteration:
                return
            finally:
                compute += time.perf_counter() - t1
            yield b

    t = time.perf_counter()
    write_bricks(out, meta, timed())
    total_bricks = time.perf_counter() - t
    times["bricks"] = compute
    times["write"] = total_bricks - compute
    times["total"] = time.perf_counter() - t0
    usage = resource.getrusage(resource.RUSAGE_SELF)
    peak = usage.ru_maxrss * 1024  # KiB on Linux
    queue.put(
        {
            "size": size,
            "workers": workers,
            "brick": brick,
            "seconds": times,
            "cpu_seconds": usage.ru_utime + usage.ru_stime,
            "peak_rss_bytes": peak,
            "input_bytes": int(vol.data.nbytes),
            "rss_ratio": peak / vol.data.nbytes,
            "file_bytes": out.stat().st_size,
        }
    )

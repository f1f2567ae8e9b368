"""Benchmark of ``prep``: seconds per stage and peak RSS, measured in a fresh process.

``run(size=512, workers=8, brick=256)`` prepares ``builtin:phantom@size`` into a
temporary file in a child process (so the peak RSS is the preparation's own)
and returns a dict of stage wall seconds, ``cpu_seconds`` (the machine may be
shared), ``peak_rss_bytes``, ``input_bytes`` and
``rss_ratio`` (peak / input size).
"""

from __future__ import annotations

import json
import multiprocessing as mp
import resource
import sys
import tempfile
import time
from pathlib import Path


def _child(size: int, workers: int, brick: int, out: Path, queue) -> None:
    from cluster.volume.fileformat import write_bricks
    from cluster.volume.prepare import build_meta, iter_bricks
    from cluster.volume.readers import load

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


def run(size: int = 512, workers: int = 8, brick: int = 256) -> dict:
    """Prepare builtin:phantom@size for ``workers`` bricks in a child process; stage timings."""
    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    with tempfile.TemporaryDirectory() as tmp:
        proc = ctx.Process(
            target=_child, args=(size, workers, brick, Path(tmp) / "bench.h5", queue)
        )
        proc.start()
        result = queue.get()
        proc.join()
    return result


if __name__ == "__main__":
    args = [int(a) for a in sys.argv[1:]]
    print(json.dumps(run(*args), indent=2))
